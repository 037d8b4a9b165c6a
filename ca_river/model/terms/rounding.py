"""Stochastic rounding: integer shares of the moved mass, with no handedness.

A layer of m quanta moving at ``speed`` (velocity units; VEL_ONE = one cell per step)
moves m speed / VEL_ONE quanta, split over the 8 neighbours in proportion to the
transport weights (frac_k = w_k / sum w, fixed point). With ``rules.random`` the shares
are rounded cumulatively, so that they are unbiased and never add up to more than m:

    share_k = floor((mm C_k + u) / S) - floor((mm C_(k-1) + u) / S),

C the running sum of frac in compass order from a start and in a sense both drawn per
cell and step from a counter hash of (seed, step, cell), u a uniform offset from the same
draw (a fixed order would give the lattice a handedness: the last neighbour would take
every leftover). With ``run.mirror`` the draws are those of the cell's mirror image
about x = 0, start and sense reflected, so a symmetric scene runs as its exact mirror.
Without ``rules.random`` each share is floored on its own (mirror-symmetric).
"""


import numpy as np
import taichi as ti

from ca_river.model.params import COMPASS8, VEL_ONE
from ca_river.model.terms.intmath import hash32, ti_hash32

#: Fixed-point scale of mm * frac (frac has 16 fractional bits).
_SCALE = VEL_ONE << 16


@ti.func
def ti_draw(eng: ti.template(), step, i, j):
    """(offset u, rank of each neighbour in this cell's rounding order) for this step."""
    cell_i = i
    mirrored = eng.mirrored[None] != 0     # read at run time: a run and its mirror share one compiled core
    if mirrored:
        cell_i = eng.kp.nx - 1 - i
    x = ti_hash32(ti.cast(eng.hash_key[None], ti.u32), step, cell_i * eng.kp.ny + j)
    u = ti.cast(x >> ti.u32(8), ti.i64) << 4
    start = ti.cast(x & ti.u32(7), ti.i32)
    sense = 1 - 2 * ti.cast((x >> ti.u32(3)) & ti.u32(1), ti.i32)
    if mirrored:     # x -> -x takes compass place a to 4 - a and reverses the sense
        start = (4 - start) & 7
        sense = -sense
    rank = ti.Vector([0] * 8)
    for k in ti.static(range(8)):
        rank[k] = (sense * (ti.static(COMPASS8[k]) - start)) & 7
    return u, rank


@ti.func
def ti_fractions(weight, total):
    """frac_k = w_k / total in 16-bit fixed point (one division: w * recip <= 2^48)."""
    recip = (ti.i64(1) << 48) // total
    frac = ti.Vector([ti.i64(0)] * 8)
    for k in ti.static(range(8)):
        frac[k] = (weight[k] * recip) >> 32
    return frac


@ti.func
def ti_shares(eng: ti.template(), step, i, j, mm, frac):
    """The 8 integer shares of ``mm`` = m * speed."""
    share = ti.Vector([0] * 8)
    if ti.static(eng.kp.random):
        u, rank = ti_draw(eng, step, i, j)
        for k in ti.static(range(8)):
            before = ti.i64(0)
            for k2 in ti.static(range(8)):
                if rank[k2] < rank[k]:
                    before += frac[k2]
            share[k] = ti.cast((mm * (before + frac[k]) + u) // _SCALE - (mm * before + u) // _SCALE, ti.i32)
    else:
        for k in ti.static(range(8)):
            share[k] = ti.cast(mm * frac[k] // _SCALE, ti.i32)
    return share


def fractions(weights, total_safe):
    """:func:`ti_fractions` for every cell."""
    recip = (1 << 48) // total_safe
    return [(w * recip) >> 32 for w in weights]


def shares(p, key, step, cells, mm, fracs, go):
    """:func:`ti_shares` for every cell that moves (``go``); ``cells``: the hash's cell indices."""
    if not p.random:
        return [np.where(go, mm * f // _SCALE, 0) for f in fracs]
    x = hash32(key, step, cells)
    u = (x >> np.uint32(8)).astype(np.int64) << 4
    start = (x & np.uint32(7)).astype(np.int64)
    sense = 1 - 2 * ((x >> np.uint32(3)) & np.uint32(1)).astype(np.int64)
    if p.mirror:
        start, sense = (4 - start) & 7, -sense
    # the running sum in drawn order: rank r is the neighbour at compass place (start + sense r) & 7
    by_compass = np.stack([fracs[COMPASS8.index(a)] for a in range(8)])
    places = (start[None] + sense[None] * np.arange(8)[:, None, None]) & 7
    cum = np.cumsum(np.take_along_axis(by_compass, places, axis=0), axis=0)
    out = []
    for k in range(8):
        rank = ((sense * (COMPASS8[k] - start)) & 7)[None]
        upto = np.take_along_axis(cum, rank, axis=0)[0]
        before = upto - fracs[k]
        out.append(np.where(go, (mm * upto + u) // _SCALE - (mm * before + u) // _SCALE, 0))
    return out
