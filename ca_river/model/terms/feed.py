"""Feed-aware stopping (issue 14, a research term): a slow layer that is still being fed keeps rolling.

Each cell remembers ``fed``, the quanta it gathered from its neighbours in the last step's
pass 3 (the funnel's grains are not counted). With ``material.feed_flux_cm2_s`` = q_min > 0
the feed *holds* a slow, landed layer mobile, i.e. exempts it from the stop-speed settling
clauses of :mod:`~.settling` (which ones: ``rules.feed_holds``), where

    fed * dx / dt * q_cm >= q_min      (a flux per cell width, cm^2/s),

compared exactly as ``fed * 65536 >= feed_q16`` with ``feed_q16`` = q_min dt / (q_cm dx)
in 1/65536 quanta per step. ``rules.feed_holds`` says which layers the feed holds:

- ``all``: every slow layer, a pond (free surface below Phi1) too: the M1/M2 hybrid, a
  continuously fed stream keeps flowing however slow, a starved front stops;
- ``above_phi1``: exempt from ``rules.rest_static`` and ``rules.thin_layer`` only (a pond settles
  whether fed or not);
- ``at_rest``: only a thick layer come to a full stop, the clause the at-rest settling rule
  added in session 4 (does a stopped but fed layer staying mobile restore the halved stop
  speed's continuous small heap?).

Without ``feed_flux_cm2_s`` (0, the
default) neither the field nor its arithmetic is compiled.
"""


import numpy as np
import taichi as ti

from ca_river.model.params import NEIGH8
from ca_river.model.terms.boundaries import pad, ti_inside


@ti.func
def ti_received(eng: ti.template(), i, j):
    """Quanta cell (i, j) gathers from its 8 neighbours this step (pass 3)."""
    got = 0
    for k in ti.static(range(8)):
        si, sj = i - ti.static(NEIGH8[k][0]), j - ti.static(NEIGH8[k][1])  # we are its k-th neighbour
        if ti_inside(eng, si, sj):
            share = eng.send[si, sj, k]
            if share > 0:
                got += share
    return got


@ti.func
def ti_held(p: ti.template(), fed, thick, at_rest):
    """Whether the last step's feed of ``fed`` quanta holds a slow layer mobile above Phi1."""
    held = ti.i64(fed) * 65536 >= ti.i64(p.feed_q16)
    if ti.static(p.feed_mode == 3):
        held = held and thick and at_rest
    return held


def received(masks, shares):
    """:func:`ti_received` for every cell (``masks``: the reference's :class:`~.boundaries.Masks`)."""
    got = np.zeros(masks.shape, dtype=np.int64)
    for (di, dj), share in zip(NEIGH8, shares):
        s = masks.nb(pad(share), -di, -dj)
        got += np.where(s > 0, s, 0)
    return got


def held(p, fed, thick, at_rest):
    """:func:`ti_held` for every cell."""
    out = fed * 65536 >= p.feed_q16
    if p.feed_mode == 3:
        out &= thick & at_rest
    return out
