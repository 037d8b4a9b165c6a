"""Directional transport: how a moving layer splits over its 8 neighbours, and where it heads.

The weight of neighbour k (unit vector e_k, distance d_k) is the free surface's drop
towards it plus the layer's momentum along it (``rules.directional``, directional
toppling; inertia = ``rules.inertia``):

    w_k = max(0, (h + m - h_k - m_k) / d_k + inertia tan Phi1 (v . e_k) / vmax) ^ p

with p = ``rules.flow_exponent`` (2 concentrates the flow on the steepest path; 1 is
multiple-flow-direction). The layer then heads along the weights' mean direction,
sum_k w_k e_k / |sum_k w_k e_k|, at its new speed: it keeps its direction blended with
the steepest descent.
"""


import numpy as np
import taichi as ti

from ca_river.model.params import INV_DIST, UNIT8, VEL_ONE
from ca_river.model.terms.intmath import isqrt, sdiv, ti_isqrt, ti_sdiv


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
def ti_heading(frac, speed):
    """The velocity (vx, vy) of a layer moving at ``speed`` along the weights' mean direction."""
    dir_x = ti.i64(0)
    dir_y = ti.i64(0)
    for k in ti.static(range(8)):
        part = frac[k] >> 4   # at most VEL_ONE, so the square below fits in i64
        dir_x += part * ti.static(UNIT8[k][0])
        dir_y += part * ti.static(UNIT8[k][1])
    norm = ti_isqrt(dir_x * dir_x + dir_y * dir_y)
    vx = 0
    vy = 0
    if norm > 0:
        vx = ti.cast(ti_sdiv(dir_x * speed, norm), ti.i32)
        vy = ti.cast(ti_sdiv(dir_y * speed, norm), ti.i32)
    return vx, vy


def heading(fracs, speed, go):
    """:func:`ti_heading` for every cell that moves (``go``); 0 elsewhere."""
    dir_x = np.zeros(speed.shape, dtype=np.int64)
    dir_y = np.zeros(speed.shape, dtype=np.int64)
    for f, (ux, uy) in zip(fracs, UNIT8):
        dir_x += (f >> 4) * ux
        dir_y += (f >> 4) * uy
    norm = isqrt(dir_x * dir_x + dir_y * dir_y)
    turn = go & (norm > 0)
    norm_safe = np.where(turn, norm, 1)
    return (np.where(turn, sdiv(dir_x * speed, norm_safe), 0),
            np.where(turn, sdiv(dir_y * speed, norm_safe), 0))
