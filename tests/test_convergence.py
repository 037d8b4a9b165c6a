"""The convergence experiment's machinery on a tiny pile, and its order fit on known data."""

import csv
import json
import math

import numpy as np
import pytest

from ca_river.experiments.convergence import COLUMNS, Point, observed_order, run_convergence

TINY = {"pile": ("bcii", ["lattice.size_cm=2.4", "run.duration_s=2.5",
                          "run.snapshot_every_s=2.5", "observe.river=false", "material.saltation_cm=0.2"])}


@pytest.fixture(scope="module")
def tiny(tmp_path_factory):
    out = tmp_path_factory.mktemp("conv")
    points = [Point("pile", 0.2), Point("pile", 0.1), Point("pile", 0.2, seed=2)]
    return out, run_convergence(out, points, scenes=TINY, progress=None)


def test_csv_columns_and_finest_rows(tiny):
    out, result = tiny
    with open(out / "convergence.csv", newline="") as fh:
        reader = csv.DictReader(fh)
        rows = list(reader)
    assert reader.fieldnames == COLUMNS
    # own-seed runs only, one row per quantity and run; the second seed goes to seed_scatter.csv
    assert {float(r["dx_cm"]) for r in rows} == {0.2, 0.1}
    quantities = {r["quantity"] for r in rows}
    assert quantities == {"pile:r_t_exponent", "pile:r_law_ratio", "pile:flank_slope_deg", "pile:mass_residual_cm3"}
    finest = [r for r in rows if float(r["dx_cm"]) == 0.1]
    assert len(finest) == len(quantities)
    for r in finest:
        assert math.isfinite(float(r["value"])), r
        assert float(r["error_vs_finest"]) == 0.0, r
    coarse = {r["quantity"]: r for r in rows if float(r["dx_cm"]) == 0.2}
    for q, r in coarse.items():
        fine = next(f for f in finest if f["quantity"] == q)
        assert float(r["error_vs_finest"]) == pytest.approx(float(r["value"]) - float(fine["value"]))
    # the errors against the law are value minus the paper's value
    r = coarse["pile:r_t_exponent"]
    assert float(r["error_vs_law"]) == pytest.approx(float(r["value"]) - 1 / 3)
    assert float(coarse["pile:flank_slope_deg"]["error_vs_law"]) == pytest.approx(
        float(coarse["pile:flank_slope_deg"]["value"]) - 36.5)
    # each run's own wall time and step count, and its summary's error block
    for r in rows:
        assert float(r["wall_s"]) > 0 and int(r["steps"]) > 0 and float(r["dt_s"]) > 0
    summary = json.loads((out / "runs" / "pile_dx0.1_c0.5" / "summary.json").read_text())
    assert summary["errors"]["mass_residual_cm3"] == 0.0
    assert {"speed_cap_hits", "speed_cap_hits_per_step", "max_static_slope_deg", "slope_violations"} <= set(summary["errors"])
    assert (out / "error_vs_runtime.png").stat().st_size > 0


def test_seed_scatter_pairs_the_second_seed_with_the_first(tiny):
    out, result = tiny
    scatter = result["scatter"]
    assert {s["quantity"] for s in scatter} == {r["quantity"] for r in result["rows"]}
    for s in scatter:
        assert s["dx_cm"] == 0.2 and s["seed_a"] == 1 and s["seed_b"] == 2
        if math.isfinite(s["value_a"]) and math.isfinite(s["value_b"]):
            assert s["scatter"] == pytest.approx(abs(s["value_b"] - s["value_a"]))
    # two seeds grow two different piles (the rounding is stochastic)
    r = next(s for s in scatter if s["quantity"] == "pile:r_t_exponent")
    assert r["value_a"] != r["value_b"]


@pytest.mark.parametrize("order", [0.5, 1.0, 2.0, 3.0])
def test_observed_order_recovers_a_known_order(order):
    dx = np.array([0.2, 0.141, 0.1, 0.071])
    err = 0.7 * dx ** order * (-1) ** np.arange(4)      # the sign of an error does not matter
    assert observed_order(dx, err) == pytest.approx(order, rel=1e-9)


def test_observed_order_needs_two_cell_sizes():
    assert math.isnan(observed_order([0.1, 0.1], [0.01, 0.02]))
    assert math.isnan(observed_order([0.2, 0.1], [0.01, 0.0]))       # a zero error carries no order
    assert observed_order([0.2, 0.1, 0.05], [0.04, 0.0, 0.0025]) == pytest.approx(2.0)


@pytest.mark.parametrize("zone, jet_radius, warned", [(True, 0.15, False), (True, 0.25, False), (False, 0.25, True)])
def test_the_saltation_fast_state_is_flagged_not_silent(tmp_path, zone, jet_radius, warned):
    # with the flight counter (rules.impact_zone = false) a wider jet footprint at the default
    # cell puts the saltation rule in its fast, flank-flattening state (docs/model.md): the run
    # must say so; the stirred jet cells of the model have no fast state
    from conftest import run_cli

    out = tmp_path / "run"
    res = run_cli("run", "bcii", "--out", str(out), "--quiet", "--threads", "1", "--set", "rules.preset=none",
                  "--set", "lattice.size_cm=5", "--set", "run.duration_s=10", "--set", "observe.river=false",
                  "--set", f"source.jet_radius_cm={jet_radius}", "--set", f"rules.impact_zone={str(zone).lower()}")
    assert res.returncode == 0, res.stderr
    errors = json.loads((out / "summary.json").read_text())["errors"]
    assert (errors["speed_cap_hits_per_step"] > 0.5) == warned
    assert bool(errors["warnings"]) == warned
    assert ("ca-river: warning: the speed cap bound" in res.stderr) == warned


@pytest.mark.parametrize("dx, warned", [(0.2, True), (0.1, False)])
def test_a_jet_on_one_cell_is_flagged(tmp_path, dx, warned):
    # at dx 0.2 the default jet (radius 0.15 cm) lands on its impact cell only, which bounces no
    # grain: no crater, and no river formed there in any run (docs/model.md, session 8)
    from conftest import run_cli

    out = tmp_path / "run"
    res = run_cli("run", "bcii", "--out", str(out), "--quiet", "--threads", "1", "--set", "lattice.size_cm=3",
                  "--set", "run.duration_s=1", "--set", "observe.river=false", "--set", f"lattice.dx_cm={dx}")
    assert res.returncode == 0, res.stderr
    warnings = json.loads((out / "summary.json").read_text())["errors"]["warnings"]
    assert any("lands on one cell" in w for w in warnings) == warned
    assert ("no crater forms" in res.stderr) == warned


def test_a_finished_point_is_reused_only_on_this_generation_and_scene(tmp_path):
    """``run_point`` reuses a finished run of the same scene values, whatever its comments, and only one
    that ran on this generation of the rules (a run of an older model is run again)."""
    from ca_river.experiments.convergence import _reusable, plan, resolve
    from ca_river.model.generation import GENERATION
    from ca_river.model.scene import dumps_scene
    from ca_river.running.io import write_json
    from ca_river.running.rundir import RunDir

    scene = resolve(plan(fast=True)[0], None)
    run = RunDir(tmp_path / "run")
    run.path.mkdir()
    run.scene_path.write_text("# written by hand\n" + dumps_scene(scene))
    write_json(run.summary_path, {"status": "complete", "model_generation": GENERATION})
    assert _reusable(run, scene)
    write_json(run.summary_path, {"status": "complete", "model_generation": GENERATION - 1})
    assert not _reusable(run, scene)
    write_json(run.summary_path, {"status": "complete", "model_generation": GENERATION})
    other = {**scene, "source": {**scene["source"], "flux_cm3_s": scene["source"]["flux_cm3_s"] * 2}}
    assert not _reusable(run, other)
    run.scene_path.write_text(dumps_scene(scene).replace("saltation_cm = 0.6", "saltation_cm = 10000.0"))
    assert not _reusable(run, scene)      # a scene this code refuses: run again, no traceback


def _rows(quantity, errors):
    return [{"quantity": quantity, "dx_cm": dx, "courant": 0.5, "error_vs_finest": e, "error_vs_law": e + 1.0}
            for dx, e in errors.items()]


def test_an_order_is_read_only_where_the_errors_stand_above_the_seed_scatter():
    from ca_river.experiments.convergence import order_table
    # second order, errors far above the scatter; the same slope but buried in the scatter
    clean = _rows("a", {0.4: 0.16, 0.2: 0.04, 0.1: 0.01, 0.05: 0.0})
    noisy = _rows("b", {0.4: 0.16, 0.2: 0.04, 0.1: 0.01, 0.05: 0.0})
    lone = _rows("c", {0.2: 0.3, 0.05: 0.0})
    scatter = [{"quantity": "a", "scatter": 0.001}, {"quantity": "b", "scatter": 0.5}]
    got = {r["quantity"]: r for r in order_table(clean + noisy + lone, scatter)}
    assert got["a"]["order_vs_finest"] == pytest.approx(2.0)
    assert got["a"]["statement"].startswith("order 2.00")
    assert got["b"]["order_vs_finest"] == pytest.approx(2.0)   # the fit alone would say second order
    assert got["b"]["statement"].startswith("no order: the errors lie within")
    assert got["c"]["statement"].startswith("no order: fewer than two")
    assert got["a"]["largest_error_vs_finest"] == pytest.approx(0.16)


def test_orders_csv_says_for_every_quantity_whether_it_has_an_order(tiny):
    out, result = tiny
    with open(out / "orders.csv", newline="") as fh:
        rows = list(csv.DictReader(fh))
    assert {r["quantity"] for r in rows} == {r["quantity"] for r in result["rows"]}
    for r in rows:   # two cell sizes give one coarse error: no slope to fit
        assert r["statement"].startswith(("no order", "exact")), r
