"""Issue 15: the run's invariants, the exit-3 path, the negative-layer fix, refused scenes, the speed-cap warning."""

import json

import numpy as np
import pytest

import ca_river.model.scene as scene_mod
from ca_river import cli
from ca_river.errors import SceneError
from ca_river.model.engine import Engine, init_taichi
from ca_river.model.params import make_params
from ca_river.model.reference import ReferenceStepper
from ca_river.model.scene import load_scene
from ca_river.running import runner
from ca_river.running.invariants import InvariantViolation, SpeedCapMonitor, check_state, speed_cap_causes

from conftest import build


def _zero_state(p):
    return {k: np.zeros((p.nx, p.ny), np.int32) for k in ("static", "mobile", "vel_x", "vel_y")}


def _scene(*sets):
    return load_scene("bcii", ["lattice.size_cm=1.6", *sets])[0]


@pytest.mark.parametrize("field,value,invariant", [("mobile", -3, "no negative layer"),
                                                    ("static", -1, "no negative layer")])
def test_negative_layer_is_a_violation(field, value, invariant):
    scene = _scene()
    p = make_params(scene)
    st = _zero_state(p)
    st[field][5, 6] = value
    with pytest.raises(InvariantViolation) as exc:
        check_state(scene, p, st, 2.5)
    assert exc.value.invariant == invariant and exc.value.cell == (5, 6) and exc.value.time_s == 2.5
    msg = str(exc.value)
    assert "cell (5, 6)" in msg and "t = 2.5 s" in msg and "likely cause" in msg and msg.count(". ") == 0


def test_courant_and_slope_and_finite_violations():
    scene = _scene()
    p = make_params(scene)
    st = _zero_state(p)
    check_state(scene, p, st, 0.0)
    st["mobile"][2, 2] = 10
    st["vel_x"][2, 2] = p.vmax + 2          # rounding slack: still inside the bound
    check_state(scene, p, st, 0.0)
    st["vel_x"][2, 2] = 2 * p.vmax
    with pytest.raises(InvariantViolation, match="Courant bound.*numerics.courant"):
        check_state(scene, p, st, 0.0)
    st = _zero_state(p)
    st["static"][8, 8] = 4 * 256            # a column 4 cells tall next to empty floor: 76 deg
    with pytest.raises(InvariantViolation, match="static slope.*rest_angle_deg"):
        check_state(scene, p, st, 1.0)
    st = _zero_state(p)
    st["static"][8, 8] = 200                # 38 deg: above Phi0 = 36.5 but within one step's tolerance
    check_state(scene, p, st, 1.0)
    st["extra"] = np.array([np.nan])
    with pytest.raises(InvariantViolation, match="finite"):
        check_state(scene, p, st, 1.0)


def test_small_runout_keeps_layers_non_negative(monkeypatch):
    """The negative rolling layer (runout 0.001: stop speed > vmax) is gone, in engine and reference alike."""
    monkeypatch.setattr(scene_mod, "_check_resolvable", lambda scene: None)
    for extra in ([], ["rules.vector_gravity=false", "rules.flow_exponent=1", "rules.thick_cm=0", "rules.erosion_per_s=0"]):
        scene = _scene("material.runout_cm=0.001", "source.flux_cm3_s=2", *extra)
        p = make_params(scene)
        assert p.stop_speed > 4096 > p.vmax          # the floor alone would move 1.9 cells a step
        init_taichi("cpu")
        eng, ref = Engine(p), ReferenceStepper(p)
        for _ in range(4):
            eng.advance(25)
            ref.advance(25)
            st = eng.state()
            check_state(scene, p, st, eng.step_count * p.dt_s)
            for k, v in ref.state().items():
                assert np.array_equal(v, st[k]), k


@pytest.mark.parametrize("sets,words", [
    (["material.runout_cm=0.001"], ["material.runout_cm = 0.001", "use material.runout_cm >= 0.16"]),
    (["material.runout_cm=0.001", "source.flux_cm3_s=0"], ["use material.runout_cm >= 0.016"]),
    (["material.runout_cm=0.1"], ["0.11 cm thick, more than 0.6 run-outs", "source.flux_cm3_s <= 0.27",
                                  "source.jet_radius_cm >= 0.17", "material.runout_cm >= 0.16"]),
    (["source.flux_cm3_s=2.3"], ["use source.flux_cm3_s <= 2.1"]),
    (["source.flux_cm3_s=40"], ["source.flux_cm3_s = 40 lands on 4 jet cells", "use source.flux_cm3_s <="]),
    (["material.stop_speed_cm_s=0"], ["material.stop_speed_cm_s = 0 is out of range", "at least 0.3"]),
    (["rules.inertia=100"], ["rules.inertia = 100 is out of range", "at most 30"]),
    (["material.rest_angle_deg=15", "material.stop_angle_deg=12"], ["material.rest_angle_deg = 15 is below 20 deg",
                                                                    "use material.rest_angle_deg >= 20"]),
    (["material.stop_angle_deg=1"], ["material.runout_cm = 0.4", "material.stop_speed_cm_s"]),
    (["lattice.dx_cm=1.5", "run.duration_s=20"], ["lattice.dx_cm = 1.5 is too coarse", "use lattice.dx_cm <= 0.58"]),
])
def test_unresolvable_scenes_are_refused(sets, words):
    with pytest.raises(SceneError) as exc:
        load_scene("bcii", sets)
    for w in words:
        assert w in str(exc.value)


def test_resolvable_scenes_are_accepted():
    for sets in (["material.runout_cm=0.016", "source.flux_cm3_s=0.01"], ["material.runout_cm=0.16"],
                 ["material.runout_cm=0.1", "source.jet_radius_cm=0.25"], ["material.runout_cm=0.1", "lattice.dx_cm=0.05"],
                 ["source.flux_cm3_s=2"], ["material.stop_speed_cm_s=0.3"], ["rules.inertia=30"],
                 ["material.stop_angle_deg=1", "material.stop_speed_cm_s=3", "source.flux_cm3_s=0.2"],
                 ["lattice.dx_cm=0.5", "run.duration_s=20"], ["source.flux_cm3_s=1e-4"], ["source.flux_cm3_s=0"],
                 ["boundary.kind=hele_shaw", "lattice.dx_cm=0.4", "boundary.gap_cm=0.4"]):
        load_scene("bcii", sets)


def test_endless_saltation_is_refused():
    # found by the property test: a drop of 1e-300 cm launched grains so slowly that the flight
    # counter overflowed i32 and the kernel did not compile (exit 1)
    with pytest.raises(SceneError, match="source.drop_height_cm = 1e-300.*2\\^30 steps"):
        load_scene("bcii", ["source.drop_height_cm=1e-300"])


def test_refused_scene_exits_2(tmp_path, capsys):
    assert cli.main(["run", "--out", str(tmp_path / "r"), "--set", "material.runout_cm=0.001", "--quiet"]) == 2
    err = capsys.readouterr().err
    assert "material.runout_cm = 0.001" in err and err.count("\n") == 1


def test_violation_stops_the_run_with_exit_3(tmp_path, monkeypatch, capsys):
    """A state broken after the first sample: checkpoint, summary 'failed' with the sentence, exit 3."""
    real = runner.check_state

    def corrupting(scene, p, state, time_s, counters=()):
        if time_s > 0:
            state = dict(state, mobile=state["mobile"] - 1)    # every empty cell now holds -1 quantum
        return real(scene, p, state, time_s, counters)

    monkeypatch.setattr(runner, "check_state", corrupting)
    out = tmp_path / "r"
    rc = cli.main(["run", "--out", str(out), "--set", "run.duration_s=1", "--set", "lattice.size_cm=2",
                   "--set", "run.sample_every_s=0.25", "--quiet"])
    assert rc == 3
    summary = json.loads((out / "summary.json").read_text())
    assert summary["status"] == "failed" and summary["failure_invariant"] == "no negative layer"
    assert "invariant 'no negative layer' broken" in summary["failure"] and "t = 0.25" in summary["failure"]
    assert (out / "checkpoint.npz").is_file()
    assert summary["failure"] in capsys.readouterr().err
    assert summary["steps"] < 1 / summary["dt_s"] / 2


def test_speed_cap_causes_name_the_scene():
    def causes(*sets):
        scene = load_scene("bcii", list(sets))[0]
        return " ".join(speed_cap_causes(scene, make_params(scene)))

    assert "source.flux_cm3_s = 1 on a jet of 4 cells" in causes("source.flux_cm3_s=1")
    assert "angles Phi0 = 75" in causes("material.rest_angle_deg=75", "material.stop_angle_deg=70")
    # the flight counter's fast state (rules.impact_zone = false); the stirred jet cells have none
    assert "fast state" in causes("lattice.dx_cm=0.141", "rules.impact_zone=false")
    assert "saltation" not in causes("source.flux_cm3_s=1")
    assert "fast state" not in causes("lattice.dx_cm=0.141", "rules.impact_zone=true")
    assert "smaller than the pile" in causes("lattice.size_cm=0.8")
    assert "no scene key stands out" in causes()


def test_default_run_holds_its_invariants():
    eng = build(["lattice.size_cm=3", "source.flux_cm3_s=0.5"])
    scene = load_scene("bcii", ["lattice.size_cm=3", "source.flux_cm3_s=0.5"])[0]
    for _ in range(5):
        eng.advance(200)
        check_state(scene, eng.p, eng.state(), eng.step_count * eng.p.dt_s)


def _monitor(*sets):
    scene = load_scene("bcii", ["lattice.size_cm=1.6", *sets])[0]
    p = make_params(scene)
    return SpeedCapMonitor(scene, p), p


def test_speed_cap_check_needs_a_sustained_share():
    """More than 10 % of the rolling cells held at the cap at 2 samples over >= 1 s, and on average, fails;
    a transient does not, nor a sustained 6 % (the river scene's early burst at F = 0.25)."""
    mon, p = _monitor()
    rolling = np.zeros((p.nx, p.ny), np.int32)
    rolling[:10, :10] = 1                                   # 100 rolling cells
    steps = int(0.6 / p.dt_s)                               # samples 0.6 s apart
    hits = [0]

    def sample(k, per_step):
        hits[0] += per_step * steps
        mon.check(hits[0], k * steps, rolling)

    sample(1, 20)                                           # 20 % once: a transient
    sample(2, 0)                                            # 0 %: the streak ends
    for k in range(3, 7):                                   # 6 % for 2.4 s: below the limit
        sample(k, 6)
    sample(7, 12)                                           # 12 % ...
    with pytest.raises(InvariantViolation) as exc:
        sample(8, 12)                                       # ... again, 1.2 s since the streak began
    assert exc.value.invariant == "speed cap"
    msg = str(exc.value)
    assert "the speed cap held 12% of the rolling cells on average" in msg and "likely because" in msg
    assert msg.count(". ") == 0


def test_speed_cap_check_resumes_where_it_stopped():
    mon, p = _monitor()
    rolling = np.ones((p.nx, p.ny), np.int32)
    cells, steps = rolling.size, int(0.6 / p.dt_s)
    mon.check(cells * steps, steps, rolling)                # every cell at the cap
    again, _ = _monitor()
    again.restore(mon.remembered())
    with pytest.raises(InvariantViolation, match="speed cap held 100%"):
        again.check(2 * cells * steps, 2 * steps, rolling)


def test_a_run_whose_speed_cap_binds_stops_with_exit_3(tmp_path, capsys):
    """Run-out 0.016 cm (vmax 4.5 cm/s) at flux 0.01 with the flight counter (rules.impact_zone = false, whose
    flying film the cap holds; the model's stirred jet cells run this scene at 0.05 hits a step): the cap
    holds 12 % of the rolling cells at t = 1.5 s; exit 3."""
    out = tmp_path / "r"
    rc = cli.main(["run", "--out", str(out), "--threads", "1", "--quiet", "--set", "lattice.size_cm=3.2",
                   "--set", "material.runout_cm=0.016", "--set", "source.flux_cm3_s=0.01", "--set", "run.duration_s=4",
                   "--set", "rules.impact_zone=false"])
    assert rc == 3
    summary = json.loads((out / "summary.json").read_text())
    assert summary["status"] == "failed" and summary["failure_invariant"] == "speed cap"
    assert "material.runout_cm = 0.016 is shorter than one cell" in summary["failure"]
    assert summary["failure"] in capsys.readouterr().err
