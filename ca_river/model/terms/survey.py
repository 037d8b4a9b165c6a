"""The 16-neighbour survey of a cell's bed and free surface, read by the exchange terms.

For each open neighbour k at distance d_k (axes, diagonals and knight moves; weights
1/d_k make the static test nearly isotropic, about 3 %), with h the static height and
m the rolling layer (quanta; slopes in SLOPE_ONE units per quantum per cell):

- ``steepest``  = max_k (h - h_k) / d_k, the bed's steepest drop;
- ``surface``   = max_k (h + m - h_k - m_k) / d_k, the free surface's steepest drop;
- ``capacity``  = min_k (tan Phi0 d_k - (h - h_k)), the quanta the cell can gain before its
  bed is steeper than its own Phi0 towards some neighbour;
- ``release``   = max_k over bed drops steeper than Phi0 of (s_k - (tan Phi0 - relax)) d_k;
- ``room`` (only with ``rules.erosion_per_s``) = max_k ((h - h_k) - tan Phi1 d_k), the depth the bed
  can lose before it is no steeper than Phi1 towards its steepest neighbour.

Off the lattice counts as empty ground (height 0) where it is open, and not at all where
it is blocked (:mod:`.boundaries`).
"""


import numpy as np
import taichi as ti

from ca_river.model.params import INV_DIST, STENCIL
from ca_river.model.terms.boundaries import ti_inside, ti_is_wall

#: ``capacity`` where no neighbour limits it.
NO_LIMIT = 1 << 40


@ti.func
def ti_survey(eng: ti.template(), i, j, rest):
    """(steepest, surface, capacity, release, room) of cell (i, j), whose tan Phi0 is ``rest``."""
    hc = eng.static[i, j]
    mc = eng.mobile[i, j]
    steepest = ti.i64(0)
    surface = ti.i64(0)
    capacity = ti.i64(NO_LIMIT)
    release = ti.i64(0)
    room = ti.i64(0)
    for k in ti.static(range(len(STENCIL))):
        ni, nj = i + ti.static(STENCIL[k][0]), j + ti.static(STENCIL[k][1])
        if not ti_is_wall(eng, ni, nj):
            hn = 0
            mn = 0
            if ti_inside(eng, ni, nj):
                hn = eng.static[ni, nj]
                mn = eng.mobile[ni, nj]
            drop = ti.i64(hc - hn)
            slope = drop * ti.static(INV_DIST[k])
            steepest = ti.max(steepest, slope)
            surface = ti.max(surface, ti.i64(hc + mc - hn - mn) * ti.static(INV_DIST[k]))
            capacity = ti.min(capacity, rest // ti.static(INV_DIST[k]) - drop)
            if slope > rest:
                release = ti.max(release, (slope - (rest - eng.kp.relax_drop[None])) // ti.static(INV_DIST[k]))
            if ti.static(eng.kp.on("erosion_q16")):
                room = ti.max(room, drop - eng.kp.stop_slope[None] // ti.static(INV_DIST[k]))
    return steepest, surface, capacity, release, room


def survey(masks, p, h: np.ndarray, m: np.ndarray, rest: np.ndarray):
    """:func:`ti_survey` for every cell (``masks``: the reference's :class:`.boundaries.Masks`)."""
    from ca_river.model.terms.boundaries import pad

    hp, mp = pad(h), pad(m)
    steepest = np.zeros(h.shape, dtype=np.int64)
    surface = np.zeros(h.shape, dtype=np.int64)
    capacity = np.full(h.shape, NO_LIMIT, dtype=np.int64)
    release = np.zeros(h.shape, dtype=np.int64)
    room = np.zeros(h.shape, dtype=np.int64)
    for (di, dj), inv in zip(STENCIL, INV_DIST):
        ok = masks.open_to(di, dj)
        hn, mn = masks.nb(hp, di, dj), masks.nb(mp, di, dj)
        drop = h - hn
        slope = drop * inv
        steepest = np.where(ok, np.maximum(steepest, slope), steepest)
        surface = np.where(ok, np.maximum(surface, (h + m - hn - mn) * inv), surface)
        capacity = np.where(ok, np.minimum(capacity, rest // inv - drop), capacity)
        fail = ok & (slope > rest)
        release = np.where(fail, np.maximum(release, (slope - (rest - p.relax_drop)) // inv), release)
        if p.erosion_q16 > 0:
            room = np.where(ok, np.maximum(room, drop - p.stop_slope // inv), room)
    return steepest, surface, capacity, release, room
