"""Hysteretic restart (issue 14): a thin layer does not advance onto ground that has stopped.

With ``material.h_start_cm`` = h_start > 0, a rolling layer of m quanta, out of flight,
whose free surface is below its Phi0 (s < tan Phi0), settles at any speed (up to the Phi0
capacity, as :mod:`~.settling` deposits) where

    m < h_start  and  no lower neighbour carries a moving layer,

a lower neighbour being one of the 8 inside the lattice whose free surface h + m is below
the cell's, and a moving layer one faster than ``material.stop_speed_cm_s`` (walls do not
count; an open edge counts as moving: mass leaves there). (Counting any layer, however
slow, as moving traps nothing thicker than about 0.005 cm: the stochastic rounding sends
a few quanta ahead of every flow.) The
flow ahead has stopped (a kink), so grains arriving behind it stop too and a stop-up
front climbs; only a layer at least h_start thick (an avalanche) runs over static ground
and restarts it. Without ``h_start_cm`` (0, the default) nothing of it is compiled.
"""


import numpy as np
import taichi as ti

from ca_river.model.params import NEIGH8
from ca_river.model.terms.boundaries import pad, ti_inside, ti_is_wall


@ti.func
def ti_moving(eng: ti.template(), i, j):
    """1 where the cell's layer moves faster than the stop speed, at the start of the step
    (kept in a field before pass 1, which dilutes velocities where grains join a layer)."""
    vx = ti.i64(eng.vel_x[i, j])
    vy = ti.i64(eng.vel_y[i, j])
    fast = vx * vx + vy * vy > ti.i64(eng.p.stop_speed) * ti.i64(eng.p.stop_speed)
    return 1 if eng.mobile[i, j] > 0 and fast else 0


def moving(p, m, vx, vy):
    """:func:`ti_moving` for every cell (bool)."""
    return (m > 0) & (vx * vx + vy * vy > p.stop_speed * p.stop_speed)


@ti.func
def ti_kink(eng: ti.template(), i, j, mc):
    """Whether the layer of ``mc`` quanta at (i, j) is thinner than h_start with nothing rolling below it."""
    trapped = False
    if mc < ti.static(eng.p.h_start_quanta):
        hc = eng.static[i, j] + mc
        lower = False
        rolling = False
        for k in ti.static(range(8)):
            ni, nj = i + ti.static(NEIGH8[k][0]), j + ti.static(NEIGH8[k][1])
            if not ti_is_wall(eng, ni, nj):
                if ti_inside(eng, ni, nj):
                    if eng.static[ni, nj] + eng.mobile[ni, nj] < hc:
                        lower = True
                        if eng.moving[ni, nj] != 0:
                            rolling = True
                else:
                    rolling = True
        trapped = lower and not rolling
    return trapped


def kink(masks, p, h, m, vx, vy):
    """:func:`ti_kink` for every cell (``masks``: the reference's :class:`~.boundaries.Masks`)."""
    hc = h + m
    sp, mp = pad(hc), pad(moving(p, m, vx, vy))
    lower = np.zeros(hc.shape, dtype=bool)
    rolling = np.zeros(hc.shape, dtype=bool)
    for di, dj in NEIGH8:
        ok = masks.open_to(di, dj)
        out = masks.nb(masks.outside, di, dj)
        low = ok & ~out & (masks.nb(sp, di, dj) < hc)
        lower |= low
        rolling |= (low & masks.nb(mp, di, dj)) | (ok & out)
    return (m < p.h_start_quanta) & lower & ~rolling
