"""``ca-river experiment stability``: every stiff or extreme scene is right, or refused with one sentence.

Each case is a short run on a small table (:data:`SMALL`, 3.2 cm at dx 0.1 cm, so 32^2
cells): the funnel pours for ``pour_s`` seconds, then the pile relaxes for ``relax_s``
(at most :data:`MAX_STEPS` steps in all). At :data:`SAMPLES` moments the state is checked
against each invariant of :mod:`ca_river.running.invariants`, and the worst value is kept,
one column each:

- ``min_layer_cm``: the lowest static or rolling layer (``no_negative_layer``: >= 0);
- ``finite``: every field and counter is finite;
- ``max_cells_per_step`` against ``courant_bound_cells`` (``in_courant``): the fastest layer
  moves no further in a step than vmax allows (the time step is inside its Courant bound);
- ``max_slope_excess_deg`` (``static_slope_ok``): the steepest static slope minus its cell's
  Phi0, at most :data:`~ca_river.running.invariants.SLOPE_TOLERANCE_DEG`.

Then two physical checks. Where a pile forms (a footprint of at least
:data:`MIN_PILE_CELLS` cells' radius, and on a closed boundary no more poured than the cone
at Phi0 that fits inside: a filled box is flat), its flank (median over azimuth of the slope between
0.3 and 0.8 of the footprint radius) must lie in the band of :func:`flank_band_deg`, from
``min(Phi1, Phi0 - relax)`` to ``Phi0``, widened by the quenched scatter of Phi0 and by
:data:`FLANK_TOL_DEG` (the rules stop grains between Phi1 and Phi0 and relax a failing cell
to ``relax_deg`` below Phi0).
Mass leaves only where the boundary is open: on a closed boundary (``bci``, ``box``) the
outflow is 0, and on every boundary the mass residual is exactly 0.

The run-time speed-cap check of the runner (:class:`~ca_river.running.invariants.SpeedCapMonitor`)
is applied at the same samples (``max_cap_share``: the largest share of the rolling cells held
at the cap over a sample interval); where it stops the run, the case is ``failed`` with its
sentence in ``message`` (the run would exit 3).

A case is ``ok`` when all hold, ``wrong`` (the failing checks in ``message``) when one does
not, ``failed`` when the speed-cap check stopped it, ``refused`` when the scene loader refuses
it (its sentence in ``message``), ``error`` when anything else raised. ``stability.csv`` has one row per case.
"""

from __future__ import annotations

import math
import time
from pathlib import Path

import numpy as np

from ca_river.errors import SceneError
from ca_river.model.params import INV_DIST, SLOPE_ONE, STENCIL, VEL_ONE, make_params, stop_pouring_after
from ca_river.model.scene import load_scene
from ca_river.observe import river
from ca_river.observe.observables import footprint_radius_cm, impact_centre
from ca_river.running.io import write_csv
from ca_river.running.invariants import (COURANT_SLACK, SLOPE_TOLERANCE_DEG, InvariantViolation, SpeedCapMonitor,
                                         static_slope_excess)

COLUMNS = ["case", "sets", "outcome", "message", "no_negative_layer", "min_layer_cm", "finite", "in_courant",
           "max_cells_per_step", "courant_bound_cells", "static_slope_ok", "max_slope_excess_deg",
           "max_cap_share", "pile", "no_cone_because", "flank_deg", "flank_lo_deg", "flank_hi_deg", "flank_ok", "boundary", "outflow_cm3",
           "outflow_ok", "mass_residual_cm3", "above_rest_cells_at_end", "cap_hits_per_step", "dt_ms", "steps",
           "sim_s", "wall_s"]

#: The base of every case unless it sets the lattice itself: a 3.2 cm table (32^2 cells at dx 0.1).
SMALL = ["lattice.size_cm=3.2"]
#: Moments at which the invariants are checked, and the most steps a case may take.
SAMPLES = 8
MAX_STEPS = 40_000
#: A pile forms where its footprint's radius spans at least this many cells.
MIN_PILE_CELLS = 4
#: Degrees the measured flank may lie outside its band: the slope is read between 0.3 and 0.8
#: of a footprint 4-16 cells in radius, so over 2-8 cells (one height quantum of a cell in 2
#: cells is already 0.1 deg; the crater's rim and the square table's corners spread it further).
FLANK_TOL_DEG = 2.0


def _case(name: str, *sets: str, pour: float = 4.0, relax: float = 2.0, base: list[str] | None = None) -> tuple:
    return (name, (SMALL if base is None else base) + list(sets), pour, relax)


def _key_extremes() -> list[tuple]:
    """Each numeric key at the ends of its accepted range (or at the first value refused)."""
    fine = ["lattice.size_cm=0.32", "source.flux_cm3_s=0.01", "source.jet_radius_cm=0.01", "material.saltation_cm=0.03"]
    return [
        _case("dx 0.005 cm (finest; a 0.32 cm table, scene scaled)", "lattice.dx_cm=0.005", *fine, pour=0.5, relax=0.5,
              base=[]),
        _case("dx 0.2 cm (coarsest always accepted)", "lattice.dx_cm=0.2"),
        _case("dx 5 cm (refused: too coarse)", "lattice.dx_cm=5"),
        _case("table of one cell (refused: fewer than 8 cells)", "lattice.size_cm=0.1", base=[]),
        _case("table of 8 cells (smallest accepted)", "lattice.size_cm=0.8", base=[]),
        _case("table 1e4 cm (refused: memory)", "lattice.size_cm=10000", base=[]),
        _case("flux 0", "source.flux_cm3_s=0"),
        _case("flux 1e-4 cm3/s", "source.flux_cm3_s=1e-4"),
        _case("flux 100 cm3/s (refused: jet layer)", "source.flux_cm3_s=100", pour=0.5),
        _case("flux 2 cm3/s, 12 cm table (a jet layer of 0.55 run-outs)", "source.flux_cm3_s=2", pour=30.0,
              relax=3.0, base=[]),
        _case("flux 2.3 cm3/s (refused: jet layer; 30.3 deg on the 12 cm table)", "source.flux_cm3_s=2.3"),
        _case("flux 101 cm3/s (refused: range)", "source.flux_cm3_s=101"),
        _case("drop height 0", "source.drop_height_cm=0"),
        _case("drop height 100 cm", "source.drop_height_cm=100"),
        _case("jet radius 0 (refused: stirred jet cells)", "source.jet_radius_cm=0"),
        _case("jet radius 0.074 cm (thinnest accepted; a stirred layer of 0.8 cm: no cone yet)",
              "source.jet_radius_cm=0.074"),
        _case("jet radius 0.074 cm, 12 cm table", "source.jet_radius_cm=0.074", pour=30.0, relax=3.0, base=[]),
        _case("jet radius 0, flight counter", "source.jet_radius_cm=0", "rules.impact_zone=false"),
        _case("jet radius 1.5 cm (just inside the half-table)", "source.jet_radius_cm=1.5"),
        _case("jet radius 100 cm (refused: wider than the table)", "source.jet_radius_cm=100"),
        _case("impact point on the table's edge", "source.x_cm=1.6"),
        _case("impact point off the table (refused)", "source.x_cm=1.7"),
        _case("pour_s 0", "source.pour_s=0"),
        _case("Phi0 = 80 deg", "material.rest_angle_deg=80"),
        _case("Phi0 = 85 deg (refused: range)", "material.rest_angle_deg=85"),
        _case("Phi0 = Phi1 = 80 deg (flux 1.5: a pile 10 cells in radius)", "material.rest_angle_deg=80",
              "material.stop_angle_deg=80", "source.flux_cm3_s=1.5"),
        _case("Phi0 = 3, Phi1 = 2 deg (issue 15; refused: below 20 deg)", "material.rest_angle_deg=3",
              "material.stop_angle_deg=2"),
        _case("Phi0 = 20, Phi1 = 17 deg (smallest accepted), 12 cm table", "material.rest_angle_deg=20",
              "material.stop_angle_deg=17", pour=20.0, relax=2.0, base=[]),
        _case("Phi0 = 75, Phi1 = 70 deg (issue 15)", "material.rest_angle_deg=75", "material.stop_angle_deg=70"),
        _case("Phi1 = 36.49 deg (hysteresis 0.01 deg)", "material.stop_angle_deg=36.49"),
        _case("Phi1 = 1 deg (refused: top speed below the stop speed)", "material.stop_angle_deg=1"),
        _case("Phi1 > Phi0 (refused)", "material.stop_angle_deg=40"),
        _case("run-out 0.001 cm (refused: issue 15)", "material.runout_cm=0.001"),
        _case("run-out 0.016 cm (refused: jet layer)", "material.runout_cm=0.016"),
        _case("run-out 0.016 cm, flux 0.01 (shortest accepted)", "material.runout_cm=0.016", "source.flux_cm3_s=0.01",
              "source.pour_s=4"),
        _case("run-out 0.1 cm (refused: jet layer)", "material.runout_cm=0.1"),
        _case("run-out 0.16 cm (shortest accepted at the default jet)", "material.runout_cm=0.16"),
        _case("run-out 0.05 cm, jet radius 0.35 cm", "material.runout_cm=0.05", "source.jet_radius_cm=0.35"),
        _case("run-out 0.1 cm at dx 0.05 cm", "material.runout_cm=0.1", "lattice.dx_cm=0.05"),
        _case("run-out 100 cm", "material.runout_cm=100"),
        _case("saltation 0", "material.saltation_cm=0"),
        _case("saltation 1e4 cm (refused: stirred jet cells)", "material.saltation_cm=1e4"),
        _case("saltation 1.2 cm", "material.saltation_cm=1.2"),
        _case("saltation 2.4 cm (a stirred layer of 0.77 cm on a 0.67 cm pile: no cone yet)", "material.saltation_cm=2.4"),
        _case("saltation 2.4 cm, 12 cm table", "material.saltation_cm=2.4", pour=30.0, relax=3.0, base=[]),
        _case("saltation 2.6 cm (refused: jet layer)", "material.saltation_cm=2.6"),
        _case("saltation 1e4 cm, flight counter", "material.saltation_cm=1e4", "rules.impact_zone=false"),
        _case("restitution 0", "material.restitution=0"),
        _case("restitution 1", "material.restitution=1"),
        _case("h_stop 0 (refused: with the pond deposition)", "material.h_stop_cm=0"),
        _case("h_stop 0 + deposition 0", "material.h_stop_cm=0", "rules.deposition_per_s=0"),
        _case("h_stop 10 cm", "material.h_stop_cm=10"),
        _case("stop speed 0.1 (refused: range)", "material.stop_speed_cm_s=0.1"),
        _case("stop speed 0.3 (smallest accepted)", "material.stop_speed_cm_s=0.3"),
        _case("stop speed 1e3 cm/s (refused)", "material.stop_speed_cm_s=1000"),
        _case("flow exponent 1", "rules.flow_exponent=1"),
        _case("erosion 0", "rules.erosion_per_s=0"),
        _case("erosion 1e4 /s (one per step)", "rules.erosion_per_s=1e4"),
        _case("thick_cm 0", "rules.thick_cm=0"),
        _case("thick_cm 10", "rules.thick_cm=10"),
        _case("inertia 0", "rules.inertia=0"),
        _case("inertia 30 (largest accepted)", "rules.inertia=30"),
        _case("inertia 100 (refused: range)", "rules.inertia=100"),
        _case("quenched noise 0", "rules.quenched_noise_deg=0"),
        _case("quenched noise 5 deg", "rules.quenched_noise_deg=5"),
        _case("relax 0", "rules.relax_deg=0"),
        _case("relax 10 deg", "rules.relax_deg=10"),
        _case("courant 0.05 (refused: below 0.1)", "numerics.courant=0.05", pour=1.5, relax=0.5),
        _case("courant 0.1 (smallest accepted)", "numerics.courant=0.1", pour=1.5, relax=0.5),
        _case("courant 1", "numerics.courant=1"),
        _case("quanta per cell 8", "numerics.quanta_per_cell=8"),
        _case("quanta per cell 4096 (largest accepted)", "numerics.quanta_per_cell=4096"),
        _case("quanta per cell 65536 (refused: range; it overflowed)", "numerics.quanta_per_cell=65536"),
    ]


def _switches_and_boundaries() -> list[tuple]:
    """The model, each ablation preset in rules/, each rule switch off, every boundary."""
    hs = ["boundary.kind=hele_shaw", "lattice.size_cm=4", "source.flux_cm3_s=0.125", "material.saltation_cm=0"]
    return [
        _case("the model (defaults)"),
        _case("preset no_hysteresis", "rules.preset=no_hysteresis"),
        _case("preset no_memory", "rules.preset=no_memory"),
        _case("preset round_cone", "rules.preset=round_cone"),
        _case("preset wide_saltation", "rules.preset=wide_saltation"),
        _case("random rounding off", "rules.random=false"),
        _case("thin layer off", "rules.thin_layer=false"),
        _case("thin friction off (refused: with the pond deposition)", "rules.thin_friction=false"),
        _case("thin friction off + deposition 0", "rules.thin_friction=false", "rules.deposition_per_s=0"),
        _case("rest_static off", "rules.rest_static=false"),
        _case("vector gravity off (6.4 cm table, 16 s)", "rules.vector_gravity=false", pour=16.0, relax=4.0,
              base=["lattice.size_cm=6.4"]),
        _case("mirrored", "run.mirror=true"),
        _case("boundary bci (cylinder r = 1.6 cm)", "boundary.kind=bci", "boundary.radius_cm=1.6"),
        _case("boundary bci, r = 0.3 cm", "boundary.kind=bci", "boundary.radius_cm=0.3"),
        _case("boundary bci, r too big (refused)", "boundary.kind=bci", "boundary.radius_cm=2"),
        _case("boundary box", "boundary.kind=box"),
        _case("boundary box, flux 2 (filled)", "boundary.kind=box", "source.flux_cm3_s=2"),
        _case("boundary hele_shaw", *hs, base=[]),
        _case("hele_shaw, gap of one cell, wall friction 10", *hs, "boundary.gap_cm=0.1",
              "boundary.wall_friction=10", base=[]),
        _case("hele_shaw, pour at the wall", *hs, "boundary.pour_at_cm=0", base=[]),
        _case("hele_shaw, gap 0.15 cm (refused: not whole cells)", *hs, "boundary.gap_cm=0.15", base=[]),
    ]


def _pairs() -> list[tuple]:
    """Extremes of two keys at once (the stiff corners)."""
    return [
        _case("run-out 0.16 + courant 1", "material.runout_cm=0.16", "numerics.courant=1"),
        _case("run-out 100 + courant 0.1", "material.runout_cm=100", "numerics.courant=0.1", pour=0.5, relax=0.25),
        _case("flux 100 + jet radius 0 (refused: jet layer)", "source.flux_cm3_s=100", "source.jet_radius_cm=0", pour=0.5),
        _case("flux 100 + dx 0.2 (refused: jet layer)", "source.flux_cm3_s=100", "lattice.dx_cm=0.2", pour=0.5),
        _case("flux 40, 12 cm table (issue 15; refused: jet layer)", "source.flux_cm3_s=40", pour=3.0, relax=1.0, base=[]),
        _case("erosion 1e4 /s + relax 10 + noise 5", "rules.erosion_per_s=1e4", "rules.relax_deg=10", "rules.quenched_noise_deg=5"),
        _case("drop height 0 + restitution 0", "source.drop_height_cm=0", "material.restitution=0"),
        _case("drop height 100 + restitution 1", "source.drop_height_cm=100", "material.restitution=1"),
        _case("thick_cm 10 + h_stop 10", "rules.thick_cm=10", "material.h_stop_cm=10"),
        _case("quanta 8 + courant 1", "numerics.quanta_per_cell=8", "numerics.courant=1"),
        _case("inertia 30 + flow exponent 1", "rules.inertia=30", "rules.flow_exponent=1"),
        _case("Phi0 = 80 + run-out 100", "material.rest_angle_deg=80", "material.runout_cm=100", pour=1.0, relax=0.5),
        _case("Phi0 = 20, Phi1 = 17 + dx 0.2, 12 cm table", "material.rest_angle_deg=20", "material.stop_angle_deg=17",
              "lattice.dx_cm=0.2", pour=20.0, relax=2.0, base=[]),
        _case("stop speed 0.3 + h_stop 0 + deposition 0", "material.stop_speed_cm_s=0.3", "material.h_stop_cm=0",
              "rules.deposition_per_s=0"),
        _case("stop speed 0.3 + courant 1", "material.stop_speed_cm_s=0.3", "numerics.courant=1"),
    ]


#: Every case: (name, --set overrides, pouring seconds, relaxing seconds).
CASES = _switches_and_boundaries() + _key_extremes() + _pairs()
#: The slow cases of the first table, run only with ``include_slow``.
SLOW_CASES = [
    ("lattice 8192^2", ["lattice.size_cm=819.2"], 0.01, 0.0),
]


def max_static_slope(engine) -> tuple[float, int]:
    """The steepest static slope on the 16-neighbour stencil (degrees) and how many cells exceed their own Phi0."""
    p = engine.p
    h = engine.state()["static"].astype(np.int64)
    rest = p.rest_slope_field if p.rest_slope_field is not None else np.full(h.shape, p.rest_slope)
    wall = p.wall.astype(bool) if p.wall is not None else np.zeros(h.shape, bool)
    pad = 2
    big = np.pad(np.where(wall, -1, h), pad, constant_values=0 if p.boundary == "bcii" else -1)
    steepest = np.zeros(h.shape, np.int64)
    for (di, dj), inv in zip(STENCIL, INV_DIST):
        nb = big[pad + di:pad + di + h.shape[0], pad + dj:pad + dj + h.shape[1]]
        steepest = np.maximum(steepest, np.where(nb >= 0, (h - nb) * inv, 0))
    steepest = np.where(wall, 0, steepest)
    tan = steepest.max() / (SLOPE_ONE * (p.dx_cm / p.q_cm))
    return math.degrees(math.atan(tan)), int((steepest > rest).sum())


def _worst_invariants(eng, row: dict) -> None:
    """Fold the current state's invariant measures into ``row`` (worst value so far)."""
    p, st = eng.p, eng.state()
    counters = [*eng.counters(), eng.speed_cap_hits()]
    finite = all(np.isfinite(np.asarray(v, float)).all() for v in st.values()) and all(
        math.isfinite(float(c)) for c in counters)
    low = min(int(st["static"].min()), int(st["mobile"].min())) * p.q_cm
    vx, vy = st["vel_x"].astype(np.int64), st["vel_y"].astype(np.int64)
    speed = math.sqrt(float(np.where(st["mobile"] > 0, vx * vx + vy * vy, 0).max())) / VEL_ONE
    excess, steepest, rest = static_slope_excess(p, st["static"])
    unit = SLOPE_ONE * (p.dx_cm / p.q_cm)
    k = int(np.argmax(excess))
    excess_deg = math.degrees(math.atan(steepest.flat[k] / unit) - math.atan(rest.flat[k] / unit))
    row["finite"] = row.get("finite", True) and finite
    row["min_layer_cm"] = min(row.get("min_layer_cm", math.inf), low)
    row["max_cells_per_step"] = max(row.get("max_cells_per_step", 0.0), speed)
    row["max_slope_excess_deg"] = max(row.get("max_slope_excess_deg", -math.inf), excess_deg)


def flank_band_deg(scene: dict) -> tuple[float, float]:
    """The band a relaxed pile's flank must lie in (degrees): from min(Phi1, Phi0 - relax) to Phi0,
    widened by the scatter of Phi0 and by :data:`FLANK_TOL_DEG`, at most a quarter of the lower angle
    (on a 3 deg pile a 2 deg margin would accept a flat one)."""
    mat, rules = scene["material"], scene["rules"]
    low = min(mat["stop_angle_deg"], mat["rest_angle_deg"] - rules["relax_deg"])
    tol = min(FLANK_TOL_DEG, 0.25 * low)
    noise = rules["quenched_noise_deg"]
    return low - noise - tol, mat["rest_angle_deg"] + noise + tol


def _filled(eng, scene) -> bool:
    """Whether a closed boundary holds more than the cone at Phi0 that fits in it (a fill has no flank)."""
    p = eng.p
    if p.boundary not in ("bci", "box"):
        return False
    a = scene["boundary"]["radius_cm"] if p.boundary == "bci" else scene["lattice"]["size_cm"] / 2
    cone_cm3 = math.pi / 3 * a ** 3 * math.tan(math.radians(scene["material"]["rest_angle_deg"]))
    return p.quanta_to_cm3(eng.counters()[0]) > cone_cm3


def no_cone_because(scene: dict, radius_cm: float, height_cm: float = math.inf, stirred_cm: float = 0.0) -> str:
    """Why a pile of footprint radius ``radius_cm`` and height ``height_cm`` is not a cone about the
    impact point ('' where it is); ``stirred_cm``: the stirred jet cells' threshold the kernels use
    (``Params.stir_quanta`` in cm, 0 where the jet stirs no cell).

    The flank is read between 0.3 and 0.8 of the radius about the impact point. Where the jet is
    wider than 0.3 of the radius, that window lies under the jet's rain, which builds a flat layer
    until the cone fills (issue 15: jet 1.5 cm without saltation, 1.0 deg); where the stirred jet
    cells (rules.impact_zone) hold a layer as thick as the pile is high, the apex is that layer,
    not yet a cone (session 9: a stirred layer of 0.77-0.80 cm on a 0.67 cm pile, 29.4 deg; the same
    scenes poured 30 s, 35.2-35.4 deg); where the impact point lies closer than 0.8 of the radius to
    an open table's edge, the window's rays leave the table.
    """
    src, half = scene["source"], scene["lattice"]["size_cm"] / 2
    if src["jet_radius_cm"] >= 0.3 * radius_cm:
        return f"the jet (radius {src['jet_radius_cm']:g} cm) covers the flank window (from {0.3 * radius_cm:.2g} cm)"
    if stirred_cm >= height_cm:
        return f"the jet's stirred layer ({stirred_cm:.2g} cm) is as thick as the pile is high ({height_cm:.2g} cm)"
    edge = half - max(abs(src["x_cm"]), abs(src["y_cm"]))
    if scene["boundary"]["kind"] == "bcii" and edge < 0.8 * radius_cm:
        return f"the impact point is {edge:.2g} cm from the table's edge, inside the flank window (to {0.8 * radius_cm:.2g} cm)"
    return ""


def _flank(eng, scene, row: dict) -> None:
    """The pile's flank and its band (``pile`` False where no pile formed, the scene is a Hele-Shaw cell, a
    closed boundary is filled, or the pile is no cone about the impact point: ``no_cone_because``)."""
    p = eng.p
    static = eng.state()["static"].astype(float) * p.q_cm
    R = footprint_radius_cm(static, p.dx_cm)
    row["pile"] = bool(p.boundary != "hele_shaw" and R >= MIN_PILE_CELLS * p.dx_cm and not _filled(eng, scene))
    if row["pile"]:
        row["no_cone_because"] = no_cone_because(scene, R, float(static.max()), p.stir_quanta * p.q_cm)
        row["pile"] = not row["no_cone_because"]
    row["flank_lo_deg"], row["flank_hi_deg"] = flank_band_deg(scene)
    if row["pile"]:
        centre = impact_centre(scene, static.shape, p.dx_cm)
        row["flank_deg"] = float(np.nanmedian(river.slope_by_azimuth(static, p.dx_cm, centre, 0.3 * R, 0.8 * R)))
        row["flank_ok"] = bool(row["flank_lo_deg"] <= row["flank_deg"] <= row["flank_hi_deg"])


def _verdict(row: dict) -> None:
    """``outcome`` ok or wrong, and the failing checks in ``message``."""
    checks = {"a negative layer": row["no_negative_layer"], "a field not finite": row["finite"],
              "a layer faster than the Courant bound": row["in_courant"],
              "a static slope above Phi0 + tolerance": row["static_slope_ok"],
              f"the flank at {row.get('flank_deg', 0):.1f} deg outside its band": row.get("flank_ok", True),
              "outflow through a closed boundary": row["outflow_ok"],
              "a mass residual": row["mass_residual_cm3"] == 0}
    bad = [what for what, ok in checks.items() if not ok]
    row.update(outcome="wrong" if bad else "ok", message=("; ".join(bad) + ".") if bad else "")


def run_case(name: str, sets: list[str], pour_s: float, relax_s: float, threads: int | None = 1) -> dict:
    """One case: refused, or run (pour, then relax) on ``threads`` CPU threads with its invariants and
    physical checks."""
    from ca_river.model.engine import Engine, init_taichi

    row = {"case": name, "sets": " ".join(sets), "steps": 0}
    t0 = time.perf_counter()
    try:
        scene, _ = load_scene("bcii", sets)
    except SceneError as exc:
        row.update(outcome="refused", message=str(exc), wall_s=time.perf_counter() - t0)
        return row
    try:
        p = make_params(scene)
        init_taichi("cpu", threads)
        pour = min(math.ceil(pour_s / p.dt_s), MAX_STEPS)
        total = min(pour + math.ceil(relax_s / p.dt_s), MAX_STEPS + MAX_STEPS // 2)
        stop_pouring_after(p, pour)   # pour these steps (or until source.pour_s), then let the pile rest
        eng = Engine(p)               # (after: the engine writes the jet's stirring time into its fields)
        done, monitor = 0, SpeedCapMonitor(scene, p)
        for k in range(1, SAMPLES + 1):
            eng.advance(total * k // SAMPLES - done)
            done = total * k // SAMPLES
            _worst_invariants(eng, row)
            mobile = eng.state()["mobile"]
            row["max_cap_share"] = max(row.get("max_cap_share", 0.0), monitor.share(eng.speed_cap_hits(), done, mobile))
            try:
                monitor.check(eng.speed_cap_hits(), done, mobile)
            except InvariantViolation as exc:      # the run stops here, as the runner's would (exit 3)
                row["failure"] = exc.message
                break
        _flank(eng, scene, row)
        bal = eng.mass_balance()
        _, above = max_static_slope(eng)
    except Exception as exc:           # noqa: BLE001 - any other failure is this case's (wrong) answer
        row.update(outcome="error", message=f"{type(exc).__name__}: {exc}".replace("\n", " "),
                   wall_s=time.perf_counter() - t0)
        return row
    closed = p.boundary in ("bci", "box")
    row.update(no_negative_layer=row["min_layer_cm"] >= 0, courant_bound_cells=(min(p.vmax, VEL_ONE) + COURANT_SLACK) / VEL_ONE,
               static_slope_ok=row["max_slope_excess_deg"] <= SLOPE_TOLERANCE_DEG, boundary=p.boundary,
               outflow_cm3=p.quanta_to_cm3(bal["outflow"]), mass_residual_cm3=p.quanta_to_cm3(bal["residual"]),
               above_rest_cells_at_end=above, cap_hits_per_step=eng.speed_cap_hits() / max(eng.step_count, 1),
               dt_ms=p.dt_s * 1e3, steps=eng.step_count, sim_s=eng.step_count * p.dt_s)
    row["in_courant"] = row["max_cells_per_step"] <= row["courant_bound_cells"]
    row["outflow_ok"] = not closed or bal["outflow"] == 0
    row["wall_s"] = time.perf_counter() - t0
    _verdict(row)
    if "failure" in row:     # stopped by the run-time check: its sentence is the answer, the checks that follow moot
        row.update(outcome="failed", message=row.pop("failure"))
    return row


def run_stability(out: Path, include_slow: bool = True, progress=print, threads: int | None = 1) -> list[dict]:
    """Run the table into ``out/stability.csv`` (the 8192^2 lattice only with ``include_slow``)."""
    rows = []
    for name, sets, pour, relax in CASES + (SLOW_CASES if include_slow else []):
        row = run_case(name, sets, pour, relax, threads)
        rows.append(row)
        flank = f"flank {row['flank_deg']:.1f} deg" if "flank_deg" in row else "no pile"
        progress(f"{row['case'][:48]:48s} {row['outcome']:8s} {flank:16s} {row['wall_s']:5.1f} s {row['message']}")
        write_csv(Path(out) / "stability.csv", COLUMNS, rows)
    return rows
