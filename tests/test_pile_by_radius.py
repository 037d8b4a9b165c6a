"""experiments/pile_by_radius.py on planted time series (no simulation)."""

import doctest
import importlib.util
from pathlib import Path

import numpy as np

from ca_river.observe import regimes, stopup

_PATH = Path(__file__).resolve().parent.parent / "experiments" / "pile_by_radius.py"
_SPEC = importlib.util.spec_from_file_location("pile_by_radius", _PATH)
by_radius = importlib.util.module_from_spec(_SPEC)
_SPEC.loader.exec_module(by_radius)


def _pile(seconds=120.0, dt=0.2):
    """A pile growing 2 -> 8 cm whose river turns steadily; the foot goes quiet in bursts beyond 6 cm,
    and one front climbs from the foot half-way up the flank at 1.2 cm/s near t = 50 s."""
    t = np.arange(0.0, seconds, dt)
    r = 2.0 + 6.0 * t / seconds
    quiet = (r >= 6.0) & ((t % 4.0) < 2.0)
    front = r.copy()
    climb = (t >= 50.0) & (t < 52.0)
    front[climb] = r[climb] - 1.2 * (t[climb] - 50.0 + dt)
    return {"time_s": t, "radius_cm": r, "foot_flux_cm3": np.where(quiet, 0.0, 0.01),
            "river_azimuth_deg": 30.0 * t, "omega_rad_s": np.full(t.size, np.radians(30.0)),
            "river_share": np.full(t.size, 0.8), "front_radius_cm": front, "front_azimuth_deg": np.zeros(t.size)}


def test_doctests_hold():
    assert doctest.testmod(by_radius).failed == 0


def test_bins_read_the_planted_quiet_stretch_front_and_turns():
    ts = _pile()
    speeds = stopup.front_speed_cm_s(ts["time_s"], ts["front_radius_cm"], ts["front_azimuth_deg"], dx_cm=0.1,
                                     foot_radius=ts["radius_cm"])
    labels = regimes.classify(ts["time_s"], ts["foot_flux_cm3"], ts["river_azimuth_deg"], ts["river_share"],
                              stopup_cm_s=speeds, window_s=10.0)
    settled = ts["time_s"] >= 10.0
    rows = by_radius.series_rows(ts, labels, speeds, np.arange(2.0, 9.0, 1.0), settled, 0.1)
    by_lo = {w["r_lo"]: w for w in rows}
    assert [w["r_lo"] for w in rows] == [2.0, 3.0, 4.0, 5.0, 6.0, 7.0]
    assert by_lo[4.0]["fronts"] == 1 and abs(by_lo[4.0]["front_speed"] - 1.2) < 0.05
    assert 0.3 < by_lo[4.0]["front_climb_max"] < 0.6
    assert sum(w["fronts"] for w in rows) == 1
    assert 0.0 < by_lo[4.0]["short"] < 0.1 and by_lo[3.0]["short"] == 0.0 and by_lo[4.0]["unfed"] == 0.0
    for lo in (6.0, 7.0):                          # bursts and quiet spells: half the samples quiet
        assert abs(by_lo[lo]["quiet"] - 0.5) < 0.05
    assert by_lo[7.0]["spells"] == 5 and abs(by_lo[7.0]["spell_max"] - 2.0) < 1e-6   # planted: 2 s every 4 s
    assert by_lo[5.0]["spells"] == 0
    # the planted river turns 30 deg/s: from the last fed sample before to the first after, 2.2 s
    assert abs(by_lo[7.0]["resume_shift_deg"] - 30.0 * 2.2) < 1e-6
    assert by_lo[6.0]["intermittent"] > 0.5 and by_lo[7.0]["intermittent"] == 1.0   # the window fills up
    # steady at 5-6 cm but for the window after the front (10 s reach past r = 5)
    assert by_lo[5.0]["quiet"] == 0.0 and by_lo[5.0]["continuous"] > 0.85 and by_lo[5.0]["unstable"] == 0.0
    assert abs(by_lo[5.0]["turns"] - 30.0 * 20.0 / 360.0) < 0.05      # 20 s per bin at 30 deg/s
    rows_cont = [dict(w, continuous=1.0, omega=0.5 * (w["r_lo"] + w["r_hi"]) ** -2.0) for w in rows]
    assert abs(by_radius.omega_exponent(rows_cont, 2.5) + 2.0) < 1e-9


def _planted_labels(parts, dr=0.005):
    """Labels of a pile growing by ``dr`` per sample through ``parts``: (radius to, pattern),
    the pattern repeated over the stretch (e.g. 10 'continuous' then 2 'intermittent')."""
    radius, labels, r = [], [], 2.0
    for r_to, pattern in parts:
        k = 0
        while r < r_to - 1e-9:
            radius.append(r)
            labels.append(pattern[k % len(pattern)])
            r += dr
            k += 1
    return np.array(radius), np.array(labels)


def test_share_radii_read_a_planted_regime_sequence_and_skip_single_fronts():
    """Unstable to 4 cm (with a front at 3 cm), one continuous river to 6 cm (one front at
    5 cm: 20 samples, as a 10-s window at F = 0.5), continuous and intermittent alternating with a
    growing intermittent share to 8 cm, intermittent only (some unstable) to 9.5 cm."""
    parts = [(3.0, ["unstable"]), (3.1, ["intermittent"]), (4.0, ["unstable"]),
             (5.0, ["continuous"]), (5.1, ["intermittent"]), (6.0, ["continuous"]),
             (7.0, ["continuous"] * 7 + ["intermittent"] * 3), (8.0, ["continuous"] * 4 + ["intermittent"] * 6),
             (9.5, ["intermittent"] * 9 + ["unstable"])]
    r, labels = _planted_labels(parts)
    settled = np.ones(r.size, bool)
    got = by_radius.share_radii(r, labels, settled)
    assert abs(got["r1"] - 4.0) < 0.3              # the first centre whose window is half continuous
    assert abs(got["r2"] - 6.0) < 0.3              # not 5.0: the single front there is too small a share
    assert abs(got["r3"] - 8.0) < 0.3
    assert abs(got["window_cm"] - 2.0) < 0.4 and got["window_continuous"] > 0.9 and not got["window_open"]
    # the first intermittent sample after r1 (observe.regimes) falls on the single front
    old = regimes.transition_radii(np.arange(r.size) * 0.2, r, list(labels), window_s=10.0)
    assert abs(old["r2"] - 5.0) < 0.01


def test_share_radii_without_a_continuous_window_give_a_direct_transition():
    """Unstable (a few short continuous spells) to 7 cm, then intermittent takes over: no r1,
    a window of width 0, r2 at the takeover; the run ends while the intermittent share is still
    mixed with continuous spells, so r3 is censored (NaN)."""
    parts = [(7.0, ["unstable"] * 17 + ["continuous"] * 3), (8.5, ["intermittent"] * 6 + ["continuous"] * 4)]
    r, labels = _planted_labels(parts)
    got = by_radius.share_radii(r, labels, np.ones(r.size, bool))
    assert np.isnan(got["r1"]) and got["window_cm"] == 0.0
    assert abs(got["r2"] - 7.0) < 0.3
    assert np.isnan(got["r3"])
    assert got["longest_continuous_cm"] == 0.0


def test_a_pile_that_stays_unstable_after_a_burst_of_fronts_has_no_r3():
    """A burst of fronts on the small pile (r2), then unstable to the end with no continuous
    river: the continuous share is gone throughout, but the pile is not intermittent only."""
    parts = [(2.0, ["unstable"] * 10), (3.0, ["intermittent"] * 10), (8.0, ["unstable"] * 10)]
    r, labels = _planted_labels(parts)
    got = by_radius.share_radii(r, labels, np.ones(r.size, bool))
    assert np.isnan(got["r1"]) and abs(got["r2"] - 2.0) < 0.3
    assert np.isnan(got["r3"])


def test_csv_and_flux_figure_carry_each_runs_radii(tmp_path):
    """The csv lists the runs by flux with their radii (blank where NaN); the flux figure is written."""
    import csv

    r, labels = _planted_labels([(4.0, ["unstable"]), (6.0, ["continuous"]), (8.0, ["intermittent"])])
    prof = by_radius.regime_profile(r, labels, np.ones(r.size, bool))
    base = {"profile": prof, "final_r": 8.0, "onset_r": 4.0, "old_r1": 4.0, "old_r2": 6.0, "old_r3": 6.0,
            "intermittent_by_cm": {6: 1.0}, "quiet": 0.1, "fronts": 3, "turns_after_onset": 2.0,
            "turns_one_way": 2.0, "command": "cmd", "seed": 3, "poured_cm3": 500.0}
    high = dict(base, flux=2.0, **by_radius.share_radii(r, np.where(labels == "continuous", "unstable", labels),
                                                         np.ones(r.size, bool)))
    low = dict(base, flux=0.5, **by_radius.share_radii(r, labels, np.ones(r.size, bool)))
    by_radius.write_csv(str(tmp_path / "piles.csv"), [("high", high), ("low", low)])
    rows = list(csv.DictReader(open(tmp_path / "piles.csv")))
    assert [row["flux_cm3_s"] for row in rows] == ["0.5", "2"]
    assert abs(float(rows[0]["r1_cm"]) - 4.0) < 0.3 and abs(float(rows[0]["r2_cm"]) - 6.0) < 0.3
    assert rows[1]["r1_cm"] == "" and float(rows[1]["window_cm"]) == 0.0
    assert rows[0]["intermittent_6_7cm"] == "1.000" and rows[0]["intermittent_5_6cm"] == ""
    by_radius.draw_flux([("high", high), ("low", low)], str(tmp_path / "flux.png"))
    assert (tmp_path / "flux.png").stat().st_size > 1000


def test_the_run_command_names_every_key_the_pile_changed():
    """A rule switched off, the flux and the table are in the command; a key left at the river
    scene's value is not (the seed always is)."""
    from ca_river.model.scene import load_scene

    scene = load_scene("river", ["source.flux_cm3_s=0.25", "lattice.size_cm=22", "rules.impact_zone=false",
                                 "run.duration_s=333.3333333333333"])[0]
    cmd = by_radius.run_command(scene)
    for part in ("--set run.seed=3", "--set source.flux_cm3_s=0.25", "--set lattice.size_cm=22",
                 "--set rules.impact_zone=false", "--set run.duration_s=333.3333333333333"):
        assert part in cmd
    assert "material." not in cmd and cmd.count("--set") == 5
