"""``ca-river experiment segregation --pile``: the paper's segregation hypothesis on the open
pile (issue 18, the issue's second geometry).

Grows the built-in ``river`` scene (the model on the open table, F = 0.5 cm^3/s) with one
grain size and with two (``grains.two_sizes``, one pile per coarse share and seed), each
sampled every 0.2 s (stop-up fronts need it, docs/model.md "Stop-up fronts"), and writes:

- ``segregation_pile.csv``, one row per pile: r1, r2, r3 and the regime shares of the
  classifier (``observe.regimes``, recomputed from ``timeseries.csv``), the river's turns
  (``summary.json``'s reading, signed), and with two sizes the static surface's coarse share on the top and
  foot quarters of the pile (distance from the apex under a quarter of the foot radius, and
  over three quarters of it), early (the snapshots of the first third of the run) and late
  (the last third);
- ``segregation_pile_by_radius.csv``: the regime shares in bins of the foot radius;
- ``segregation_pile_profile.csv``: the coarse share against the distance from the apex over
  the foot radius, early and late;
- ``segregation_pile.png``: the regime shares against the radius and the share profiles.
"""

from __future__ import annotations

import math
import time
from pathlib import Path

import numpy as np

from ca_river.model.params import make_params
from ca_river.model.scene import load_scene
from ca_river.observe import regimes, river
from ca_river.observe.segregation import distance_cm
from ca_river.running.io import read_npz, write_csv
from ca_river.running.rundir import RunDir
from ca_river.running.runner import run_scene

PILE_COLUMNS = ["case", "coarse_share", "seed", "final_radius_cm", "r1_cm", "r2_cm", "r3_cm",
                "unstable_share", "continuous_share", "intermittent_share", "turns_after_onset", "net_turns",
                "share_top_early", "share_foot_early", "share_top_late", "share_foot_late",
                "surface_share_late", "wall_s", "run_dir"]
#: Width of the radius bins of the regime table (cm).
RADIUS_BIN_CM = 1.0
#: Width of the bins of the share profile, in units of the foot radius.
PROFILE_BIN = 0.05
#: The profile reaches past the foot radius (the thin skirt of the footprint's edge).
PROFILE_MAX = 1.2


def run_segregation_pile(out: Path, *, shares=(0.15, 0.3), duration_s: float = 1000.0, flux: float = 0.5,
                         size_cm: float = 22.0, seeds=(3,), snapshot_every_s: float = 5.0, threads: int = 1,
                         overrides=(), progress: bool = True) -> list[dict]:
    """Grow one single-size pile and one two-size pile per coarse share and seed; write the tables.

    Parameters
    ----------
    out : Path
        Output folder; each pile's run folder is ``out/pile_<case>_s<seed>``.
    shares : sequence of float
        Coarse shares of the poured sand (``grains.coarse_share``), one two-size pile each.
    duration_s, flux, size_cm : float
        Simulated time (s), volume flux F (cm^3/s) and the table's side (cm).
    seeds : sequence of int
        One pile per case and seed.
    snapshot_every_s : float
        Interval between snapshots (s): the share profiles are read from them.
    threads : int
        CPU threads of each run.
    overrides : sequence of str
        Further ``KEY=VALUE`` overrides of every pile.
    """
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    cases = [("single", None)] + [(f"coarse_{s:g}", float(s)) for s in shares]
    runs = []
    for (case, share), seed in ((c, s) for c in cases for s in seeds):
        name = f"pile_{case}_s{seed}"
        sets = [f"run.duration_s={duration_s}", f"source.flux_cm3_s={flux}", f"lattice.size_cm={size_cm}",
                f"run.seed={seed}", f"run.snapshot_every_s={snapshot_every_s}", "run.sample_every_s=0.2",
                "run.checkpoint_every_s=1e6", *overrides]
        if share is not None:
            sets += ["grains.two_sizes=true", f"grains.coarse_share={share}"]
        scene, _ = load_scene("river", sets)
        t0 = time.perf_counter()
        run_scene(scene, out / name, threads=threads, force=True, progress=progress)
        runs.append(dict(case=case, seed=seed, coarse_share=0.0 if share is None else share, run_dir=out / name,
                         wall_s=time.perf_counter() - t0))
    return tabulate_piles(out, runs)


def tabulate_piles(out: Path, runs: list[dict], until_s: float = math.inf) -> list[dict]:
    """Measure grown piles (:func:`measure_pile`) and write the experiment's tables and figure.

    Parameters
    ----------
    out : Path
        Folder of ``segregation_pile.csv``, ``segregation_pile_by_radius.csv``,
        ``segregation_pile_profile.csv`` and ``segregation_pile.png``.
    runs : list of dict
        One per pile: ``case``, ``coarse_share``, ``seed``, ``run_dir`` and optionally ``wall_s``
        (so piles grown by hand, e.g. with ``ca-river run river``, can be tabulated too).
    until_s : float
        Measure each pile only up to this time (s): piles grown for different times compared
        over the same radii.
    """
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    rows, bins, profiles = [], [], []
    for run in runs:
        row, run_bins, run_profile = measure_pile(Path(run["run_dir"]), until_s)
        tags = {k: run[k] for k in ("case", "coarse_share", "seed")}
        row.update(tags, wall_s=run.get("wall_s", row["wall_s"]), run_dir=str(run["run_dir"]))
        rows.append(row)
        bins += [{**tags, **b} for b in run_bins]
        profiles += [{**tags, **p} for p in run_profile]
    write_csv(out / "segregation_pile.csv", PILE_COLUMNS, [{k: _cell(r.get(k)) for k in PILE_COLUMNS} for r in rows])
    write_csv(out / "segregation_pile_by_radius.csv", ["case", "coarse_share", "seed", *BIN_COLUMNS], bins)
    write_csv(out / "segregation_pile_profile.csv", ["case", "coarse_share", "seed", *PROFILE_COLUMNS],
              [{k: _cell(v) for k, v in p.items()} for p in profiles])
    plot_segregation_pile(out / "segregation_pile.png", bins, profiles)
    return rows


def _cell(value):
    return "" if value is None or (isinstance(value, float) and not math.isfinite(value)) else value


def measure_pile(run_dir: Path, until_s: float = math.inf) -> tuple[dict, list[dict], list[dict]]:
    """The table's row of one grown pile, its regime shares by radius bin and its share profile.

    Works on any finished pile run folder (``observe.river`` on), read up to ``until_s``: the
    two-size columns are NaN and the profile empty for a single-size run. The turns are
    ``summary.json``'s reading (:func:`ca_river.observe.river.turns_after_onset`), signed, of
    the samples read.
    """
    rd = RunDir(run_dir)
    scene, summary = rd.scene(), rd.summary()
    series = rd.timeseries()
    ts = {k: v[series["time_s"] <= until_s] for k, v in series.items()}
    labels, _ = regimes.label_history(ts, scene)
    t, r = np.asarray(ts["time_s"], float), np.asarray(ts["radius_cm"], float)
    window = scene["observe"]["river_window_s"] / 2
    radii = regimes.pile_radii(t, r, labels, window)
    settled = regimes.settled_samples(t, labels, window)
    lab = np.asarray(labels)
    turns = river.turns_after_onset(t, r, ts["river_azimuth_deg"], labels)
    azimuth = river.river_motion_deg(t, ts["river_azimuth_deg"])   # switches to another stream left out
    azimuth = azimuth[np.isfinite(azimuth)]
    row = {"final_radius_cm": float(r[-1]), "r1_cm": radii["r1"], "r2_cm": radii["r2"], "r3_cm": radii["r3"],
           "turns_after_onset": turns["signed_turns_after_onset"],
           "net_turns": float(azimuth[-1] - azimuth[0]) / 360.0 if azimuth.size > 1 else 0.0,
           "wall_s": summary.get("wall_s")}
    for name in regimes.LABELS:
        row[f"{name}_share"] = float(np.mean(lab[settled] == name)) if settled.any() else math.nan
    run_bins = regimes_by_radius(r[settled], lab[settled], RADIUS_BIN_CM)
    if not scene["grains"]["two_sizes"]:
        return row, run_bins, []
    if "coarse_surface_share" in ts:
        late_samples = t >= t[-1] * 2 / 3
        row["surface_share_late"] = float(np.nanmean(np.asarray(ts["coarse_surface_share"], float)[late_samples]))
    run_profile, quarters = share_profiles(rd, scene, t, r, until_s)
    row.update(quarters)
    return row, run_bins, run_profile


BIN_COLUMNS = ["r_from_cm", "r_to_cm", "samples", *(f"{name}_share" for name in regimes.LABELS)]


def regimes_by_radius(radius_cm, labels, bin_cm: float) -> list[dict]:
    """The share of each regime label among the samples in each bin of the foot radius.

    Examples
    --------
    >>> rows = regimes_by_radius([0.5, 0.7, 1.2, 1.4], ["unstable", "continuous", "intermittent",
    ...                                                 "intermittent"], 1.0)
    >>> [(b["r_from_cm"], b["samples"], b["continuous_share"], b["intermittent_share"]) for b in rows]
    [(0.0, 2, 0.5, 0.0), (1.0, 2, 0.0, 1.0)]
    """
    r, lab = np.asarray(radius_cm, float), np.asarray(labels)
    rows = []
    if not r.size:
        return rows
    for k in range(int(math.floor(np.nanmax(r) / bin_cm)) + 1):
        sel = (r >= k * bin_cm) & (r < (k + 1) * bin_cm)
        if not sel.any():
            continue
        row = {"r_from_cm": k * bin_cm, "r_to_cm": (k + 1) * bin_cm, "samples": int(sel.sum())}
        row.update({f"{name}_share": float(np.mean(lab[sel] == name)) for name in regimes.LABELS})
        rows.append(row)
    return rows


PROFILE_COLUMNS = ["d_over_radius", "share_early", "share_late"]


def share_profiles(rd: RunDir, scene: dict, time_s, radius_cm, until_s: float = math.inf) -> tuple[list[dict], dict]:
    """The static surface's coarse share against the distance from the apex over the foot radius.

    Each snapshot's share in bins of d / R (R the foot radius at that time, from the time
    series) is the bin's coarse quanta over its active quanta; ``early`` averages the
    snapshots of the first third of ``time_s`` (after t = 0), ``late`` those of its last third
    (snapshots after ``until_s`` are left out).
    Returns the profile rows and the top (d < R/4) and foot (d > 3R/4) quarters' shares.
    """
    p = make_params(scene)
    dist = distance_cm(scene, p)
    edges = np.arange(0.0, PROFILE_MAX + PROFILE_BIN / 2, PROFILE_BIN)
    span = float(time_s[-1])
    groups = {"early": [], "late": []}
    quarters = {key: [] for key in ("top_early", "foot_early", "top_late", "foot_late")}
    for path in rd.snapshots():
        snap = read_npz(path)
        t = float(snap["time_s"])
        group = "early" if 0 < t <= span / 3 else "late" if span * 2 / 3 <= t <= until_s else None
        radius = float(np.interp(t, time_s, radius_cm))
        if group is None or radius <= 0:
            continue
        rel = dist / radius
        coarse, active = snap["active_coarse_cm"].astype(float), snap["active_cm"].astype(float)
        groups[group].append(_binned_share(rel, coarse, active, edges))
        quarters[f"top_{group}"].append(_binned_share(rel, coarse, active, np.array([0.0, 0.25]))[0])
        quarters[f"foot_{group}"].append(_binned_share(rel, coarse, active, np.array([0.75, PROFILE_MAX]))[0])
    mean = {g: _nanmean_rows(v, edges.size - 1) for g, v in groups.items()}
    profile = [{"d_over_radius": 0.5 * (edges[k] + edges[k + 1]), "share_early": mean["early"][k],
                "share_late": mean["late"][k]} for k in range(edges.size - 1)]
    return profile, {f"share_{key}": _nanmean(v) for key, v in quarters.items()}


def _binned_share(rel: np.ndarray, coarse: np.ndarray, active: np.ndarray, edges: np.ndarray) -> np.ndarray:
    """The coarse share of the active layer in each bin of ``rel`` (NaN where the bin has none)."""
    k = np.digitize(rel.ravel(), edges) - 1
    inside = (k >= 0) & (k < edges.size - 1)
    n = edges.size - 1
    c = np.bincount(k[inside], weights=coarse.ravel()[inside], minlength=n)
    a = np.bincount(k[inside], weights=active.ravel()[inside], minlength=n)
    with np.errstate(invalid="ignore", divide="ignore"):
        return np.where(a > 0, c / np.where(a > 0, a, 1.0), np.nan)


def _nanmean(values) -> float:
    a = np.asarray(values, float)
    a = a[np.isfinite(a)]
    return float(a.mean()) if a.size else math.nan


def _nanmean_rows(rows: list, n: int) -> np.ndarray:
    if not rows:
        return np.full(n, np.nan)
    a = np.array(rows)
    return np.array([_nanmean(a[:, k]) for k in range(n)])


def plot_segregation_pile(path: Path, bins: list[dict], profiles: list[dict]) -> None:
    """Two panels: the continuous and intermittent shares against the radius, and the share profiles."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, (ax_reg, ax_prof) = plt.subplots(1, 2, figsize=(11, 4.2))
    for key in sorted({(b["case"], b["seed"]) for b in bins}):
        sel = [b for b in bins if (b["case"], b["seed"]) == key]
        mid = [0.5 * (b["r_from_cm"] + b["r_to_cm"]) for b in sel]
        line, = ax_reg.plot(mid, [b["intermittent_share"] for b in sel], "-o", ms=3, label=f"{key[0]} s{key[1]}: intermittent")
        ax_reg.plot(mid, [b["continuous_share"] for b in sel], "--", color=line.get_color(), label="continuous")
    ax_reg.set(xlabel="foot radius r (cm)", ylabel="share of the samples", title="regime against radius", ylim=(0, 1))
    ax_reg.legend(fontsize=6)
    for key in sorted({(p["case"], p["seed"]) for p in profiles}):
        sel = [p for p in profiles if (p["case"], p["seed"]) == key]
        d = [p["d_over_radius"] for p in sel]
        line, = ax_prof.plot(d, [p["share_late"] for p in sel], "-", label=f"{key[0]} s{key[1]}, late")
        ax_prof.plot(d, [p["share_early"] for p in sel], ":", color=line.get_color(), label="early")
        ax_prof.axhline(sel[0]["coarse_share"], color=line.get_color(), lw=0.6, alpha=0.6)
    ax_prof.set(xlabel="distance from the apex / foot radius", ylabel="coarse share of the static surface",
                title="segregation on the pile (thin lines: poured share)")
    ax_prof.legend(fontsize=6)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
