"""The source: the funnel's flux lands on the jet's cells.

The funnel delivers floor(F t / V_q) quanta by step t (F = ``source.flux_cm3_s`` until
``source.pour_s``), shared over the jet's cells (``source.jet_radius_cm``, at least the
cells nearest the impact point) by exact cumulative integer weights. With saltation the
grains bounce off radially outward at ``material.restitution`` sqrt(2 g
``source.drop_height_cm``) (capped at vmax) and fly ``material.saltation_cm`` before they
may settle; the cell's velocity and flight are the mass-weighted means.

With ``rules.impact_zone`` (the default since session 8; false: the flight counter above) there is no
flight counter: the rolling layer on the jet's cells (:func:`stirred_cells`) neither settles
nor brakes, as a flying one (the falling grains keep it stirred), while the funnel pours
(``source.pour_s``) and the layer is thinner than what the jet lays on its footprint in one
flight time, h_c = F (``material.saltation_cm`` / bounce speed) / (pi a^2),
a = ``source.jet_radius_cm`` (the cm^2 of the jet, not of its cells: the same at every
cell size); a thicker layer brakes and settles. The grains land with the bounce velocity.
"""


import numpy as np
import taichi as ti

from ca_river.model.terms.intmath import sdiv, ti_sdiv


@ti.func
def ti_pour(eng: ti.template(), k, inject_before, inject_after):
    """Land jet cell ``k``'s quanta of this step; return how many."""
    w = eng.jet_weight[k]
    wsum = ti.i64(eng.kp.jet_weight_total)
    add = (inject_after * w) // wsum - (inject_before * w) // wsum
    if add > 0:
        c = eng.jet_cell[k]
        old = ti.i64(eng.mobile[c])
        total = old + add
        v = eng.jet_vel[k]
        eng.vel_x[c] = ti.cast(ti_sdiv(old * eng.vel_x[c] + add * v[0], total), ti.i32)
        eng.vel_y[c] = ti.cast(ti_sdiv(old * eng.vel_y[c] + add * v[1], total), ti.i32)
        if ti.static(eng.use_flight):
            eng.flight[c] = ti.cast((old * eng.flight[c] + add * eng.kp.flight_steps[None]) // total, ti.i32)
        eng.mobile[c] = ti.cast(total, ti.i32)
    return add


def pour(p, inject_before: int, inject_after: int, mobile, vel_x, vel_y, flight) -> int:
    """:func:`ti_pour` for every jet cell, in place on the arrays; return the quanta landed."""
    wt = np.asarray(p.jet_weights, dtype=np.int64)
    wsum = int(wt.sum())
    add = (inject_after * wt) // wsum - (inject_before * wt) // wsum
    sel = add > 0
    if not sel.any():
        return 0
    cells = np.asarray(p.jet_cells, dtype=np.int64)[sel]
    ci, cj = cells[:, 0], cells[:, 1]
    add = add[sel]
    jv = np.asarray(p.jet_vel, dtype=np.int64)[sel]
    old = mobile[ci, cj]
    tot = old + add
    vel_x[ci, cj] = sdiv(old * vel_x[ci, cj] + add * jv[:, 0], tot)
    vel_y[ci, cj] = sdiv(old * vel_y[ci, cj] + add * jv[:, 1], tot)
    if flight is not None:
        flight[ci, cj] = (old * flight[ci, cj] + add * p.flight_steps) // tot
    mobile[ci, cj] = tot
    return int(add.sum())


def stirred_cells(p) -> np.ndarray:
    """rules.impact_zone: a bool mask of the jet's cells (``p.jet_cells``), where the layer neither
    settles nor brakes."""
    mask = np.zeros((p.nx, p.ny), dtype=bool)
    cells = np.asarray(p.jet_cells, dtype=np.int64)
    mask[cells[:, 0], cells[:, 1]] = True
    return mask
