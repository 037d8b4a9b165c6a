"""Frozen-block skipping (``numerics.skip_frozen``): a numerical device, not a rule.

The lattice is cut into BLOCK x BLOCK blocks; a block sleeps while nothing moved or
changed within AWAKE_HALO cells of it in the last step (the 16-neighbour reach of the
failure test, 2 cells, plus one cell of motion), which provably leaves the same bits: a
cell whose whole neighbourhood is unchanged and at rest computes nothing new. The passes
visit only the cells of a work list of awake blocks, rebuilt once per step from the wake
flags, so that a sleeping block costs nothing. Kernel-only:
the numpy reference visits every cell, and the tests compare the two.
"""


import taichi as ti

from ca_river.model.params import AWAKE_HALO, BLOCK


@ti.func
def ti_block_cell(eng: ti.template(), t):
    """The cell (i, j) of the ``t``-th visit of a pass: cell ``t % BLOCK**2`` (row by row) of the
    block ``eng.block_list[t // BLOCK**2]`` (may lie beyond the lattice's edge: callers test it)."""
    block = eng.block_list[t // (BLOCK * BLOCK)]
    offset = t % (BLOCK * BLOCK)
    return (block // eng.awake_next.shape[1]) * BLOCK + offset // BLOCK, \
        (block % eng.awake_next.shape[1]) * BLOCK + offset % BLOCK


@ti.func
def ti_wake_around(eng: ti.template(), i, j):
    """Wake the block of (i, j) and each neighbouring block within AWAKE_HALO cells of it."""
    bi, bj = i // BLOCK, j // BLOCK
    oi, oj = i % BLOCK, j % BLOCK
    for a in ti.static(range(-1, 2)):
        for b in ti.static(range(-1, 2)):
            near_i = True
            near_j = True
            if ti.static(a == -1):
                near_i = oi < AWAKE_HALO
            if ti.static(a == 1):
                near_i = oi >= BLOCK - AWAKE_HALO
            if ti.static(b == -1):
                near_j = oj < AWAKE_HALO
            if ti.static(b == 1):
                near_j = oj >= BLOCK - AWAKE_HALO
            ni, nj = bi + a, bj + b
            if near_i and near_j and 0 <= ni < eng.awake_next.shape[0] and 0 <= nj < eng.awake_next.shape[1]:
                # every writer stores the same 1, so the race is benign; reading first
                # keeps the common case (already awake) a cached load, not a store
                if eng.awake_next[ni, nj] == 0:
                    eng.awake_next[ni, nj] = 1
