"""``ca-river experiment kinematics``: the revolving river measured against the paper's laws.

Grows BCII piles of the model at several fluxes and seeds (and one BCI pile), then measures from each run's time series and last snapshot: the direction and
number of turns after the river settles (the first ``continuous`` stretch), the
exponents of omega against r and t, the ratio of omega to the mass balance
2F / (r^2 delta_r tan Phi0) (with the measured delta_r and Phi0), the slope inside the
river and far from it, and theta_c where the crater's crest begins behind the river.
Writes ``kinematics.csv``, ``omega_vs_radius.png``, ``omega_vs_time.png``,
``slope_vs_azimuth.png``, ``crater.png`` and ``river.gif`` (the run that turned most).
"""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np

from ca_river.observe import regimes, river
from ca_river.running.io import read_npz, write_csv
from ca_river.running.rundir import RunDir
from ca_river.observe.observables import impact_centre

#: The crest's screw (K6), all over the river's last turn (:func:`screw_of_run`): the time it took,
#: the rise of the pile's top (apex_height_cm, the run's highest static cell) and, as a cross-check, of
#: the static surface at the centre (from the snapshots in that turn), the river's angular velocity,
#: the paper's slope -h'/omega (top_rise over omega_end), the crest's measured slope over
#: theta_c < theta < 360 deg (:func:`~ca_river.observe.river.crest_screw_fit`) with its standard error,
#: R^2 and number of 5-deg entries, their ratio, the share of the sector's entries with the crest above
#: the centre and their mean height.
SCREW_COLUMNS = ["last_turn_s", "top_rise_cm_s", "centre_rise_cm_s", "omega_end_rad_s", "omega_fit_rad_s",
                 "screw_law_cm_rad", "screw_slope_cm_rad", "screw_slope_err_cm_rad", "screw_r2", "screw_points",
                 "screw_ratio", "crest_share_above_centre", "crest_mean_cm"]
COLUMNS = ["flux_cm3_s", "seed", "boundary", "direction", "turns_after_onset", "omega_r_exponent", "omega_t_exponent",
           "omega_law_ratio", "omega_law_ratio_runout", "delta_r_cm", "river_slope_deg", "far_slope_deg", "theta_c_deg", "onset_radius_cm",
           *SCREW_COLUMNS, "run_dir"]


def measure_run(run_dir: Path) -> dict:
    """The kinematic row of one finished run folder (see :data:`COLUMNS`)."""
    run = RunDir(run_dir)
    scene, ts = run.scene(), run.timeseries()
    flux = scene["source"]["flux_cm3_s"]
    t, r, az, omega = ts["time_s"], ts["radius_cm"], ts["river_azimuth_deg"], ts["omega_rad_s"]
    # labelled again, as the phase diagram does: the stored column is the code's that ran the pile
    labels = np.asarray(regimes.label_history(ts, scene)[0])
    continuous = labels == "continuous"
    row = {"flux_cm3_s": flux, "seed": scene["run"]["seed"], "boundary": scene["boundary"]["kind"],
           "run_dir": str(run.path),
           # the run's own Phi0 and Phi1, the lines its slope profile is drawn against
           "_angles": (scene["material"]["rest_angle_deg"], scene["material"]["stop_angle_deg"])}
    nan = math.nan
    if not continuous.any():
        row.update(direction=0, turns_after_onset=0.0, omega_r_exponent=nan, omega_t_exponent=nan, omega_law_ratio=nan,
                   omega_law_ratio_runout=nan,
                   delta_r_cm=nan, river_slope_deg=nan, far_slope_deg=nan, theta_c_deg=nan, onset_radius_cm=nan,
                   **{k: nan for k in SCREW_COLUMNS})
        return row
    read = river.turns_after_onset(t, r, az, labels)   # the same reading as summary.json's river block
    onset = read["onset_index"]
    after = slice(onset, None)
    ok = np.isfinite(az[after])
    turned, direction = read["signed_turns_after_onset"], read["direction"]
    # omega from the river's own motion (switches to another stream left out) over the settled
    # stretch, in windows of ~10 samples
    motion = river.river_motion_deg(t[after], az[after])
    tt, aa, rr = t[after][ok], np.radians(motion[ok]), r[after][ok]
    win = max(5, len(tt) // 8)
    w_t, w_r, w_om = [], [], []
    for k in range(0, len(tt) - win + 1, win):
        sl = slice(k, k + win)
        w_om.append(abs(np.polyfit(tt[sl], aa[sl], 1)[0]))
        w_t.append(tt[sl].mean())
        w_r.append(rr[sl].mean())
    w_t, w_r, w_om = map(np.array, (w_t, w_r, w_om))
    good = w_om > 0
    r_exp = np.polyfit(np.log(w_r[good]), np.log(w_om[good]), 1)[0] if good.sum() >= 3 else nan
    t_exp = np.polyfit(np.log(w_t[good]), np.log(w_om[good]), 1)[0] if good.sum() >= 3 else nan
    # measured delta_r: the helicoid's jump at the foot while the river runs; measured Phi0: the far slope
    delta_r = float(np.nanmedian(ts["helicoid_jump_cm"][after]))
    last = run.last_snapshot()
    static, dx = last["static_cm"].astype(float), float(last["dx_cm"])
    centre = impact_centre(scene, static.shape, dx)
    R = float(r[-1])
    slopes = river.slope_by_azimuth(static, dx, centre, 0.3 * R, 0.8 * R)
    frame = river.river_frame(slopes, float(az[np.isfinite(az)][-1]) % 360.0, direction or 1)
    bins = len(frame)
    river_slope = float(np.nanmean(frame[: max(1, bins // 24)].tolist() + frame[-max(1, bins // 24):].tolist()))
    far_slope = float(np.nanmedian(frame[bins // 2: bins * 5 // 6]))
    phi0 = math.radians(far_slope)
    law = 2 * flux / (w_r ** 2 * max(delta_r, 1e-6) * math.tan(phi0))
    ratio = float(np.median(w_om / law))
    # the same law with the scene's run-out as delta_r (the paper's reading of delta_r)
    runout = scene["material"]["runout_cm"]
    ratio_runout = float(np.median(w_om / (2 * flux / (w_r ** 2 * runout * math.tan(phi0)))))
    crest = river.crater_crest(static, dx, centre)
    crest_frame = river.river_frame(crest, float(az[np.isfinite(az)][-1]) % 360.0, direction or 1)
    theta_c = river.theta_c_deg(crest_frame, threshold_cm=0.5 * float(np.nanmax(crest_frame)))
    row.update(direction=direction, turns_after_onset=abs(float(turned)), omega_r_exponent=float(r_exp),
               omega_t_exponent=float(t_exp), omega_law_ratio=ratio, omega_law_ratio_runout=ratio_runout,
               delta_r_cm=delta_r,
               river_slope_deg=river_slope, far_slope_deg=far_slope, theta_c_deg=float(theta_c),
               onset_radius_cm=float(r[onset]))
    screw = screw_of_run(run, t[after], motion, ts["apex_height_cm"][after], river.frame_angles_deg(len(crest_frame)),
                         crest_frame, float(theta_c))
    row.update({k: screw[k] for k in SCREW_COLUMNS})
    row["_onset_index"] = onset   # the sample where the river settled, in the labels read above
    row["_windows"] = {"t": w_t.tolist(), "r": w_r.tolist(), "omega": w_om.tolist(), "law": law.tolist()}
    row["_profiles"] = {"angle_deg": river.frame_angles_deg(bins).tolist(), "slope_deg": frame.tolist(),
                        "crest_angle_deg": river.frame_angles_deg(len(crest_frame)).tolist(),
                        "crest_cm": crest_frame.tolist(), "theta_c_deg": float(theta_c),
                        "screw": {**{k: screw[k] for k in SCREW_COLUMNS}, "intercept_cm": screw["intercept_cm"],
                                  "reason": screw["reason"]}}
    return row


def last_turn_start(time_s, motion_deg) -> int:
    """Index of the first sample of the river's last whole turn: the latest sample at least 360
    degrees of the river's own motion (:func:`~ca_river.observe.river.river_motion_deg`) before its
    last; 0 (the whole series) when it turned less than once.

    The crest behind the river at theta was frozen when the river passed there, theta / omega
    ago, so the crest over theta_c < theta < 360 deg records the pile over this last turn.

    >>> t = np.arange(10.0)
    >>> last_turn_start(t, 100.0 * t), last_turn_start(t, -100.0 * t), last_turn_start(t, 10.0 * t)
    (5, 5, 0)
    >>> last_turn_start(t, np.where(t == 9, np.nan, 100.0 * t))   # the last finite sample counts
    4
    """
    m = np.asarray(motion_deg, dtype=np.float64)
    ok = np.flatnonzero(np.isfinite(m))
    if ok.size == 0:
        return 0
    end = m[ok[-1]]
    back = ok[np.abs(end - m[ok]) >= 360.0]
    return int(back[-1]) if back.size else 0


def rise_rate(time_s, values) -> float:
    """Least-squares slope of ``values`` against ``time_s`` over their finite samples (per s); NaN
    with fewer than three.

    >>> round(rise_rate([0.0, 10.0, 20.0, 30.0], [1.0, 1.02, 1.04, 1.06]), 9), rise_rate([0.0, 1.0], [0.0, 1.0])
    (0.002, nan)
    """
    t, v = np.asarray(time_s, dtype=np.float64), np.asarray(values, dtype=np.float64)
    ok = np.isfinite(t) & np.isfinite(v)
    return float(np.polyfit(t[ok], v[ok], 1)[0]) if ok.sum() >= 3 else math.nan


def screw_of_run(run: RunDir, time_s, motion_deg, apex_cm, crest_angle_deg, crest_cm, theta_c_deg: float) -> dict:
    """The crest's screw law read on one run (:data:`SCREW_COLUMNS`, plus ``intercept_cm`` and
    ``reason``) from its settled stretch: ``time_s``, the river's own motion ``motion_deg`` and the
    time series' ``apex_cm``, and its last crest profile in the river's frame.

    h' is the rise rate of the pile's top (the time series' apex height, a sample every 0.2 s) over
    the river's last turn (:func:`last_turn_start`); with the crater's shape steady in the river's
    frame the top and the centre rise alike, and the centre's own height is known only at the
    snapshots (every 5 s), so its rise is written beside it as a cross-check. omega is a turn over
    the turn's time (:func:`turn_rate_rad_s`; its magnitude: theta grows behind the river either
    way it turns), so that -h'/omega is the top's rise over the turn per radian; the least-squares
    slope of the motion over the turn is written beside it (``omega_fit_rad_s``), not used.
    """
    t, m = np.asarray(time_s, dtype=np.float64), np.asarray(motion_deg, dtype=np.float64)
    start = last_turn_start(t, m)
    ok = np.isfinite(m)
    ok[:start] = False
    fit = river.crest_screw_fit(crest_angle_deg, crest_cm, theta_c_deg)
    out = {"last_turn_s": float(t[ok][-1] - t[start]) if ok.any() else math.nan,
           "top_rise_cm_s": rise_rate(t[start:], np.asarray(apex_cm, dtype=np.float64)[start:]),
           "centre_rise_cm_s": centre_rise_cm_s(run, float(t[start])),
           "omega_end_rad_s": turn_rate_rad_s(t, m, start),
           "omega_fit_rad_s": abs(rise_rate(t[ok], np.radians(m[ok]))),
           "screw_slope_cm_rad": fit["slope_cm_rad"], "screw_slope_err_cm_rad": fit["slope_err_cm_rad"],
           "screw_r2": fit["r2"], "screw_points": fit["points"], "crest_share_above_centre": fit["share_above_centre"],
           "crest_mean_cm": fit["mean_cm"], "intercept_cm": fit["intercept_cm"], "reason": fit["reason"]}
    omega = out["omega_end_rad_s"]
    out["screw_law_cm_rad"] = -out["top_rise_cm_s"] / omega if omega > 0 else math.nan
    law = out["screw_law_cm_rad"]
    out["screw_ratio"] = out["screw_slope_cm_rad"] / law if math.isfinite(law) and law != 0 else math.nan
    if not out["reason"] and not math.isfinite(law):
        out["reason"] = "no rise rate or angular velocity over the last turn"
    return out


def turn_rate_rad_s(time_s, motion_deg, start: int) -> float:
    """The river's angular velocity over its last turn (rad/s, its magnitude), from ``start``
    (:func:`last_turn_start`) to the last finite sample of ``motion_deg``: a whole turn, 2 pi
    radians, over the time since the river was last a turn behind where it ended (the screw law's
    omega: the crest at theta behind the river was frozen theta / omega before the end, and the
    sector's far end, 360 deg, one such turn before); the net motion over the time where it made
    less than one turn; NaN with no time between.

    Not a least-squares slope of the motion: the rivers of the 300-s piles step back and forth by
    100-200 degrees within a turn, and on one pile (F = 1, seed 2) the fitted slope over its last
    turn, 74 s long, is 0.004 rad/s where the turn gives 0.085 rad/s.

    >>> t = np.arange(5.0)
    >>> bool(np.isclose(turn_rate_rad_s(t, [0.0, 200.0, 100.0, 300.0, 400.0], 0), 2 * np.pi / 4))
    True
    >>> bool(np.isclose(turn_rate_rad_s(t, [0.0, 20.0, 40.0, 60.0, 80.0], 0), np.radians(20.0)))
    True
    """
    t, m = np.asarray(time_s, dtype=np.float64), np.asarray(motion_deg, dtype=np.float64)
    ok = np.flatnonzero(np.isfinite(t) & np.isfinite(m))
    ok = ok[ok >= start]
    if ok.size < 2 or t[ok[-1]] <= t[ok[0]]:
        return math.nan
    turned = abs(m[ok[-1]] - m[ok[0]])
    return math.radians(360.0 if turned >= 360.0 else turned) / (t[ok[-1]] - t[ok[0]])


def centre_rise_cm_s(run: RunDir, from_s: float) -> float:
    """Rise rate of the static surface at the impact centre over the snapshots from ``from_s`` on
    (cm/s; NaN with fewer than three)."""
    scene = run.scene()
    times, heights = [], []
    for path in run.snapshots():
        snap = read_npz(path)
        if float(snap["time_s"]) < from_s:
            continue
        static = snap["static_cm"].astype(float)
        c = impact_centre(scene, static.shape, float(snap["dx_cm"]))
        times.append(float(snap["time_s"]))
        heights.append(float(river.bilinear(static, np.array(c[0]), np.array(c[1]))))
    return rise_rate(times, heights)


def plot(rows: list[dict], out: Path) -> None:
    """``omega_vs_radius.png`` and ``omega_vs_time.png``: measured windows, fits and the paper's laws."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    for key, xlabel, name, slope in (("r", "foot radius r (cm)", "omega_vs_radius.png", -2.0),
                                     ("t", "time t (s)", "omega_vs_time.png", -2.0 / 3.0)):
        fig, ax = plt.subplots(figsize=(5, 4))
        for row in rows:
            w = row.get("_windows")
            if not w or not w["omega"]:
                continue
            x, om = np.array(w[key]), np.array(w["omega"])
            line, = ax.loglog(x, om, "o", ms=4, label=f"F={row['flux_cm3_s']:g}, seed {row['seed']}")
            ax.loglog(x, np.array(w["law"]), "-", color=line.get_color(), lw=0.8, alpha=0.6)
            ax.loglog(x, om[0] * (x / x[0]) ** slope, ":", color="k", lw=0.8)
        ax.set_xlabel(xlabel)
        ax.set_ylabel("omega (rad/s)")
        ax.set_title(f"dots: measured; thin: 2F/(r^2 dr tan Phi0); dotted: slope {slope:g}", fontsize=8)
        ax.legend(fontsize=6)
        fig.tight_layout()
        fig.savefig(Path(out) / name, dpi=100)
        plt.close(fig)


def table_size_cm(flux_cm3_s: float, duration_s: float) -> float:
    """A table wide enough for the pile poured at ``flux_cm3_s`` for ``duration_s``, never under 14 cm.

    The foot radius follows the cone's volume, r = 5.05 cm (F t / 100 cm^3)^(1/3) as measured on the
    model; the table leaves 10 % of r and 1 cm of floor beyond the foot.

    >>> table_size_cm(0.5, 200.0), round(table_size_cm(1.0, 400.0), 1)
    (14.0, 19.6)
    """
    radius = 5.05 * (flux_cm3_s * duration_s / 100.0) ** (1.0 / 3.0)
    return max(14.0, round(2.0 * (1.1 * radius + 1.0), 1))


def plot_profiles(rows: list[dict], out: Path, rest_deg: float | None = None, stop_deg: float | None = None) -> None:
    """``slope_vs_azimuth.png`` (the paper's Fig. 3) and ``crater.png``, in each river's frame.

    The flank slope (0.3 R to 0.8 R) and the crater's crest height above the centre against
    the angle behind the river at the end of each run with a river; Phi0 and Phi1 dashed:
    ``rest_deg`` and ``stop_deg`` where given, else those of the runs' own scenes
    (:func:`scene_angles`).
    """
    if rest_deg is None or stop_deg is None:
        rests, stops = scene_angles(rows)
    else:
        rests, stops = [rest_deg], [stop_deg]
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    for key, angle_key, ylabel, name in (("slope_deg", "angle_deg", "flank slope (deg)", "slope_vs_azimuth.png"),
                                         ("crest_cm", "crest_angle_deg", "crest above the centre (cm)", "crater.png")):
        fig, ax = plt.subplots(figsize=(5.5, 3.6))
        for row in rows:
            prof = row.get("_profiles")
            if prof:
                line, = ax.plot(prof[angle_key], prof[key], lw=1,
                                label=f"F={row['flux_cm3_s']:g}, seed {row['seed']}, {row['boundary']}")
                screw = prof.get("screw") or {}
                if key == "crest_cm" and math.isfinite(screw.get("screw_slope_cm_rad", math.nan)):
                    theta = np.linspace(prof["theta_c_deg"], 360.0, 20)
                    ax.plot(theta, screw["intercept_cm"] + screw["screw_slope_cm_rad"] * np.radians(theta), ":",
                            color=line.get_color(), lw=1.2)
        if key == "slope_deg":
            for values, text in ((rests, "Phi0"), (stops, "Phi1")):
                for value in values:
                    ax.axhline(value, color="k", ls="--", lw=0.8)
                    ax.text(362, value, text, fontsize=7, va="center")
        else:
            ax.set_title("dotted: the crest's least-squares line over theta_c < theta < 360 deg (K6)", fontsize=8)
        ax.set_xlim(0, 360)
        ax.set_xlabel("angle behind the river (deg)")
        ax.set_ylabel(ylabel)
        ax.legend(fontsize=6)
        fig.tight_layout()
        fig.savefig(Path(out) / name, dpi=100)
        plt.close(fig)


def scene_angles(rows: list[dict]) -> tuple[list[float], list[float]]:
    """The distinct Phi0 and Phi1 (deg) of the runs behind ``rows`` (from their own scene.toml).

    >>> scene_angles([{"_angles": (36.5, 33.0)}, {"_angles": (36.5, 33.0)}, {}])
    ([36.5], [33.0])
    """
    angles = [row["_angles"] for row in rows if "_angles" in row]
    return sorted({a[0] for a in angles}), sorted({a[1] for a in angles})


def run_kinematics(out: Path, fluxes=(0.25, 0.5, 1.0), seeds=(1, 2), duration_s: float = 200.0,
                   workers: int | None = None, progress: bool = True) -> list[dict]:
    """Run the piles through the sweep runner, measure each, write ``kinematics.csv`` and the plots."""
    from ca_river.running.sweep import Sweep, run_sweep

    out = Path(out)
    base = {"run.duration_s": duration_s, "lattice.size_cm": table_size_cm(max(fluxes), duration_s),
            "run.snapshot_every_s": 5.0}
    sweep = Sweep("bcii", base, {"source.flux_cm3_s": list(fluxes), "run.seed": list(seeds)})
    results = run_sweep(sweep, out / "bcii", workers=workers, resume=(out / "bcii" / "results.csv").exists(),
                        progress=progress)
    bci = Sweep("bci", {**base, "boundary.radius_cm": 5.0, "lattice.size_cm": 10.4}, {"run.seed": [seeds[0]]})
    results += run_sweep(bci, out / "bci", workers=workers, resume=(out / "bci" / "results.csv").exists(),
                         progress=progress)
    rows = [measure_run(Path(r["run_dir"])) for r in results if r["status"] == "complete"]
    write_csv(out / "kinematics.csv", COLUMNS, rows)
    plot(rows, out)
    plot_profiles(rows, out)
    turning = [r for r in rows if r["direction"] != 0]
    if turning:   # the GIF of the run that turned most after its river settled
        from ca_river.running.render import render_run

        best = max(turning, key=lambda r: r["turns_after_onset"])
        gif = render_run(Path(best["run_dir"]))
        (out / "river.gif").write_bytes(gif.read_bytes())
    (out / "windows.json").write_text(json.dumps([r.get("_windows") for r in rows]))
    (out / "profiles.json").write_text(json.dumps([r.get("_profiles") for r in rows]))
    return rows
