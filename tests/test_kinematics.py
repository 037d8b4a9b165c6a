"""The kinematics experiment's crest screw (target K6): the fit, the run's h' and omega, the report's checks.

No simulation: planted surfaces, planted run folders and planted table rows (well under a second each).
"""

import csv
import math
from pathlib import Path

import numpy as np
import pytest

from ca_river.experiments import kinematics
from ca_river.model.scene import dumps_scene, load_scene
from ca_river.observe import river
from ca_river.report import plan as report_plan
from ca_river.report.evidence import read_outputs
from ca_river.report.measure import measure
from ca_river.report.targets import verdict
from ca_river.running.io import atomic_write_text, write_csv, write_json, write_npz
from ca_river.running.rundir import RunDir

REPO = Path(__file__).resolve().parents[1]
TAN0 = math.tan(math.radians(36.5))


def _screw_pile(river_az_deg: float, direction: int, slope_cm_rad: float, theta_c_deg: float = 150.0,
                n: int = 81, dx: float = 0.1, h0: float = 3.0) -> np.ndarray:
    """A cone whose top holds a crater rim, a flat ring 0.5 to 0.8 cm from the axis at ``delta h(theta) =
    0.3 + slope (theta - theta_c)`` above the centre behind the river (theta in radians), and no rim (a flat
    top) before theta_c."""
    ii, jj = np.indices((n, n), dtype=float)
    c = (n - 1) / 2
    r = np.hypot(ii - c, jj - c) * dx
    lab = np.degrees(np.arctan2(jj - c, ii - c)) % 360.0
    theta = ((river_az_deg - lab) if direction > 0 else (lab - river_az_deg)) % 360.0
    rim = np.where(theta > theta_c_deg, 0.3 + slope_cm_rad * np.radians(theta - theta_c_deg), 0.0)
    return np.where(r < 0.8, h0 + rim * np.minimum(r / 0.5, 1.0), h0 + rim - TAN0 * (r - 0.8))


@pytest.mark.parametrize("direction", [1, -1])
def test_a_planted_screw_comes_out_with_its_slope(direction):
    """The crest read off a planted surface (crater_crest), turned into the river's frame and fitted
    over theta_c..360 gives the planted slope; a flat-topped pile gives no sector."""
    static = _screw_pile(100.0, direction, -0.03)
    crest = river.river_frame(river.crater_crest(static, 0.1, (40, 40), r_max_cm=1.5), 100.0, direction)
    angles = river.frame_angles_deg(crest.size)
    theta_c = river.theta_c_deg(crest, 0.5 * np.nanmax(crest))
    assert theta_c == pytest.approx(150.0, abs=5.0)
    fit = river.crest_screw_fit(angles, crest, theta_c)
    assert fit["slope_cm_rad"] == pytest.approx(-0.03, rel=0.05) and fit["r2"] > 0.95
    assert fit["share_above_centre"] == 1.0 and fit["points"] >= 40 and fit["reason"] == ""
    # the opposite screw (rising behind the river) comes out as such
    up = river.river_frame(river.crater_crest(_screw_pile(100.0, direction, 0.02), 0.1, (40, 40), r_max_cm=1.5),
                           100.0, direction)
    assert river.crest_screw_fit(angles, up, river.theta_c_deg(up, 0.5 * np.nanmax(up)))["slope_cm_rad"] == \
        pytest.approx(0.02, rel=0.05)
    flat = river.crater_crest(_screw_pile(100.0, direction, 0.0, theta_c_deg=400.0), 0.1, (40, 40), r_max_cm=1.5)
    assert math.isnan(river.theta_c_deg(flat, 0.1))
    assert math.isnan(river.crest_screw_fit(angles, flat, math.nan)["slope_cm_rad"])


def _run(path: Path, top_rise: float, omega: float, centre_rise: float) -> RunDir:
    """A run folder whose top rises at ``top_rise`` cm/s, whose centre (snapshots every 5 s) rises at
    ``centre_rise`` and whose river turns at ``omega`` rad/s (clockwise: a negative azimuth rate)."""
    scene = load_scene("bcii", ["source.flux_cm3_s=0.5", "lattice.size_cm=4"])[0]
    run = RunDir(path)
    run.path.mkdir(parents=True)
    atomic_write_text(run.scene_path, dumps_scene(scene))
    for k, t in enumerate(np.arange(0.0, 201.0, 5.0)):
        static = np.full((40, 40), 1.0 + centre_rise * t)
        write_npz(run.snapshot_path(k), static_cm=static, mobile_cm=np.zeros_like(static), time_s=np.array(t),
                  dx_cm=np.array(0.1))
    write_json(run.summary_path, {"status": "complete"})
    return run


def test_the_screw_of_a_run_reads_h_prime_and_omega_over_the_last_turn(tmp_path):
    """h' from the apex column and omega from the river's motion over the last whole turn only; the
    law -h'/omega and the ratio of the crest's slope to it."""
    run = _run(tmp_path / "run", 0.002, 0.1, 0.0025)
    t = np.arange(0.0, 200.01, 0.2)
    turn_s = 2 * math.pi / 0.1
    motion = -np.degrees(0.1 * t)                     # a clockwise river; theta grows behind it all the same
    apex = np.where(t < 200 - turn_s, 1.0 + 0.01 * t, 1.0 + 0.01 * (200 - turn_s) + 0.002 * (t - 200 + turn_s))
    angles = river.frame_angles_deg(72)
    crest = np.where(angles > 150, 0.3 - 0.015 * np.radians(angles - 150), 0.0)
    got = kinematics.screw_of_run(run, t, motion, apex, angles, crest, 150.0)
    assert got["last_turn_s"] == pytest.approx(turn_s, abs=0.3)
    assert got["top_rise_cm_s"] == pytest.approx(0.002, rel=1e-3)   # the faster rise before the last turn left out
    assert got["centre_rise_cm_s"] == pytest.approx(0.0025, rel=1e-6)
    assert got["omega_end_rad_s"] == pytest.approx(0.1, rel=1e-2)   # a turn over its time, to the 0.2-s sample
    assert got["omega_fit_rad_s"] == pytest.approx(0.1, rel=1e-6)
    assert got["screw_law_cm_rad"] == pytest.approx(-0.02, rel=1e-2)
    assert got["screw_slope_cm_rad"] == pytest.approx(-0.015, rel=1e-6)
    assert got["screw_ratio"] == pytest.approx(0.75, rel=1e-2) and got["screw_points"] == 41
    assert got["crest_share_above_centre"] == 1.0 and set(kinematics.SCREW_COLUMNS) <= set(got)
    # a river that steps back and forth: omega is its net turn over the last turn's time, not a fitted slope
    jumpy = motion + np.where((t >= 150) & (t < 160), -300.0, 0.0)   # 300 deg on and back within the turn
    back = kinematics.screw_of_run(run, t, jumpy, apex, angles, crest, 150.0)
    assert back["omega_end_rad_s"] == pytest.approx(0.1, rel=1e-2) and back["last_turn_s"] == got["last_turn_s"]
    assert abs(back["omega_fit_rad_s"] / 0.1 - 1) > 0.1


def test_the_experiment_table_keeps_its_columns_and_adds_the_screws():
    """kinematics.csv's columns: those written before K6 was measured, in their order, then the screw
    columns (each named with its unit or as a count, share or ratio), run_dir last; the committed table
    has exactly them."""
    before = ["flux_cm3_s", "seed", "boundary", "direction", "turns_after_onset", "omega_r_exponent",
              "omega_t_exponent", "omega_law_ratio", "omega_law_ratio_runout", "delta_r_cm", "river_slope_deg",
              "far_slope_deg", "theta_c_deg", "onset_radius_cm"]
    assert kinematics.COLUMNS == before + kinematics.SCREW_COLUMNS + ["run_dir"]
    units = ("_s", "_cm_s", "_rad_s", "_cm_rad", "_cm", "_r2", "_points", "_ratio", "_share_above_centre")
    assert all(c.endswith(units) for c in kinematics.SCREW_COLUMNS)
    with open(REPO / "docs" / "kinematics" / "kinematics.csv") as f:
        assert next(csv.reader(f)) == kinematics.COLUMNS


def _k6(tmp_path, rows):
    plan = next(p for p in report_plan.plans(fast=False) if p.id == "kinematics")
    base = {k: 1.0 for k in kinematics.COLUMNS}
    write_csv(tmp_path / "kinematics.csv", kinematics.COLUMNS,
              [{**base, "boundary": "bcii", "run_dir": "elsewhere", **r} for r in rows])
    evidence = {"kinematics": read_outputs(report_plan.Source(plan, tmp_path, False, "cmd", "reused"))}
    return measure("K6", evidence, {})


def test_the_report_judges_the_screw_from_the_table(tmp_path):
    """K6's checks: the crest's share above the centre (at least 0.9), the slope's sign and its ratio to
    -h'/omega (within 30 %), the median over the piles with a fit; a pile without one says why."""
    pile = dict(direction=1, theta_c_deg=150.0, screw_points=41, screw_r2=0.8, crest_share_above_centre=1.0,
                screw_slope_cm_rad=-0.02, screw_ratio=0.9)
    met = _k6(tmp_path, [pile, {**pile, "screw_ratio": 1.2}, {**pile, "seed": 2, "direction": 0}])
    assert [c.finite for c in met] == [[1.0, 1.0], [-0.02, -0.02], [0.9, 1.2]]
    assert [verdict(c)[0] for c in met] == ["met", "met", "met"] and "median R^2 0.80" in met[1].what
    missed = _k6(tmp_path, [{**pile, "screw_ratio": 0.4, "crest_share_above_centre": 0.5},
                            {**pile, "screw_ratio": 0.6, "crest_share_above_centre": 0.8}])
    assert [verdict(c)[0] for c in missed] == ["missed", "met", "missed"]
    assert verdict(missed[2])[1].startswith("missed by 0.5 ")
    wrong_way = _k6(tmp_path, [{**pile, "screw_slope_cm_rad": 0.02, "screw_ratio": -1.0}])
    assert [verdict(c)[0] for c in wrong_way] == ["met", "missed", "missed"]
    few = {**pile, "seed": 3, "theta_c_deg": 340.0, "screw_points": 3, "screw_slope_cm_rad": math.nan,
           "screw_ratio": math.nan}
    mixed = _k6(tmp_path, [pile, few])
    assert mixed[2].finite == [0.9] and "seed 3, bcii: 3 entries in theta_c = 340 < theta < 360 deg" in mixed[1].what
    (none,) = {verdict(c)[1] for c in _k6(tmp_path, [few, {**few, "seed": 4, "theta_c_deg": math.nan}])[1:]}
    assert none.startswith("not measurable: no pile with a river has a screw fit") and "no crest, so no sector" in none


def test_a_table_written_before_the_screw_is_not_measurable(tmp_path):
    plan = next(p for p in report_plan.plans(fast=False) if p.id == "kinematics")
    old = [c for c in kinematics.COLUMNS if c not in kinematics.SCREW_COLUMNS]
    write_csv(tmp_path / "kinematics.csv", old, [{**{k: 1.0 for k in old}, "boundary": "bcii", "run_dir": "x"}])
    evidence = {"kinematics": read_outputs(report_plan.Source(plan, tmp_path, False, "cmd", "reused"))}
    (check,) = measure("K6", evidence, {})
    assert verdict(check)[0] == "not measurable" and "re-run the experiment" in check.reason
