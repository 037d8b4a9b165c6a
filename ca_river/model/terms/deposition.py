"""Rate-limited deposition of a thick pond (generation 10, issue 14): the BCRE exchange below Phi1.

A slow, landed, moving layer thicker than ``rules.thick_cm`` whose free surface s is below
tan Phi1 (the pond clause of :mod:`~.settling`, the only clause that settles a thick layer
that has not come to rest) deposits, with ``rules.deposition_per_s`` > 0 and
gamma = deposition_per_s * dt (at most 1), per step only

    d = max(1, gamma * m (tan Phi1 - s) / tan Phi1)

or, with ``rules.deposition_deficit = false`` (session 5 continued, the pile), at the
constant rate d = max(1, gamma * m): the ponds the rate acts on lie just below Phi1
(free surface at 0.97 tan Phi1 on the strip and on the pile), where the deficit factor
leaves only the floor of one quantum a step (a 200-quantum layer takes 200 steps to
settle) for any gamma up to about 0.15.

With ``rules.deposition_confined`` the rate applies only to a layer confined sideways:
both neighbours across its main axis of motion (j -+ 1 when |v_x| > |v_y|, i -+ 1 when
|v_x| < |v_y|, either pair where neither leads, so the rule has no handedness) are walls
or have a free surface no lower than its own less ``rules.deposition_side_cm``
(a Hele-Shaw gap, a river's channel); elsewhere the pond settles as without the term. Why:
on the pile the same slow, thick layer the rate carries down the strip sits on the cone's
top and, not settling, spreads on every side (docs/model.md, "deposition on the pile").

The rates are in quanta (at most what :mod:`~.settling` would deposit: the layer, up to the Phi0
capacity), instead of its whole depth at once: the deposition half of the BCRE exchange
(Bouchaud, Cates, Ravi Prakash, Edwards 1994), the mirror of :mod:`~.erosion` above Phi1.
Why: on a small Hele-Shaw heap the model's stream is thick (about 0.08 cm) and slower than
the stop speed, and where it crosses a dip of the bed whose free surface is below Phi1 the
whole column settles in one step; the kink this leaves makes the cell above settle the
next step, so a stop-up front climbs at 15-30 cm/s at every heap length (session 5,
docs/model.md). With a rate, a stream crosses shallow dips and a kink climbs at a speed
set by the exchange (the BCRE and Boutreux-de Gennes kink). A layer at rest (v = 0) and
thin layers settle as before. With ``rules.deposition_per_s`` = 0 (an ablation) nothing of
it is compiled.
"""


import numpy as np
import taichi as ti

from ca_river.model.terms.boundaries import pad, ti_inside, ti_is_wall


@ti.func
def ti_side_high(eng: ti.template(), i, j, zc):
    """Whether cell (i, j) confines a layer with free surface ``zc`` from the side."""
    high = ti_is_wall(eng, i, j)
    if not high and ti_inside(eng, i, j):
        high = ti.i64(eng.static[i, j]) + ti.i64(eng.mobile[i, j]) >= zc - eng.kp.deposition_side_quanta[None]
    return high


@ti.func
def ti_confined(eng: ti.template(), i, j):
    """Whether the layer of cell (i, j) is confined across its main axis of motion.

    Where neither axis leads (|vx| = |vy|), either axis's pair of sides confines it, so the
    rule has no handedness on the lattice.
    """
    zc = ti.i64(eng.static[i, j]) + ti.i64(eng.mobile[i, j])
    ax, ay = ti.abs(eng.vel_x[i, j]), ti.abs(eng.vel_y[i, j])
    confined = False
    if ax >= ay:   # moving along i (or neither axis leads): the sides across j
        confined = ti_side_high(eng, i, j - 1, zc) and ti_side_high(eng, i, j + 1, zc)
    if ax <= ay and not confined:   # along j (or neither leads and j's sides did not confine)
        confined = ti_side_high(eng, i - 1, j, zc) and ti_side_high(eng, i + 1, j, zc)
    return confined


@ti.func
def ti_pond_rate(p: ti.template(), mc, surface, dep):
    """Quanta a slow, thick, moving layer of ``mc`` quanta deposits this step in a pond, at most ``dep``."""
    rate = ti.i64(dep)
    if surface < p.stop_slope[None]:
        flat = ti.i64(mc)
        if ti.static(p.deposition_deficit):
            flat = (p.stop_slope[None] - ti.max(surface, ti.i64(0))) * ti.i64(mc) // p.stop_slope[None]
        rate = ti.min(ti.max(flat * p.deposition_q16[None] // 65536, ti.i64(1)), ti.i64(dep))
    return rate


def pond_rate(p, m, surface, dep):
    """:func:`ti_pond_rate` for every cell."""
    flat = (p.stop_slope - np.maximum(surface, 0)) * m // p.stop_slope if p.deposition_deficit else m
    rate = np.minimum(np.maximum(flat * p.deposition_q16 // 65536, 1), dep)
    return np.where(surface < p.stop_slope, rate, dep)


def side_high(masks, p, z, di, dj):
    """:func:`ti_side_high` for every cell's neighbour at offset (di, dj); ``z`` is the free surface h + m."""
    inside = ~masks.nb(masks.outside, di, dj)
    return masks.nb(masks.blocked, di, dj) | (inside & (masks.nb(pad(z), di, dj) >= z - p.deposition_side_quanta))


def confined(masks, p, h, m, vel_x, vel_y):
    """:func:`ti_confined` for every cell."""
    z = h + m
    across_j = side_high(masks, p, z, 0, -1) & side_high(masks, p, z, 0, 1)
    across_i = side_high(masks, p, z, -1, 0) & side_high(masks, p, z, 1, 0)
    ax, ay = np.abs(vel_x), np.abs(vel_y)
    return np.where(ax > ay, across_j, np.where(ax < ay, across_i, across_j | across_i))
