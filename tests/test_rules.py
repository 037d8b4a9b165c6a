"""The rules' promises: stability after relaxing, run-out on the floor, symmetry, flags."""

import numpy as np
import pytest

from ca_river.model.params import SLOPE_ONE, VEL_ONE
from ca_river.experiments.stability import max_static_slope
from conftest import SMALL, build, steps_for


def _final(sets, seconds=None, steps=None):
    """(state, counters) of a scene run ``seconds`` (or ``steps`` steps); the engine is freed on
    return, so the next engine of its compiled constants reuses its core (no compile)."""
    eng = build(sets)
    eng.advance(steps if steps is not None else steps_for(eng, seconds))
    return eng.state(), eng.counters()


def test_no_static_slope_above_rest_angle_after_relaxing():
    eng = build(SMALL + ["source.pour_s=4"])
    eng.advance(steps_for(eng, 4.0))
    assert eng.state()["mobile"].sum() > 0
    eng.advance(steps_for(eng, 3.0))
    st = eng.state()
    assert st["mobile"].sum() == 0, "the pile should have come to rest"
    _, cells_above_rest = max_static_slope(eng)
    assert cells_above_rest == 0


def test_mass_released_on_the_floor_stops_within_the_runout():
    eng = build(["lattice.size_cm=3", "source.flux_cm3_s=0", "material.runout_cm=0.4",
                 "rules.quenched_noise_deg=0"])
    p = eng.p
    n = p.nx
    st = {k: np.zeros((n, n), dtype=np.int32) for k in ("static", "mobile", "vel_x", "vel_y")}
    i0, j0 = 5, n // 2
    st["mobile"][i0, j0] = 40  # a thin packet, at full speed along +i
    st["vel_x"][i0, j0] = p.vmax
    eng.load_state(st)
    eng.advance(400)
    out = eng.state()
    assert out["mobile"].sum() == 0
    ii, jj = np.nonzero(out["static"])
    mass = out["static"][ii, jj]
    travel = np.hypot(ii - i0, jj - j0)
    runout_cells = 0.4 / p.dx_cm
    # the packet's centre of mass stops at delta_r, to a cell
    assert abs((travel * mass).sum() / mass.sum() - runout_cells) <= 1.0
    # upwind transport spreads the front (binomial, about 1.7 cells): 90 % of the mass within delta_r + 3 cells
    order = np.argsort(travel)
    p90 = travel[order][np.searchsorted(np.cumsum(mass[order]) / mass.sum(), 0.9)]
    assert p90 <= runout_cells + 3.0, p90


def _symmetric_engine():
    # even lattice, jet centred between cells, no randomness: the scene has the square's symmetry
    return build(["lattice.size_cm=2.4", "source.flux_cm3_s=0.6", "rules.random=false",
                  "rules.quenched_noise_deg=0"])


def test_symmetric_scene_stays_symmetric_under_the_lattice_group():
    eng = _symmetric_engine()
    eng.advance(1500)
    st = eng.state()
    h, m = st["static"], st["mobile"]
    assert h.sum() > 0
    for op in (np.rot90, np.transpose, np.flipud, np.fliplr, lambda a: np.rot90(a, 2)):
        assert np.array_equal(op(h), h)
        assert np.array_equal(op(m), m)


@pytest.mark.parametrize("sets", [["rules.preset=none"], ["rules.preset=no_memory"],
                                  ["boundary.kind=bci", "boundary.radius_cm=1.2"]])
def test_reflected_random_field_gives_the_mirror_image_bit_for_bit(sets):
    # randomness on (rounding draws, rounding order, scatter of Phi0, saltation): reflecting the
    # random fields about x = 0 must give the mirrored run exactly, so no rule has a handedness
    (a, ca), (b, cb) = (_final(["lattice.size_cm=3", "source.flux_cm3_s=1.0", "run.seed=5", f"run.mirror={mirror}"]
                               + sets, seconds=3.0) for mirror in ("false", "true"))
    assert ca == cb
    assert a["mobile"].sum() > 0 and not np.array_equal(a["static"], a["static"][::-1, :])
    for key in a:
        expected = -a[key][::-1, :] if key == "vel_x" else a[key][::-1, :]
        assert np.array_equal(b[key], expected), key


def test_seeded_runs_repeat_bit_for_bit_and_seeds_differ():
    (a, _), (b, _), (c, _) = (_final(SMALL + [f"run.seed={seed}"], steps=800) for seed in (3, 3, 4))
    for key in a:
        assert np.array_equal(a[key], b[key])
    assert not np.array_equal(a["static"], c["static"])


def test_scene_compiles_only_what_it_enables():
    full = build(SMALL)
    assert hasattr(full, "stirred") and hasattr(full, "rest_slope") and not hasattr(full, "flight")
    bare = build(SMALL + ["rules.saltation=false", "rules.quenched_noise_deg=0"])
    assert not hasattr(bare, "flight") and not hasattr(bare, "rest_slope") and not hasattr(bare, "stirred")
    assert not hasattr(bare, "wall")
    assert hasattr(build(SMALL + ["boundary.kind=bci", "boundary.radius_cm=1"]), "wall")
    cell = build(SMALL + ["boundary.kind=hele_shaw", "observe.river=false"])
    assert not hasattr(cell, "wall") and not cell.use_wall_friction and cell.counts_outflow
    assert build(SMALL + ["boundary.kind=hele_shaw", "boundary.wall_friction=0.2"]).use_wall_friction
    counter = build(SMALL + ["rules.impact_zone=false"])   # the flight counter instead of the stirred jet cells
    assert hasattr(counter, "flight") and not hasattr(counter, "stirred")


@pytest.mark.parametrize("boundary", [["boundary.kind=bcii"], ["boundary.kind=bci", "boundary.radius_cm=2"],
                                      ["boundary.kind=box"],
                                      ["boundary.kind=hele_shaw", "lattice.size_cm=12", "boundary.gap_cm=0.4",
                                       "boundary.wall_friction=0.3", "observe.river=false"],
                                      ["rules.preset=no_hysteresis"],
                                      ["numerics.courant=0.25"]])   # failing cells wait for their tick
def test_skipping_frozen_blocks_changes_no_bit(boundary):
    # a pile on a table wider than it, so that many blocks sleep; pour, then let it settle
    sets = ["lattice.size_cm=6", "source.flux_cm3_s=1.0", "source.pour_s=5"] + boundary
    runs = []
    for skip in ("true", "false"):
        eng = build(sets + [f"numerics.skip_frozen={skip}"])
        eng.advance(steps_for(eng, 7.0))
        runs.append((eng.state(), eng.counters(), eng))
    (a, ca, skipping), (b, cb, _) = runs
    assert ca == cb
    for key in a:
        assert np.array_equal(a[key], b[key]), key
    asleep = ~skipping.awake_blocks()
    assert asleep.mean() > 0.3, "the test must exercise sleeping blocks"


@pytest.mark.parametrize("sets", [["lattice.size_cm=3"],
                                  ["boundary.kind=hele_shaw", "lattice.size_cm=8", "boundary.gap_cm=0.4",
                                   "observe.river=false"]])
def test_several_steps_per_launch_change_no_bit(sets):
    # a small lattice on the CPU runs 64 steps per launch in serial loops: the same bits,
    # also across a chunk boundary that is not a multiple of the chunk
    runs = []
    for serial in (0, 10**6):
        eng = build(sets + ["source.flux_cm3_s=1.0", f"numerics.serial_max_cells={serial}"])
        assert eng.serial == (serial > 0)
        eng.advance(1000)
        eng.advance(333)
        runs.append((eng.state(), eng.counters(), eng.step_count))
    (a, ca, na), (b, cb, nb) = runs
    assert ca == cb and na == nb == 1333 and ca[0] > 0
    for key in a:
        assert np.array_equal(a[key], b[key]), key


def test_few_awake_blocks_step_serially_with_the_same_bits():
    # a table larger than numerics.serial_max_cells whose small pile leaves most blocks asleep:
    # its chunks switch between one launch per step (every block awake at the start) and
    # serial launches (few awake blocks); the same bits as never stepping serially
    sets = ["lattice.size_cm=8", "source.flux_cm3_s=0.5", "source.pour_s=1"]
    runs = []
    for serial in (0, 4096):
        eng = build(sets + [f"numerics.serial_max_cells={serial}"])
        assert not eng.serial
        eng.advance(steps_for(eng, 2.0))
        runs.append((eng.state(), eng.counters(), eng))
    (a, ca, never), (b, cb, quiet) = runs
    chunks = -(-quiet.step_count // 64)
    assert never.serial_chunks == 0 and 0 < quiet.serial_chunks < chunks
    assert ca == cb and ca[0] > 0
    for key in a:
        assert np.array_equal(a[key], b[key]), key


def _notched_plane(courant):
    """An engine on a closed 3 cm table of static ground falling at 36 deg along +i (just below
    Phi0), with a notch three cells deep cut at its foot, and that state."""
    eng = build(["boundary.kind=box", "lattice.size_cm=3", "source.flux_cm3_s=0", "rules.quenched_noise_deg=0",
                 f"numerics.courant={courant}"])
    p = eng.p
    qpc = round(p.dx_cm / p.q_cm)
    rise = np.rint((p.nx - 1 - np.arange(p.nx)) * np.tan(np.radians(36.0)) * qpc).astype(np.int32) + 4 * qpc
    static = np.repeat(rise[:, None], p.ny, axis=1)
    static[p.nx - 3:] -= 3 * qpc
    zeros = np.zeros_like(static)
    eng.load_state({"static": static, "mobile": zeros, "vel_x": zeros, "vel_y": zeros})
    return eng, static


def test_a_failure_front_climbs_as_far_in_the_same_time_at_either_courant_number():
    # failure in every step made the front climb one step's reach per step: at courant 0.25
    # 1.2 cm in 9 ms against 0.8 cm at 0.5 (docs/model.md, session 7); rules.failure_time_s
    # makes it a rate per second
    reach = []
    for courant in (0.5, 0.25):
        eng, before = _notched_plane(courant)
        eng.advance(steps_for(eng, 0.009))
        lowered = (eng.state()["static"] < before)[: eng.p.nx - 3, eng.p.ny // 2]
        assert lowered.any()
        reach.append(eng.p.nx - 3 - np.nonzero(lowered)[0].min())
    assert reach[0] >= 4 and abs(reach[1] - reach[0]) <= 1, reach


def _sheet_on_plane(courant, slope_deg, sets=()):
    """An engine on a closed 4 cm table of static ground falling at ``slope_deg`` along +i,
    covered by a 400-quanta sheet launched down the fall line at 0.3 vmax."""
    eng = build(["boundary.kind=box", "lattice.size_cm=4", "source.flux_cm3_s=0", "rules.quenched_noise_deg=0",
                 f"numerics.courant={courant}", *sets])
    eng.load_state(_sheet_state(eng.p, slope_deg))
    return eng


def _sheet_state(p, slope_deg):
    """Static ground falling at ``slope_deg`` along +i, under a 400-quanta sheet moving down it at 0.3 vmax."""
    qpc = round(p.dx_cm / p.q_cm)
    rise = np.rint((p.nx - 1 - np.arange(p.nx)) * np.tan(np.radians(slope_deg)) * qpc).astype(np.int32) + 4 * qpc
    static = np.repeat(rise[:, None], p.ny, axis=1)
    full = np.ones_like(static)
    return {"static": static, "mobile": 400 * full, "vel_x": round(0.3 * p.vmax) * full, "vel_y": 0 * full}


def test_a_sheet_on_a_plane_accelerates_alike_at_either_courant_number():
    # every velocity division rounded towards zero took up to one unit (dx / 4096 per step) a
    # step, a drag of dx / (4096 dt^2): at courant 0.25 the sheet gained 14-19 cm/s^2 against
    # 26 at 0.5 (docs/model.md, session 7); rounded to the nearest unit, about 30 at both
    gains = []
    for courant in (0.5, 0.25):
        eng = _sheet_on_plane(courant, 35.0, ["rules.erosion_per_s=0"])
        c = eng.p.nx // 2
        speeds = []
        for t in (0.01, 0.05):
            eng.advance(steps_for(eng, t) - eng.step_count)
            st = eng.state()
            m = st["mobile"][c - 5:c + 5, c - 5:c + 5].astype(float)
            speeds.append((st["vel_x"][c - 5:c + 5, c - 5:c + 5] * m).sum() / m.sum() * eng.p.dx_cm / eng.p.dt_s / VEL_ONE)
        gains.append((speeds[1] - speeds[0]) / 0.04)
    assert gains[0] > 10.0 and abs(gains[1] - gains[0]) < 0.1 * gains[0], gains


def test_erosion_below_one_quantum_a_step_is_not_lost():
    # a thick fast sheet on a 34 deg bed (Phi1 = 33) lifts about 0.4 quanta a cell a step at
    # courant 0.25: floored, nothing at all; rounded stochastically, the exact amount on average
    eng = _sheet_on_plane(0.25, 34.0)
    p = eng.p
    before = eng.state()
    eng.advance(1)
    lifted = int((before["static"] - eng.state()["static"]).clip(min=0)[2:-2, 2:-2].sum())
    bed = int((before["static"][:-1] - before["static"][1:]).max()) * SLOPE_ONE   # the steepest drop, slope units
    excess = 400 * (bed - p.stop_slope) // p.stop_slope
    assert excess * p.erosion_q16 // 65536 == 0, "the case where a floor lifts nothing"
    expected = excess * p.erosion_q16 / 65536 * (p.nx - 4) * (p.ny - 4)
    assert abs(lifted - expected) < 0.15 * expected, (lifted, expected)


@pytest.mark.xfail(strict=True, reason="known lattice artifact, not fixed: a drop towards a wall reads as 0, so a "
                   "cell beside a plate is driven along it by 6/8 of the slope (docs/model.md, 'The flow made fast', "
                   "'The plates' gravity'); strict, so the repair shows here")
def test_a_layer_beside_a_plate_is_driven_as_one_between_the_plates():
    # a thick sheet on a 36 deg plane down a 4-mm Hele-Shaw cell (four cells across), one step
    # of the numpy reference: the speed each cell's layer has after gravity and friction (today
    # -25 units beside the plates, +11 between them; with the probe's mirrored drops +11 in all)
    from ca_river.model.params import make_params
    from ca_river.model.reference import ReferenceStepper
    from ca_river.model.scene import load_scene

    scene, _ = load_scene("hele_shaw", ["lattice.size_cm=3", "rules.erosion_per_s=0", "source.flux_cm3_s=0.0001",
                                        "rules.quenched_noise_deg=0"])
    p = make_params(scene)
    ref = ReferenceStepper(p)
    ref.load_state(_sheet_state(p, 36.0))
    ref.step(0)
    row = p.nx // 2
    speed = np.hypot(ref.scratch["vel2_x"][row], ref.scratch["vel2_y"][row])
    gain = speed - round(0.3 * p.vmax)                # across the gap: plate, inside, inside, plate
    assert gain[1] > 0 and gain[2] > 0                # between the plates the sheet speeds up (+11 units)
    assert abs(gain[0] - gain[1]) <= 0.1 * gain[1] and abs(gain[3] - gain[2]) <= 0.1 * gain[2], gain.tolist()
