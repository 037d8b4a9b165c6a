"""Directional transport: how a moving layer splits over its 8 neighbours, and where it heads.

The weight of neighbour k (unit vector e_k, distance d_k) is the free surface's drop
towards it plus the layer's momentum along it (``rules.directional``, directional
toppling; inertia = ``rules.inertia``):

    w_k = max(0, (h + m - h_k - m_k) / d_k + inertia tan Phi1 (v . e_k) / vmax) ^ p

with p = ``rules.flow_exponent`` (2 concentrates the flow on the steepest path; 1 is
multiple-flow-direction). The layer then heads towards the weights' mean direction,
d = sum_k w_k e_k / |sum_k w_k e_k| (its direction blended with the steepest descent), at
its new speed, turning from its old heading u = v / |v| at a rate per second, not per step
(tau = ``rules.heading_time_s``, f = min(1, dt / tau)):

    heading = ((1 - f) u + f d) / |(1 - f) u + f d|

At f = 1 (a step of at least tau, the default step) the layer heads along d, as the rule
did each step before; a heading reset each step relaxed twice as fast per second at
courant 0.25 as at 0.5 (docs/model.md, "The river against the Courant number (session 7)").
Only with ``rules.directional``; f < 1 is compiled only where a scene has it.
"""


import numpy as np
import taichi as ti

from ca_river.model.params import INV_DIST, UNIT8, VEL_ONE
from ca_river.model.terms.intmath import isqrt, rdiv, ti_isqrt, ti_rdiv

#: f = 1 in the 16-bit fixed point of ``heading_keep_q16`` (the share 1 - f of the old heading kept).
_ONE = 1 << 16


@ti.func
def ti_weight(p: ti.template(), drop, vx, vy, k: ti.template()):
    """w_k from the free-surface drop (quanta) towards neighbour ``k`` and the velocity."""
    w = drop * ti.static(INV_DIST[k])
    if ti.static(p.directional):
        along = (vx * ti.static(UNIT8[k][0]) + vy * ti.static(UNIT8[k][1])) // VEL_ONE
        w += along * p.inertia_slope[None] // p.vmax[None]
    w = ti.max(w, ti.i64(0))
    if ti.static(p.flow_exponent == 2):
        w = (w >> 8) * (w >> 8)   # w^2, scaled so that it stays in i64
    return w


def weight(p, drop, vx, vy, k: int):
    """:func:`ti_weight` for every cell (``drop`` where the neighbour is open; mask it after)."""
    w = drop * INV_DIST[k]
    if p.directional:
        along = (vx * UNIT8[k][0] + vy * UNIT8[k][1]) // VEL_ONE
        w = w + along * p.inertia_slope // p.vmax
    w = np.maximum(w, 0)
    if p.flow_exponent == 2:
        w = (w >> 8) * (w >> 8)
    return w


@ti.func
def ti_heading(p: ti.template(), frac, speed, vx, vy):
    """The velocity of a layer moving at ``speed`` towards the weights' mean direction from its
    velocity (``vx``, ``vy``) before the step."""
    dir_x = ti.i64(0)
    dir_y = ti.i64(0)
    for k in ti.static(range(8)):
        part = frac[k] >> 4   # at most VEL_ONE, so the square below fits in i64
        dir_x += part * ti.static(UNIT8[k][0])
        dir_y += part * ti.static(UNIT8[k][1])
    norm = ti_isqrt(dir_x * dir_x + dir_y * dir_y)
    vx_out = 0
    vy_out = 0
    if norm > 0:
        if ti.static(p.on("heading_keep_q16")):
            dir_x, dir_y, norm = ti_kept_direction(p, dir_x, dir_y, norm, vx, vy)
        vx_out = ti.cast(ti_rdiv(dir_x * speed, norm), ti.i32)
        vy_out = ti.cast(ti_rdiv(dir_y * speed, norm), ti.i32)
    return vx_out, vy_out


@ti.func
def ti_kept_direction(p: ti.template(), dir_x, dir_y, norm, vx, vy):
    """(1 - f) u + f d and its length, u the old heading and d = dir / norm (VEL_ONE = 1);
    ``dir`` itself where the layer had no heading or the two cancel."""
    keep = p.heading_keep_q16[None]
    old = ti_isqrt(vx * vx + vy * vy)
    out_x, out_y, out_n = dir_x, dir_y, norm
    if old > 0:
        hx = ti_rdiv(vx * VEL_ONE, old) * keep + ti_rdiv(dir_x * VEL_ONE, norm) * (_ONE - keep)
        hy = ti_rdiv(vy * VEL_ONE, old) * keep + ti_rdiv(dir_y * VEL_ONE, norm) * (_ONE - keep)
        hn = ti_isqrt(hx * hx + hy * hy)
        if hn > 0:
            out_x, out_y, out_n = hx, hy, hn
    return out_x, out_y, out_n


def heading(p, fracs, speed, go, vx, vy):
    """:func:`ti_heading` for every cell that moves (``go``); 0 elsewhere."""
    dir_x = np.zeros(speed.shape, dtype=np.int64)
    dir_y = np.zeros(speed.shape, dtype=np.int64)
    for f, (ux, uy) in zip(fracs, UNIT8):
        dir_x += (f >> 4) * ux
        dir_y += (f >> 4) * uy
    norm = isqrt(dir_x * dir_x + dir_y * dir_y)
    turn = go & (norm > 0)
    norm_safe = np.where(turn, norm, 1)
    if p.heading_keep_q16 > 0:
        dir_x, dir_y, norm_safe = kept_direction(p, dir_x, dir_y, norm_safe, vx, vy)
    return (np.where(turn, rdiv(dir_x * speed, norm_safe), 0),
            np.where(turn, rdiv(dir_y * speed, norm_safe), 0))


def kept_direction(p, dir_x, dir_y, norm_safe, vx, vy):
    """:func:`ti_kept_direction` for every cell (``norm_safe``: 1 where there is no direction)."""
    keep = p.heading_keep_q16
    old = isqrt(vx * vx + vy * vy)
    old_safe = np.where(old > 0, old, 1)
    hx = rdiv(vx * VEL_ONE, old_safe) * keep + rdiv(dir_x * VEL_ONE, norm_safe) * (_ONE - keep)
    hy = rdiv(vy * VEL_ONE, old_safe) * keep + rdiv(dir_y * VEL_ONE, norm_safe) * (_ONE - keep)
    hn = isqrt(hx * hx + hy * hy)
    use = (old > 0) & (hn > 0)
    return np.where(use, hx, dir_x), np.where(use, hy, dir_y), np.where(use, hn, norm_safe)
