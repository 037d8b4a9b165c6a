"""Rate-limited deposition of a thick pond (issue 14, a research term): the BCRE exchange below Phi1.

A slow, landed, moving layer thicker than ``rules.thick_cm`` whose free surface s is below
tan Phi1 (the pond clause of :mod:`~.settling`, the only clause that settles a thick layer
that has not come to rest) deposits, with ``rules.deposition`` = gamma > 0, per step only

    d = max(1, gamma * m (tan Phi1 - s) / tan Phi1)

or, with ``rules.deposition_deficit = false`` (session 5 continued, the pile), at the
constant rate d = max(1, gamma * m): the ponds the rate acts on lie just below Phi1
(free surface at 0.97 tan Phi1 on the strip and on the pile), where the deficit factor
leaves only the floor of one quantum a step (a 200-quantum layer takes 200 steps to
settle) for any gamma up to about 0.15.

quanta (at most what :mod:`~.settling` would deposit: the layer, up to the Phi0
capacity), instead of its whole depth at once: the deposition half of the BCRE exchange
(Bouchaud, Cates, Ravi Prakash, Edwards 1994), the mirror of :mod:`~.erosion` above Phi1.
Why: on a small Hele-Shaw heap the model's stream is thick (about 0.08 cm) and slower than
the stop speed, and where it crosses a dip of the bed whose free surface is below Phi1 the
whole column settles in one step; the kink this leaves makes the cell above settle the
next step, so a stop-up front climbs at 15-30 cm/s at every heap length (session 5,
docs/model.md). With a rate, a stream crosses shallow dips and a kink climbs at a speed
set by the exchange (the BCRE and Boutreux-de Gennes kink). A layer at rest (v = 0) and
thin layers settle as before. Without ``rules.deposition`` (0, the default) nothing of it
is compiled.
"""


import numpy as np
import taichi as ti


@ti.func
def ti_pond_rate(p: ti.template(), mc, surface, dep):
    """Quanta a slow, thick, moving layer of ``mc`` quanta deposits this step in a pond, at most ``dep``."""
    rate = ti.i64(dep)
    if surface < ti.i64(p.stop_slope):
        flat = ti.i64(mc)
        if ti.static(p.deposition_deficit):
            flat = (ti.i64(p.stop_slope) - ti.max(surface, ti.i64(0))) * ti.i64(mc) // ti.i64(p.stop_slope)
        rate = ti.min(ti.max(flat * ti.i64(p.deposition_q16) // 65536, ti.i64(1)), ti.i64(dep))
    return rate


def pond_rate(p, m, surface, dep):
    """:func:`ti_pond_rate` for every cell."""
    flat = (p.stop_slope - np.maximum(surface, 0)) * m // p.stop_slope if p.deposition_deficit else m
    rate = np.minimum(np.maximum(flat * p.deposition_q16 // 65536, 1), dep)
    return np.where(surface < p.stop_slope, rate, dep)
