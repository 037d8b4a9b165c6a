"""A grown pile's regime against its radius: labels, quiet share, stop-up fronts, rolling flank, turns.

For each run folder (a pile grown with ``observe.river`` on), binned by the foot radius
(``radius_cm`` of ``timeseries.csv``) in bins ``--bin-cm`` wide:

- the regime shares of the classifier (``observe.regimes.label_history``: the run's own
  ``regime`` column, recomputed from the samples), after the first window, and the share
  that the quiet-share criterion alone (no stop-up fronts) calls intermittent;
- the quiet share (samples whose foot annulus holds no more than 1e-4 cm^3 of rolling
  grains: the foot not fed) and the quiet spells that start in the bin (runs of such
  samples: how many, median and longest duration) and how far the river's azimuth moved over
  them (the first fed sample after a spell against the last before it, median);
- the stop-up fronts that start in the bin (``observe.stopup``), their median speed and the
  longest climb as a share of the foot radius where it began;
- the share of samples in which the river's fed flowing layer (``front_radius_cm``) ends more
  than ``SHORT_CM`` short of the foot radius, and the share with no fed layer at all (NaN);
- the median river share and the direction consistency (the continuous/unstable criteria);
- the river's net turns in the bin (the tracker's unwrapped azimuth), its median omega and
  the median of |omega| over the mass balance 2F / (r^2 delta_r tan Phi0) (targets K7, with
  delta_r the scene's ``material.runout_cm``);
- from the snapshots in the bin (``experiments/pile_rolling.py``): the share of the flank
  rolling within 45 degrees of the river and away from it, and the outlets (median, max).

Then, for the whole run: r1, r2, r3 read from the regime shares over a sliding radius window
(:func:`share_radii`, the definitions below), those of ``observe.regimes.transition_radii``
beside them (``old r1/r2/r3``: r2 there is the first intermittent sample after r1, so a single
stop-up front sets it), the continuous window between r1 and r2 (P2, P5), and the exponent of
|omega| against r over the bins after the onset in which the river is continuous in at least
half the samples. ``--figure PNG`` draws the regime shares, the quiet share and the rolling
flank away from the river against r, one panel per run; ``--flux-figure PNG`` draws every run
as one row of its regime against r, ordered by flux, with r1, r2, r3 marked (the paper's
Fig. 1 axes); ``--csv`` writes one line per run (r1, r2, r3, the window, the intermittent
share per 1-cm bin, fronts, turns, the run command).

The transition radii (:func:`share_radii`; the paper's P1-P4, the labels of
``observe.regimes.label_history`` after its first window). The shares of each label are
taken over the samples whose foot radius lies within ``window_cm`` (0.5 cm) of a centre c,
the centres ``STEP_CM`` apart and their windows inside the history:

- **r1** (P1 -> P2, one stable continuous river): the first centre from which the continuous
  share stays at least ``CONTINUOUS_MIN`` (0.5, the majority) for ``R1_HOLD_CM`` (0.5 cm);
- **r2** (P2 -> P3, intermittent episodes take a share): the first centre from r1 on (from the
  river's first continuous sample where there is no r1, from the start where there is none of
  those either: a direct transition) whose window is intermittent in at least
  ``INTERMITTENT_MIN`` (0.25) of its samples, and the samples from its window's start to
  ``R2_HOLD_CM`` (1 cm) past it, or to the end of the history if that comes first, are too
  (samples before r1, or the onset, left out of both);
  so one front, which labels one classifier window (10 s) intermittent, sets r2 only where
  10 s is a quarter of the time the pile takes to grow 1.25 cm;
- **r3** (P3 -> P4, intermittent only): the first centre from r2 on from which the continuous
  share stays at most ``CONTINUOUS_GONE`` (0.05), and the intermittent share at least
  ``INTERMITTENT_MIN``, at every centre to the end of the history,
  with at least ``window_cm`` of centres after it; NaN (censored) when the run ends sooner;
- the **continuous window** is [r1, r2) (to the end of the history when there is no r2):
  its width and its continuous share; width 0 where there is no r1.

The radii are in the pile's radius, not its time, so at a higher flux the same window spans a
shorter time: one front weighs more (at F = 2 cm^3/s and r = 8 cm the pile grows 0.5 cm in
about 35 s against 140 s at F = 0.5).

Example::

    python experiments/pile_by_radius.py /work/runs-pile6/lead_seed3 --figure regime_vs_r.png
"""

from __future__ import annotations

import argparse
import importlib.util
import math
from pathlib import Path

import numpy as np

from ca_river.observe import regimes
from ca_river.observe.regimes import STEP_CM, WINDOW_CM, regime_profile, share_radii
from ca_river.observe.observables import footprint_radius_cm
from ca_river.observe.river import river_motion_deg, turns_after_onset
from ca_river.running.rundir import RunDir

_ROLLING_PATH = Path(__file__).resolve().parent / "pile_rolling.py"
_SPEC = importlib.util.spec_from_file_location("pile_rolling", _ROLLING_PATH)
pile_rolling = importlib.util.module_from_spec(_SPEC)
_SPEC.loader.exec_module(pile_rolling)
_TURNS_SPEC = importlib.util.spec_from_file_location("river_turns", _ROLLING_PATH.parent / "river_turns.py")
river_turns = importlib.util.module_from_spec(_TURNS_SPEC)
_TURNS_SPEC.loader.exec_module(river_turns)

FLOW_THRESHOLD_CM3 = 1e-4        # the classifier's "flowing" foot (observe.regimes.classify)
SHORT_CM = 0.5                   # a river that ends this far above the foot has stopped short (5 cells)
CSV_BINS_CM = (2, 9)             # the 1-cm bins of the csv's intermittent shares: 2-3 ... 8-9 cm


def front_events(time_s, front_radius, speeds, foot_radius, dx_cm: float) -> list[dict]:
    """One row per stop-up front: where it started, its last speed and its climb's share of the foot.

    A front is a run of samples with a positive speed; its climb began at the last sample
    before it at which the front radius had not fallen by a cell (as in
    ``observe.stopup.front_speed_cm_s``).

    Examples
    --------
    >>> t = np.arange(6.0)
    >>> r = np.array([6.0, 6.0, 5.0, 4.0, 3.0, 3.0])
    >>> speed = np.array([0, 0, 0, 1.0, 1.0, 0])
    >>> front_events(t, r, speed, np.full(6, 6.0), 0.1)
    [{'index': 3, 'start_radius_cm': 6.0, 'speed_cm_s': 1.0, 'climb_share': 0.5}]
    """
    t, r = np.asarray(time_s, float), np.asarray(front_radius, float)
    v, foot = np.nan_to_num(np.asarray(speeds, float)), np.asarray(foot_radius, float)
    on = v > 0
    events = []
    for k in np.nonzero(on & ~np.r_[False, on[:-1]])[0]:
        last = k
        while last + 1 < t.size and on[last + 1]:
            last += 1
        start = k
        while start > 0 and r[start - 1] - r[start] >= dx_cm * (1 - 1e-9):
            start -= 1
        climb = r[start] - r[last]
        events.append({"index": int(k), "start_radius_cm": float(foot[start]), "speed_cm_s": float(v[last]),
                       "climb_share": float(climb / foot[start]) if foot[start] > 0 else math.nan})
    return events


def quiet_spells(time_s, flowing) -> list[tuple[int, float]]:
    """(first sample, duration in s) of each run of samples whose foot is not fed.

    A spell lasts from its first quiet sample to the next fed one (one sampling interval
    for a single quiet sample).

    Examples
    --------
    >>> quiet_spells(np.arange(8) * 0.2, np.array([1, 0, 0, 1, 1, 0, 1, 1], bool))
    [(1, 0.4), (5, 0.2)]
    """
    t, quiet = np.asarray(time_s, float), ~np.asarray(flowing, bool)
    dt = float(np.median(np.diff(t))) if t.size > 1 else 0.0
    spells = []
    for k in np.nonzero(quiet & ~np.r_[False, quiet[:-1]])[0]:
        end = k
        while end + 1 < t.size and quiet[end + 1]:
            end += 1
        spells.append((int(k), round(float(t[end] - t[k]) + dt, 9)))
    return spells


def net_turns(azimuth_deg) -> float:
    """Turns between the first and the last finite (unwrapped) azimuth.

    Examples
    --------
    >>> net_turns([np.nan, 10.0, 200.0, 730.0])
    2.0
    """
    a = np.asarray(azimuth_deg, float)
    a = a[np.isfinite(a)]
    return float(a[-1] - a[0]) / 360.0 if a.size > 1 else 0.0


def series_rows(ts: dict, labels: list[str], speeds: np.ndarray, edges, settled, dx_cm: float,
                omega_law=None, quiet_labels=None) -> list[dict]:
    """Per radius bin, the time-series measures (regime shares, quiet share, fronts, turns).

    ``omega_law`` (optional): a function of r giving the mass balance's omega; each bin then
    has ``omega_ratio``, the median of |omega| / law over its samples. ``quiet_labels``
    (optional): the labels without the stop-up criterion; each bin then has
    ``intermittent_quiet``, the share that the quiet share alone calls intermittent.
    """
    t, r = np.asarray(ts["time_s"], float), np.asarray(ts["radius_cm"], float)
    lab = np.asarray(labels)
    flowing = np.nan_to_num(np.asarray(ts["foot_flux_cm3"], float)) > FLOW_THRESHOLD_CM3
    az, omega = np.asarray(ts["river_azimuth_deg"], float), np.asarray(ts["omega_rad_s"], float)
    motion = river_motion_deg(t, az)   # the river's own turning: switches to another stream left out
    share = np.asarray(ts["river_share"], float)
    events = front_events(t, ts["front_radius_cm"], speeds, r, dx_cm)
    spells = quiet_spells(t, flowing)
    dt = float(np.median(np.diff(t)))
    front = np.asarray(ts["front_radius_cm"], float)
    with np.errstate(invalid="ignore"):
        short = r - front > SHORT_CM
    rows = []
    for lo, hi in zip(edges[:-1], edges[1:]):
        sel = (r >= lo) & (r < hi) & settled
        if not sel.any():
            continue
        ev = [e for e in events if lo <= r[e["index"]] < hi]
        quiet_s = [d for k, d in spells if lo <= r[k] < hi and settled[k]]
        # where the river comes back after a spell, against where it was before it (unwrapped azimuth)
        shift = [abs(az[min(k + int(round(d / dt)), t.size - 1)] - az[k - 1]) for k, d in spells
                 if lo <= r[k] < hi and settled[k] and k > 0]
        row = {"r_lo": lo, "r_hi": hi, "t0": float(t[sel][0]), "t1": float(t[sel][-1]), "samples": int(sel.sum()),
               "quiet": float(1.0 - flowing[sel].mean()), "fronts": len(ev),
               "spells": len(quiet_s), "spell_median": float(np.median(quiet_s)) if quiet_s else math.nan,
               "spell_max": max(quiet_s, default=math.nan),
               "resume_shift_deg": float(np.nanmedian(shift)) if np.isfinite(shift).any() else math.nan,
               "short": float(short[sel].mean()), "unfed": float(np.isnan(front[sel]).mean()),
               "front_speed": float(np.median([e["speed_cm_s"] for e in ev])) if ev else math.nan,
               "front_climb_max": max((e["climb_share"] for e in ev), default=math.nan),
               "river_share": float(np.nanmedian(share[sel])) if np.isfinite(share[sel]).any() else math.nan,
               "consistency": pile_rolling.direction_consistency(motion[sel]),
               "turns": net_turns(motion[sel]),
               "omega": float(np.nanmedian(omega[sel])) if np.isfinite(omega[sel]).any() else math.nan,
               "omega_ratio": (float(np.nanmedian(np.abs(omega[sel]) / omega_law(r[sel])))
                               if omega_law is not None and np.isfinite(omega[sel]).any() else math.nan)}
        for name in regimes.LABELS:
            row[name] = float((lab[sel] == name).mean())
        row["intermittent_quiet"] = (float((np.asarray(quiet_labels)[sel] == "intermittent").mean())
                                     if quiet_labels is not None else math.nan)
        rows.append(row)
    return rows


def add_snapshot_measures(run: str, rows: list[dict], ts: dict, thick_cm: float) -> None:
    """Add the rolling shares and outlets of the snapshots whose time falls in each bin's time span."""
    t, az = np.asarray(ts["time_s"], float), np.asarray(ts["river_azimuth_deg"], float)
    opts = argparse.Namespace(min_cm=0.002, half_width=45.0, inner_cm=1.0, outlet_share=0.2)
    snaps = []
    for path in RunDir(run).snapshots():
        t_snap = float(np.load(path)["time_s"])
        snaps.append((t_snap, path))
    for row in rows:
        inside = [pile_rolling.snapshot_row(p, az[np.argmin(np.abs(t - ts_))], thick_cm, opts)
                  for ts_, p in snaps if row["t0"] <= ts_ <= row["t1"]]
        row["snapshots"] = len(inside)
        for key in ("roll_river", "roll_away"):
            row[key] = float(np.mean([s[key] for s in inside])) if inside else math.nan
        outlets = [s["outlets"] for s in inside]
        row["outlets"] = f"{np.median(outlets):.0f}, {max(outlets)}" if outlets else "-"


def omega_exponent(rows: list[dict], onset_r: float) -> float:
    """Slope of log|median omega| against log(bin middle) over continuous bins after the onset."""
    pick = [(0.5 * (w["r_lo"] + w["r_hi"]), abs(w["omega"])) for w in rows
            if w["r_lo"] >= math.floor(onset_r) and w["continuous"] >= 0.5 and np.isfinite(w["omega"])
            and w["omega"] != 0]
    if len(pick) < 2:
        return math.nan
    x, y = np.log([p[0] for p in pick]), np.log([p[1] for p in pick])
    return float(np.polyfit(x, y, 1)[0])


def measure(run: str, bin_cm: float) -> tuple[list[dict], dict]:
    """The per-bin rows and the run's totals."""
    rd = RunDir(run)
    scene, ts = rd.scene(), rd.timeseries()
    labels, speeds = regimes.label_history(ts, scene)
    t, r = np.asarray(ts["time_s"], float), np.asarray(ts["radius_cm"], float)
    window = scene["observe"]["river_window_s"] / 2
    settled = regimes.settled_samples(t, labels, window)
    edges = np.arange(0.0, math.ceil(float(np.nanmax(r)) / bin_cm) * bin_cm + bin_cm, bin_cm)
    flux, tan_phi0 = scene["source"]["flux_cm3_s"], math.tan(math.radians(scene["material"]["rest_angle_deg"]))
    runout = scene["material"]["runout_cm"]
    law = lambda radius: 2 * flux / (radius ** 2 * runout * tan_phi0)       # K7 with delta_r = the run-out
    quiet_labels = regimes.classify(t, ts["foot_flux_cm3"], ts["river_azimuth_deg"], ts["river_share"],
                                    stopup_cm_s=None, window_s=window)      # the quiet-share criterion alone
    rows = series_rows(ts, labels, speeds, edges, settled, scene["lattice"]["dx_cm"], omega_law=law,
                       quiet_labels=quiet_labels)
    add_snapshot_measures(run, rows, ts, scene["rules"]["thick_cm"])
    radii = share_radii(r, labels, settled)
    old = regimes.transition_radii(t, r, labels, window_s=window)
    radii.update({f"old_{key}": val for key, val in old.items()})
    onset = np.nonzero(np.asarray(labels) == "continuous")[0]
    onset_r = float(r[onset[0]]) if onset.size else math.nan
    events = front_events(t, ts["front_radius_cm"], speeds, r, scene["lattice"]["dx_cm"])
    flowing = np.nan_to_num(np.asarray(ts["foot_flux_cm3"], float)) > FLOW_THRESHOLD_CM3
    totals = {**radii, "onset_r": onset_r, "final_r": float(r[-1]), "t_end": float(t[-1]),
              "fronts": len(events), "quiet": float(1 - flowing[settled].mean()),
              "omega_exponent": omega_exponent(rows, onset_r) if np.isfinite(onset_r) else math.nan}
    for name in regimes.LABELS:
        totals[name] = float(np.mean(np.asarray(labels)[settled] == name))
    totals["profile"] = regime_profile(r, labels, settled)
    lab = np.asarray(labels)
    totals["intermittent_by_cm"] = {lo: float(np.mean(lab[sel] == "intermittent"))
                                    for lo in range(CSV_BINS_CM[0], CSV_BINS_CM[1])
                                    if (sel := settled & (r >= lo) & (r < lo + 1)).any()}
    totals.update(turns_of(t, r, ts["river_azimuth_deg"], labels))
    totals.update(flux=flux, seed=scene["run"]["seed"], command=run_command(scene),
                  poured_cm3=flux * min(scene["run"]["duration_s"], scene["source"]["pour_s"]))
    return rows, totals


def turns_of(time_s, radius_cm, azimuth_deg, labels) -> dict:
    """Net turns after the river's onset and the longest one-way stretch after it
    (``experiments/river_turns.py``'s reading)."""
    river = turns_after_onset(time_s, radius_cm, azimuth_deg, labels)
    if river["onset_index"] is None:
        return {"turns_after_onset": 0.0, "turns_one_way": 0.0}
    k = river["onset_index"]
    one_way = river_turns.longest_one_way(np.asarray(time_s, float)[k:], np.asarray(azimuth_deg, float)[k:])
    return {"turns_after_onset": river["signed_turns_after_onset"], "turns_one_way": one_way}


def run_command(scene: dict) -> str:
    """The command that grows the pile, rebuilt from its resolved scene: its seed, and a ``--set`` for
    every key where it differs from the built-in ``river`` scene (so a rule switched on is in it)."""
    from ca_river.model.scene import load_scene

    river = load_scene("river")[0]
    exact = lambda val: f"{val:g}" if float(val).is_integer() else repr(float(val))      # 333.3333333333333 s
    shown = lambda val: str(val).lower() if isinstance(val, bool) else (                 # noqa: E731
        exact(val) if isinstance(val, (int, float)) else str(val))
    sets = " ".join([f"--set run.seed={scene['run']['seed']}"] +       # the seed always, for the reader
                    [f"--set {section}.{key}={shown(val)}"
                     for section, keys in scene.items() if isinstance(keys, dict)
                     for key, val in keys.items() if (section, key) != ("run", "seed")
                     and river.get(section, {}).get(key) != val])
    return f"python -m ca_river.cli run river --threads 1 --quiet --out RUN {sets}"


def topography_from(run: str, t0: float) -> dict:
    """``observe.topography.measure`` over the snapshots from ``t0`` on: how many have an outer
    ring and deltas, and the medians of what they measure."""
    from ca_river.experiments.phase_diagram import impact_centre
    from ca_river.observe import topography

    rd = RunDir(run)
    scene, rows = rd.scene(), []
    for path in rd.snapshots():
        snap = np.load(path)
        if float(snap["time_s"]) < t0:
            continue
        static, dx = snap["static_cm"].astype(float), float(snap["dx_cm"])
        rows.append(topography.measure(static, dx, impact_centre(scene, static.shape, dx)))
    with_delta = [m for m in rows if m["deltas"] > 0]
    med = lambda key, among: float(np.nanmedian([m[key] for m in among])) if among else math.nan
    return {"snapshots": len(rows), "with_ring": sum(m["ring_width_cm"] > 0 for m in rows),
            "ring_max_cm": max((m["ring_width_cm"] for m in rows), default=math.nan),
            "with_deltas": len(with_delta), "delta_base_cm": med("delta_base_cm", with_delta),
            "delta_slope_deg": med("delta_slope_deg", with_delta), "delta_l_cm": med("delta_l_cm", with_delta),
            "delta_l_predicted_cm": med("delta_l_predicted_cm", with_delta),
            "outer_valley_deg": med("outer_valley_slope_deg", rows), "outer_crest_deg": med("outer_crest_slope_deg", rows)}


COLUMNS = ("r (cm)", "t (s)", "cont.", "unst.", "interm.", "interm. by quiet share alone", "quiet", "quiet spells: n, median, max (s)", "river moved over a spell (deg, median)", "river short / unfed", "fronts", "front v (cm/s)",
           "longest climb / r", "river share", "consistency", "turns", "omega (rad/s)", "omega / mass balance",
           "rolling: river / away", "outlets")


def table_line(w: dict) -> str:
    """One markdown row of a bin."""
    cells = [f"{w['r_lo']:g}–{w['r_hi']:g}", f"{w['t0']:.0f}–{w['t1']:.0f}", f"{w['continuous']:.2f}",
             f"{w['unstable']:.2f}", f"{w['intermittent']:.2f}", f"{w['intermittent_quiet']:.2f}", f"{w['quiet']:.2f}",
             (f"{w['spells']}, {w['spell_median']:.1f}, {w['spell_max']:.1f}" if w["spells"] else "0"),
             f"{w['resume_shift_deg']:.0f}" if np.isfinite(w["resume_shift_deg"]) else "–",
             f"{w['short']:.2f} / {w['unfed']:.2f}", str(w["fronts"]),
             f"{w['front_speed']:.2f}" if np.isfinite(w["front_speed"]) else "–",
             f"{w['front_climb_max']:.2f}" if np.isfinite(w["front_climb_max"]) else "–",
             f"{w['river_share']:.2f}", f"{w['consistency']:.2f}", f"{w['turns']:+.2f}", f"{w['omega']:+.4f}",
             f"{w['omega_ratio']:.2f}",
             f"{w['roll_river']:.2f} / {w['roll_away']:.2f}", w["outlets"]]
    return "| " + " | ".join(cells) + " |"


def draw_top_view(ax, snapshot_path: Path) -> None:
    """The last snapshot from above: the shaded pile and its rolling layer (thicker than 20 um)."""
    from matplotlib.colors import PowerNorm
    from ca_river.running.render import hillshade

    snap = np.load(snapshot_path)
    static, mobile, dx = snap["static_cm"].astype(float), snap["mobile_cm"].astype(float), float(snap["dx_cm"])
    n_i, n_j = static.shape
    extent = [-(n_j * dx) / 2, (n_j * dx) / 2, -(n_i * dx) / 2, (n_i * dx) / 2]
    ax.imshow(hillshade(static + mobile, dx).T, cmap="gray", origin="lower", extent=extent, vmin=0, vmax=1)
    ax.imshow(np.ma.masked_less_equal(mobile, 0.002).T, cmap="autumn_r", origin="lower", extent=extent,
              alpha=0.85, norm=PowerNorm(0.5, vmin=0.0, vmax=max(float(mobile.max()), 1e-3)))
    reach = 1.15 * footprint_radius_cm(static, dx)
    ax.set_xlim(-reach, reach)
    ax.set_ylim(-reach, reach)
    ax.set_title(f"t = {float(snap['time_s']):.0f} s: rolling layer > 20 um (red-yellow)", fontsize=9)
    ax.set_xlabel("x (cm)")
    ax.set_ylabel("y (cm)")


def draw(results: list[tuple[str, list[dict], Path | None]], png: str) -> None:
    """Per run: regime shares (stacked bars), quiet share and the rolling flank away from the river
    against r; below, the last snapshot from above."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from ca_river.experiments.phase_diagram import COLOURS

    fig, axes = plt.subplots(2, len(results), figsize=(5.5 * len(results), 9.0), squeeze=False,
                             gridspec_kw={"height_ratios": [1, 1.4]})
    for k, (name, rows, last) in enumerate(results):
        ax = axes[0][k]
        mid = np.array([0.5 * (w["r_lo"] + w["r_hi"]) for w in rows])
        width = 0.9 * (rows[0]["r_hi"] - rows[0]["r_lo"])
        bottom = np.zeros(mid.size)
        for lab in ("continuous", "unstable", "intermittent"):
            v = np.array([w[lab] for w in rows])
            ax.bar(mid, v, width, bottom=bottom, color=COLOURS[lab], label=lab)
            bottom += v
        ax.plot(mid, [w["quiet"] for w in rows], "k^-", label="quiet share (foot not fed)")
        ax.plot(mid, [w["short"] for w in rows], "kv:", label=f"river ends > {SHORT_CM:g} cm short of foot")
        ax.plot(mid, [w["roll_away"] for w in rows], "ko--", mfc="white", label="flank rolling away from river")
        ax.set_xlabel("pile radius r (cm)")
        ax.set_ylabel("share")
        ax.set_ylim(0, 1.05)
        ax.set_title(name, fontsize=9)
        if last is not None:
            draw_top_view(axes[1][k], last)
        else:
            axes[1][k].axis("off")
    axes[0][0].legend(fontsize=7, loc="center left", framealpha=0.9)
    fig.tight_layout()
    fig.savefig(png, dpi=70)


CSV_FIELDS = ("flux_cm3_s", "seed", "poured_cm3", "final_r_cm", "onset_r_cm", "r1_cm", "r2_cm", "r3_cm", "window_cm",
              "window_continuous", "window_open", "longest_continuous_from_cm", "longest_continuous_cm",
              "continuous_max", "old_r1_cm", "old_r2_cm", "old_r3_cm") + tuple(
              f"intermittent_{lo}_{lo + 1}cm" for lo in range(*CSV_BINS_CM)) + (
              "quiet", "fronts", "turns_after_onset", "turns_one_way", "run", "command")


def _by_flux(item: tuple[str, dict]) -> tuple:
    """Sort key of a (run, totals) pair: flux, seed, poured volume."""
    return item[1]["flux"], item[1]["seed"], item[1]["poured_cm3"]


def write_csv(path: str, results: list[tuple[str, dict]]) -> None:
    """One line per run: its radii, continuous window, intermittent share per 1-cm bin, fronts, turns."""
    import csv

    fmt = lambda v: "" if isinstance(v, float) and math.isnan(v) else (f"{v:.3f}" if isinstance(v, float) else v)
    with open(path, "w", newline="") as fh:
        out = csv.writer(fh)
        out.writerow(CSV_FIELDS)
        for run, tot in sorted(results, key=_by_flux):
            bins = [tot["intermittent_by_cm"].get(lo, math.nan) for lo in range(*CSV_BINS_CM)]
            out.writerow([fmt(v) for v in (
                f"{tot['flux']:g}", tot["seed"], f"{tot['poured_cm3']:.0f}", tot["final_r"], tot["onset_r"],
                tot["r1"], tot["r2"], tot["r3"], tot["window_cm"], tot["window_continuous"], int(tot["window_open"]), tot["longest_continuous_from"],
                tot["longest_continuous_cm"], tot["continuous_max"], tot["old_r1"], tot["old_r2"], tot["old_r3"],
                *bins, tot["quiet"], tot["fronts"], tot["turns_after_onset"], tot["turns_one_way"], run,
                tot["command"])])


def draw_flux(results: list[tuple[str, dict]], png: str) -> None:
    """Every run as one row of its regime shares against r (stacked colours per 0.5-cm window
    centre), ordered by flux, with r1, r2, r3 marked: the paper's Fig. 1 axes from grown piles."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from ca_river.experiments.phase_diagram import COLOURS

    order = sorted(results, key=_by_flux)
    fig, ax = plt.subplots(figsize=(9.0, 0.55 * len(order) + 2.2))
    marks = {"r1": ("r1", "k", "o"), "r2": ("r2", "tab:red", "s"), "r3": ("r3", "darkred", "^")}
    for y, (_, tot) in enumerate(order):
        prof = tot["profile"]
        bottom = np.full(prof["centre"].size, y - 0.4)
        for lab in ("continuous", "unstable", "intermittent"):
            height = 0.8 * prof[lab]
            ax.bar(prof["centre"], height, STEP_CM, bottom=bottom, color=COLOURS[lab], linewidth=0,
                   label=lab if y == 0 else None)
            bottom = bottom + height
        for key, (name, colour, marker) in marks.items():
            if np.isfinite(tot[key]):
                ax.plot(tot[key], y, marker, color=colour, ms=8, mec="white", label=name if y == 0 else None)
        if np.isfinite(tot["old_r2"]):
            ax.plot(tot["old_r2"], y, "x", color="k", ms=6,
                    label="old r2 (transition_radii)" if y == 0 else None)
        if tot["window_cm"] > 0:
            ax.plot([tot["r1"], tot["r1"] + tot["window_cm"]], [y + 0.45] * 2, "-", color="tab:blue", lw=3,
                    label="continuous window [r1, r2)" if not ax.get_legend_handles_labels()[1].count(
                        "continuous window [r1, r2)") else None)
    ax.set_yticks(range(len(order)))
    ax.set_yticklabels([f"F = {tot['flux']:g}, seed {tot['seed']} ({tot['poured_cm3']:.0f} cm$^3$)"
                        for _, tot in order])
    ax.set_xlabel("pile radius r (cm)")
    ax.set_ylabel("flux F (cm$^3$/s), grown piles")
    ax.set_ylim(-0.6, len(order) - 0.3)
    ax.set_xlim(1.5, max(9.0, max(tot["final_r"] for _, tot in order) + 0.2))
    ax.set_title(f"regime shares over a {WINDOW_CM:g}-cm radius window (the labels of observe.regimes)",
                 fontsize=9)
    ax.legend(fontsize=7, loc="upper center", bbox_to_anchor=(0.5, -0.14), ncol=4, frameon=False)
    fig.tight_layout()
    fig.savefig(png, dpi=80)


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("runs", nargs="+", help="run folders (piles with observe.river on)")
    ap.add_argument("--bin-cm", type=float, default=1.0, help="radius bin width (cm)")
    ap.add_argument("--figure", help="write the regime-against-r figure to this PNG")
    ap.add_argument("--label", action="append", help="panel title per run (default: the folder)")
    ap.add_argument("--flux-figure", help="write every run as one row of its regime against r, ordered by flux, "
                    "with r1, r2, r3 marked, to this PNG")
    ap.add_argument("--csv", help="write one line per run (radii, window, intermittent share per 1-cm bin, fronts, "
                    "turns, command) to this CSV")
    ap.add_argument("--topography-from", type=float, help="also measure the topography of the snapshots from "
                    "this time (s) on (outer ring, deltas, valley and crest slopes)")
    args = ap.parse_args(argv)
    results, totals = [], []
    for k, run in enumerate(args.runs):
        rows, tot = measure(run, args.bin_cm)
        totals.append((run, tot))
        print(f"\n{run}: final r {tot['final_r']:.2f} cm at {tot['t_end']:.0f} s; onset r {tot['onset_r']:.2f}; "
              f"r1 {tot['r1']:.2f}, r2 {tot['r2']:.2f}, r3 {tot['r3']:.2f} (old r1/r2/r3 {tot['old_r1']:.2f} / "
              f"{tot['old_r2']:.2f} / {tot['old_r3']:.2f}); continuous window {tot['window_cm']:.2f} cm"
              f"{' (to the end)' if tot['window_open'] else ''}, continuous share {tot['window_continuous']:.2f}; "
              f"longest continuous-majority stretch {tot['longest_continuous_cm']:.2f} cm from "
              f"{tot['longest_continuous_from']:.2f}, largest continuous share of a window "
              f"{tot['continuous_max']:.2f}; turns after onset {tot['turns_after_onset']:+.2f}, "
              f"one way {tot['turns_one_way']:+.2f}; fronts {tot['fronts']}; "
              f"quiet {tot['quiet']:.3f}; shares cont/unst/interm {tot['continuous']:.2f} / {tot['unstable']:.2f} / "
              f"{tot['intermittent']:.2f}; |omega| ~ r^{tot['omega_exponent']:.2f} (continuous bins after onset)")
        print("| " + " | ".join(COLUMNS) + " |")
        print("|" + " --- |" * len(COLUMNS))
        for w in rows:
            print(table_line(w))
        if args.topography_from is not None:
            topo = topography_from(run, args.topography_from)
            print("topography from {:g} s: ".format(args.topography_from)
                  + ", ".join(f"{key} {val:.2f}" if isinstance(val, float) else f"{key} {val}"
                              for key, val in topo.items()))
        label = args.label[k] if args.label and k < len(args.label) else run
        snaps = RunDir(run).snapshots()
        results.append((label, rows, snaps[-1] if snaps else None))
    if args.figure:
        draw(results, args.figure)
    if args.flux_figure:
        draw_flux(totals, args.flux_figure)
    if args.csv:
        write_csv(args.csv, totals)


if __name__ == "__main__":
    main()
