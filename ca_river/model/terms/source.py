"""The source: the funnel's flux lands on the jet's cells.

The funnel delivers floor(F t / V_q) quanta by step t (F = ``source.flux_cm3_s`` until
``source.pour_s``), shared over the jet's cells (``source.jet_radius_cm``, at least the
cells nearest the impact point) by exact cumulative integer weights. With saltation the
grains bounce off radially outward at ``material.restitution`` sqrt(2 g
``source.drop_height_cm``) (capped at vmax) and fly ``material.saltation_cm`` before they
may settle; the cell's velocity and flight are the mass-weighted means.

With ``rules.saltation_ring`` (research term, issue 15) the grains have already flown: the
jet's cells are those of the ring r in [R - a, R + a] about the impact point (R =
``material.saltation_cm``, a = ``source.jet_radius_cm``), each weighted by its area inside
the ring (:func:`ring_weights`, sampled on a sub-grid in cm, so the ring is the same at every
cell size), and they land moving radially outward at the bounce speed, with no flight
counter (the flight field does not exist).

With ``rules.saltation_joins`` (research term, issue 15) grains landing on a rolling layer
at least ``rules.thick_cm`` thick do not bounce: they join it with its velocity and bring
no flight (the cell's flight is diluted by their mass); on a thinner layer they bounce as
above.

With ``rules.impact_zone`` (research term, issue 15) there is no flight counter: the rolling
layer on the jet's cells (:func:`stirred_cells`) neither settles nor brakes, as a flying one
(the falling grains keep it stirred), while it is thinner than what the jet lays on its
footprint in one flight time, h_c = F (``material.saltation_cm`` / bounce speed) / (pi a^2),
a = ``source.jet_radius_cm`` (the cm^2 of the jet, not of its cells: the same at every
cell size); a thicker layer brakes and settles. The grains land with the bounce velocity.
"""


import numpy as np
import taichi as ti

#: Sub-samples per cell side for the ring's cell areas (weights up to RING_SUB**2 per cell).
RING_SUB = 32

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
        joins = False
        if ti.static(eng.kp.saltation_joins):
            joins = old >= eng.kp.thick_quanta[None]
        if joins:   # grains landing on a thick layer join it: its velocity, no flight of their own
            if ti.static(eng.use_flight):
                eng.flight[c] = ti.cast((old * eng.flight[c]) // total, ti.i32)
        else:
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
    joins = (old >= p.thick_quanta) if p.saltation_joins else np.zeros(old.shape, dtype=bool)
    vel_x[ci, cj] = np.where(joins, vel_x[ci, cj], sdiv(old * vel_x[ci, cj] + add * jv[:, 0], tot))
    vel_y[ci, cj] = np.where(joins, vel_y[ci, cj], sdiv(old * vel_y[ci, cj] + add * jv[:, 1], tot))
    if flight is not None:
        flight[ci, cj] = np.where(joins, old * flight[ci, cj], old * flight[ci, cj] + add * p.flight_steps) // tot
    mobile[ci, cj] = tot
    return int(add.sum())


def ring_weights(di, dj, dx_cm: float, inner_cm: float, outer_cm: float, flat_j: bool = False) -> np.ndarray:
    """Each cell's area inside the ring ``inner_cm <= r <= outer_cm``, in 1/RING_SUB**2 of a cell.

    ``di``, ``dj``: the cells' centres from the impact point, in cells. The area is counted
    on a RING_SUB x RING_SUB sub-grid of each cell, in cm, so the ring's total area (and the
    flux density on it) does not depend on the cell size. ``flat_j``: a line source (the
    Hele-Shaw cell's gap), distances along i only, so a cell's weight is its length inside
    the two segments.

    Examples
    --------
    >>> ii, jj = np.meshgrid(np.arange(-20, 21), np.arange(-20, 21), indexing="ij")
    >>> w = ring_weights(ii, jj, 0.05, 0.45, 0.75)
    >>> round(float(w.sum()) / RING_SUB**2 * 0.05**2 / (np.pi * (0.75**2 - 0.45**2)), 3)
    1.0
    """
    sub = (np.arange(RING_SUB) + 0.5) / RING_SUB - 0.5
    u = (np.asarray(di, dtype=np.float64)[..., None] + sub) * dx_cm
    if flat_j:
        r = np.abs(u)
        inside = (r >= inner_cm) & (r <= outer_cm)
        return inside.sum(axis=-1).astype(np.int64) * RING_SUB
    v = (np.asarray(dj, dtype=np.float64)[..., None] + sub) * dx_cm
    r = np.hypot(u[..., :, None], v[..., None, :])
    inside = (r >= inner_cm) & (r <= outer_cm)
    return inside.sum(axis=(-2, -1)).astype(np.int64)


def stirred_cells(p) -> np.ndarray:
    """rules.impact_zone: a bool mask of the jet's cells (``p.jet_cells``), where the layer neither settles nor brakes."""
    mask = np.zeros((p.nx, p.ny), dtype=bool)
    cells = np.asarray(p.jet_cells, dtype=np.int64)
    mask[cells[:, 0], cells[:, 1]] = True
    return mask
