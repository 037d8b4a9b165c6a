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

The first term is rounded stochastically, floor(E dt excess + u) with u uniform in [0, 1)
drawn per cell and step from the counter hash of (``run.seed``, step, cell) with its own
salt (reflected with ``run.mirror``), so it is unbiased (without ``rules.random``, u = 1/2:
the nearest quantum, deterministic and mirror-symmetric): floored, a layer lifted nothing
while E dt m (b - tan Phi1) / tan Phi1 < 1, a threshold that doubled when the step halved
(docs/model.md, "The river against the Courant number (session 7)").
"""


import numpy as np
import taichi as ti

from ca_river.model.terms.intmath import hash32, ti_hash32

#: The salt of the erosion's rounding draw (a stream apart from the shares' and the species').
SALT_ERODE = 0x6E0D1A5B


@ti.func
def ti_erosion_draw(eng: ti.template(), step, i, j):
    """u of this cell and step in 1/65536 (the cell reflected as the shares' with ``run.mirror``;
    one half without ``rules.random``)."""
    u = ti.i64(1 << 15)
    if ti.static(eng.kp.random):
        cell_i = i
        if eng.mirrored[None] != 0:      # read at run time: a run and its mirror share one compiled core
            cell_i = eng.kp.nx - 1 - i
        x = ti_hash32(ti.cast(eng.hash_key[None], ti.u32) ^ ti.u32(SALT_ERODE), step, cell_i * eng.kp.ny + j)
        u = ti.cast(x >> ti.u32(16), ti.i64)
    return u


def erosion_draw(p, key: int, step: int, cells: np.ndarray) -> np.ndarray:
    """:func:`ti_erosion_draw` for every cell (``cells``: the reference's hash indices)."""
    if not p.random:
        return np.full(cells.shape, 1 << 15, dtype=np.int64)
    return (hash32(key ^ SALT_ERODE, step, cells) >> np.uint32(16)).astype(np.int64)


@ti.func
def ti_lifted(p: ti.template(), hc, mc, steepest, room, slow, thick, u):
    """Quanta of bed the layer lifts this step (0 where it does not erode); ``u``: its draw."""
    ero = ti.i64(0)
    erodes = (not slow) and steepest > p.stop_slope[None]
    if ti.static(p.on("thick_quanta")):
        erodes = erodes and thick
    if erodes:
        excess = (steepest - p.stop_slope[None]) * ti.i64(mc) // p.stop_slope[None]
        ero = (excess * p.erosion_q16[None] + u) // 65536
        ero = ti.min(ti.min(ero, room), ti.i64(hc))
    return ero


def lifted(p, h, m, steepest, room, slow, thick, u):
    """:func:`ti_lifted` for every cell (``u``: :func:`erosion_draw`)."""
    erodes = ~slow & (steepest > p.stop_slope)
    if p.thick_quanta > 0:
        erodes &= thick
    excess = (steepest - p.stop_slope) * m // p.stop_slope
    ero = np.minimum(np.minimum((excess * p.erosion_q16 + u) // 65536, room), h)
    return np.where(erodes, ero, 0)
