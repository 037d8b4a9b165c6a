"""Hysteretic restart (issue 14): a thin layer does not advance onto ground that has stopped.

With ``material.h_start_cm`` = h_start > 0, a rolling layer of m quanta, out of flight,
whose free surface is below its Phi0 (s < tan Phi0), settles at any speed (up to the Phi0
capacity, as :mod:`~.settling` deposits) where

    m < h_start  and  no lower neighbour carries a rolling layer,

a lower neighbour being one of the 8 inside the lattice whose free surface h + m is below
the cell's (walls do not count; an open edge counts as moving: mass leaves there). The
flow ahead has stopped (a kink), so grains arriving behind it stop too and a stop-up
front climbs; only a layer at least h_start thick (an avalanche) runs over static ground
and restarts it. Without ``h_start_cm`` (0, the default) nothing of it is compiled.
"""


import numpy as np
import taichi as ti

from ca_river.model.params import NEIGH8
from ca_river.model.terms.boundaries import pad, ti_inside, ti_is_wall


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
                        if eng.mobile[ni, nj] > 0:
                            rolling = True
                else:
                    rolling = True
        trapped = lower and not rolling
    return trapped


def kink(masks, p, h, m):
    """:func:`ti_kink` for every cell (``masks``: the reference's :class:`~.boundaries.Masks`)."""
    hc = h + m
    sp, mp = pad(hc), pad(m)
    lower = np.zeros(hc.shape, dtype=bool)
    rolling = np.zeros(hc.shape, dtype=bool)
    for di, dj in NEIGH8:
        ok = masks.open_to(di, dj)
        out = masks.nb(masks.outside, di, dj)
        low = ok & ~out & (masks.nb(sp, di, dj) < hc)
        lower |= low
        rolling |= (low & (masks.nb(mp, di, dj) > 0)) | (ok & out)
    return (m < p.h_start_quanta) & lower & ~rolling
