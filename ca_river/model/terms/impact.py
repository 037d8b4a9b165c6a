"""Impact momentum (issue 14, mechanism M3 of ``shared/reference/intermittency.md``): the
jet's speed carried past the layer's speed cap.

With ``rules.impact_momentum`` the grains land with u_in = ``material.restitution``
sqrt(2 g ``source.drop_height_cm``) directed outward from the impact point (with or
without saltation), capped at the Courant limit v_hard = dx / dt = vmax / courant (one
cell per step) instead of vmax. A layer faster than vmax keeps its speed above vmax, but
gravity cannot add to it there: its new speed is at most

    ceiling = max(vmax, min(|v_old|, v_hard)),

so the jet's excess over vmax decays by friction (and by rolling uphill) only, and vmax
stays what gravity alone can give a layer. Without the term the ceiling is vmax.
Compiled only when the key is on (``ti.static`` on ``Params.impact``); v_hard is a run-time
constant (``kp.vhard``, velocity units, 0 when the term is off).
"""


import numpy as np
import taichi as ti


@ti.func
def ti_ceiling(kp: ti.template(), old_speed):
    """The largest speed a layer moving at ``old_speed`` (velocity units) may have after this step."""
    cap = kp.vmax[None]
    if ti.static(kp.impact):
        cap = ti.max(cap, ti.min(ti.i64(old_speed), kp.vhard[None]))
    return cap


def ceiling(p, old_speed):
    """:func:`ti_ceiling` for every cell."""
    if p.impact:
        return np.maximum(p.vmax, np.minimum(old_speed, p.vhard))
    return np.full(np.shape(old_speed), p.vmax, dtype=np.int64)
