"""Erosion (BCRE exchange): a moving layer on a bed steeper than Phi1 lifts part of it.

A rolling layer of m quanta, faster than ``material.stop_speed_cm_s``, on a bed of slope
b > tan Phi1 (and, with ``rules.thick_cm``, thicker than it: thin flows deposit, only
thick ones dig) lifts per step

    e = min(E dt m (b - tan Phi1) / tan Phi1, room, h)

quanta of its bed (E = ``rules.erosion_per_s``, a rate per second, so the erosion per
second does not depend on the time step; E dt at most 1; ``room`` from the survey: never below the
Phi1 drop to the steepest neighbour), so a river digs its bed towards Phi1 (Bouchaud,
Cates, Ravi Prakash, Edwards 1994). The lifted grains join at rest. Compiled only when
``rules.erosion_per_s`` > 0.
"""


import numpy as np
import taichi as ti


@ti.func
def ti_lifted(p: ti.template(), hc, mc, steepest, room, slow, thick):
    """Quanta of bed the layer lifts this step (0 where it does not erode)."""
    ero = ti.i64(0)
    erodes = (not slow) and steepest > p.stop_slope[None]
    if ti.static(p.on("thick_quanta")):
        erodes = erodes and thick
    if erodes:
        excess = (steepest - p.stop_slope[None]) * ti.i64(mc) // p.stop_slope[None]
        ero = excess * p.erosion_q16[None] // 65536
        ero = ti.min(ti.min(ero, room), ti.i64(hc))
    return ero


def lifted(p, h, m, steepest, room, slow, thick):
    """:func:`ti_lifted` for every cell."""
    erodes = ~slow & (steepest > p.stop_slope)
    if p.thick_quanta > 0:
        erodes &= thick
    excess = (steepest - p.stop_slope) * m // p.stop_slope
    ero = np.minimum(np.minimum(excess * p.erosion_q16 // 65536, room), h)
    return np.where(erodes, ero, 0)
