"""Gather: each cell collects what its neighbours sent, with its momentum (and its flight).

The new layer is what stayed plus what arrived, m' = (m - sum_k s_k) + sum_k r_k, and its
velocity is the mass-weighted mean of the senders' velocity vectors (what stays keeps the
cell's own): momentum travels with mass. Giving each share the lattice direction it moved
along instead cancelled 17 % of a spreading layer's speed per step. With saltation the
steps still to fly are averaged the same way.
"""


import numpy as np
import taichi as ti

from ca_river.model.params import NEIGH8
from ca_river.model.terms.boundaries import pad, ti_inside
from ca_river.model.terms.intmath import rdiv, ti_rdiv


@ti.func
def ti_gather(eng: ti.template(), i, j):
    """(mass, vx, vy, flight) of cell (i, j) after the exchange of shares."""
    stay = eng.mobile2[i, j]
    for k in ti.static(range(8)):
        stay -= eng.send[i, j, k]
    mass = ti.i64(stay)
    mom_x = ti.i64(0)
    mom_y = ti.i64(0)
    fly = ti.i64(0)
    if ti.static(eng.use_flight):
        fly = ti.i64(stay) * eng.flight2[i, j]
    if stay > 0:  # what stays is the upstream part of a moving layer
        mom_x = ti.i64(stay) * eng.vel2_x[i, j]
        mom_y = ti.i64(stay) * eng.vel2_y[i, j]
    for k in ti.static(range(8)):
        si, sj = i - ti.static(NEIGH8[k][0]), j - ti.static(NEIGH8[k][1])  # we are its k-th neighbour
        if ti_inside(eng, si, sj):
            got = eng.send[si, sj, k]
            if got > 0:
                mass += got
                mom_x += ti.i64(got) * eng.vel2_x[si, sj]
                mom_y += ti.i64(got) * eng.vel2_y[si, sj]
                if ti.static(eng.use_flight):
                    fly += ti.i64(got) * eng.flight2[si, sj]
    vx = 0
    vy = 0
    flight = 0
    if mass > 0:
        vx = ti.cast(ti_rdiv(mom_x, mass), ti.i32)
        vy = ti.cast(ti_rdiv(mom_y, mass), ti.i32)
        flight = ti.cast(fly // mass, ti.i32)
    return mass, vx, vy, flight


def gather(masks, m2, shares, vel2_x, vel2_y, flight2):
    """:func:`ti_gather` for every cell: (mass, vx, vy, flight or None)."""
    stay = m2 - sum(shares)
    mass = stay.copy()
    keep = stay > 0
    mom_x = np.where(keep, stay * vel2_x, 0)
    mom_y = np.where(keep, stay * vel2_y, 0)
    fly = stay * flight2 if flight2 is not None else None
    v2xp, v2yp = pad(vel2_x), pad(vel2_y)
    f2p = pad(flight2) if flight2 is not None else None
    for (di, dj), share in zip(NEIGH8, shares):
        got = masks.nb(pad(share), -di, -dj)     # we are the sender's k-th neighbour
        got = np.where(got > 0, got, 0)
        mass += got
        mom_x += got * masks.nb(v2xp, -di, -dj)
        mom_y += got * masks.nb(v2yp, -di, -dj)
        if fly is not None:
            fly += got * masks.nb(f2p, -di, -dj)
    has = mass > 0
    mass_safe = np.where(has, mass, 1)
    flight = np.where(has, fly // mass_safe, 0) if fly is not None else None
    return mass, np.where(has, rdiv(mom_x, mass_safe), 0), np.where(has, rdiv(mom_y, mass_safe), 0), flight
