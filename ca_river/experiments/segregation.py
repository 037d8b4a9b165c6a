"""``ca-river experiment segregation``: the paper's segregation hypothesis on the Hele-Shaw heap
(issue 18; targets H6, H7).

Grows the built-in ``hele_shaw`` heap with one grain size and with two (``grains.two_sizes``,
one run per coarse share) and writes ``segregation.csv`` (one row per heap) and
``segregation.png``:

- x_ci (the foot's stall criterion of ``observe/hele_shaw.py``) against the coarse share;
- the static surface's coarse share against the distance from the side wall (the mean over
  the snapshots of the run's last third), and its share on the top and foot quarters of the
  final heap;
- the roughness ramp: the rms of the surface elevation (the front plate's static height,
  detrended in each window) over 12 mm running windows against the distance from the top.
  The lattice (1 mm cells) cannot carry grain-scale roughness, so the table gives beside it
  the mean grain diameter of the surface at the top and the foot: if roughness scales with
  the grain size, the paper's 0.1 to 0.3 mm ramp needs a diameter ratio of 3;
- stratification: the deposit's composition in a cut along the front plate, rebuilt from
  the snapshots (each rise of the static surface between two snapshots laid with the
  surface's composition then; erosion removes it), and its standard deviation down each
  column, for the material laid before and after t_ci.

The pile (the issue's second geometry): ``segregation_pile.py`` (``--pile``).
"""

from __future__ import annotations

import math
import time
import warnings
from pathlib import Path

import numpy as np

from ca_river.model.params import make_params
from ca_river.model.scene import load_scene
from ca_river.observe import segregation
from ca_river.running.io import read_npz, write_csv
from ca_river.running.rundir import RunDir
from ca_river.running.runner import run_scene

COLUMNS = ["case", "coarse_share", "seed", "x_ci_cm", "t_ci_s", "stall_share_before", "stall_share_after", "final_length_cm",
           "share_top", "share_foot", "diameter_ratio_foot_top", "rough_top_mm", "rough_foot_mm",
           "strat_std_before", "strat_std_after", "wall_s", "run_dir"]
#: The roughness window (the paper's Fig. 11: 12 mm running windows).
WINDOW_CM = 1.2
#: The cut's vertical resolution (cm): a quarter of a coarse grain at the defaults.
CUT_DZ_CM = 0.01
#: Layers thinner than this count as stratification (the running mean they are measured about, cm).
LAYER_CM = 0.3


def run_segregation(out: Path, *, shares=(0.15, 0.3), duration_s: float = 150.0, flux: float = 0.125,
                    size_cm: float = 12.0, seeds=(1,), threads: int = 1, overrides=(), progress: bool = True) -> list[dict]:
    """Grow one single-size heap and one two-size heap per coarse share; write the table and figure.

    Parameters
    ----------
    out : Path
        Output folder; each heap's run folder is ``out/<case>``.
    shares : sequence of float
        Coarse shares of the poured sand (``grains.coarse_share``), one two-size heap each.
    duration_s, flux, size_cm : float
        Simulated time (s), volume flux F (cm^3/s) and the cell's length (cm).
    seeds : sequence of int
        One heap per case and seed (each heap's folder ``out/<case>_s<seed>``).
    threads : int
        CPU threads of each run.
    overrides : sequence of str
        Further ``KEY=VALUE`` overrides of every heap (e.g. other stopping-angle shifts).
    """
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    cases = [("single", None)] + [(f"coarse_{s:g}", float(s)) for s in shares]
    rows, cuts = [], {}
    for (case, share), seed in ((c, s) for c in cases for s in seeds):
        name = f"{case}_s{seed}"
        sets = [f"run.duration_s={duration_s}", f"source.flux_cm3_s={flux}", f"lattice.size_cm={size_cm}",
                f"run.seed={seed}", "run.snapshot_every_s=0.5", "run.checkpoint_every_s=1e6", *overrides]
        if share is not None:
            sets += ["grains.two_sizes=true", f"grains.coarse_share={share}"]
        scene, _ = load_scene("hele_shaw", sets)
        t0 = time.perf_counter()
        summary = run_scene(scene, out / name, threads=threads, force=True, progress=progress)
        row, cut = measure_heap(out / name, scene, summary)
        row.update(case=case, seed=seed, coarse_share=0.0 if share is None else share,
                   wall_s=time.perf_counter() - t0, run_dir=str(out / name))
        rows.append(row)
        cuts[case] = cuts.get(case) or cut      # the first seed's cut of each case
    write_csv(out / "segregation.csv", COLUMNS, [{k: _cell(r.get(k)) for k in COLUMNS} for r in rows])
    plot_segregation(out / "segregation.png", rows, cuts)
    return rows


def _cell(value):
    return "" if value is None or (isinstance(value, float) and not math.isfinite(value)) else value


def _snapshots(run_dir: Path) -> list[dict]:
    return [read_npz(path) for path in RunDir(run_dir).snapshots()]


def measure_heap(run_dir: Path, scene: dict, summary: dict) -> tuple[dict, dict]:
    """The table's numbers of one finished heap, and its cut (None with one size)."""
    p = make_params(scene)
    hs = summary["hele_shaw"]
    snaps = _snapshots(run_dir)
    final = snaps[-1]
    length = float(summary["final"]["radius_cm"])
    row = {"x_ci_cm": hs["x_ci_cm"], "t_ci_s": hs["t_ci_s"], "stall_share_before": hs["stall_share_before"],
           "stall_share_after": hs["stall_share_after"], "final_length_cm": length}
    x = (np.arange(p.nx) + 0.5) * p.dx_cm
    front = final["static_cm"][:, 0]
    rough = roughness_mm(front, p.dx_cm)
    # the slope runs from the apex (the pour line's heap top) to the toe: distance from the top
    # is x - x_apex, and windows that hold the apex itself are left out (its kink is not roughness)
    apex = float(x[int(np.argmax(front))])
    slope = (front > 0) & np.isfinite(rough) & (x >= apex + WINDOW_CM / 2) & (x < length)
    quarter = 0.25 * (length - apex)
    top, foot = slope & (x < apex + quarter), slope & (x > length - quarter)
    row.update(rough_top_mm=_mean(rough[top]), rough_foot_mm=_mean(rough[foot]))
    row["rough_profile"] = (x - apex, np.where(slope, rough, np.nan))
    if not p.two_sizes:
        return row, None
    share = mean_share_profile(snaps[len(snaps) * 2 // 3:])
    row["share_profile"] = (x, share)
    row.update(share_top=_mean(share[top]), share_foot=_mean(share[foot]))
    ratio = scene["grains"]["size_ratio"]
    row["diameter_ratio_foot_top"] = (1 + row["share_foot"] * (ratio - 1)) / (1 + row["share_top"] * (ratio - 1))
    cut = front_plate_cut(snaps)
    row.update(stratification(cut, hs["t_ci_s"], x, length))
    return row, cut


def _mean(a) -> float:
    a = np.asarray(a, dtype=float)
    a = a[np.isfinite(a)]
    return float(a.mean()) if a.size else float("nan")


def roughness_mm(profile_cm: np.ndarray, dx_cm: float, window_cm: float = WINDOW_CM) -> np.ndarray:
    """The rms of the elevation about its linear trend over a running window centred on each cell (mm)."""
    n = max(3, int(round(window_cm / dx_cm)))
    out = np.full(profile_cm.shape, np.nan)
    z = np.arange(n) * dx_cm
    for i in range(profile_cm.size - n + 1):
        seg = profile_cm[i:i + n]
        if (seg <= 0).any():      # the window reaches the bare floor: no surface to measure
            continue
        fit = np.polyval(np.polyfit(z, seg, 1), z)
        out[i + n // 2] = float(np.sqrt(np.mean((seg - fit) ** 2))) * 10.0
    return out


def mean_share_profile(snaps: list[dict]) -> np.ndarray:
    """The static surface's coarse share along the cell (gap sums), averaged over ``snaps``."""
    shares = []
    for snap in snaps:
        active = snap["active_cm"].sum(axis=1)
        with np.errstate(invalid="ignore", divide="ignore"):
            shares.append(np.where(active > 0, snap["active_coarse_cm"].sum(axis=1) / active, np.nan))
    with np.errstate(invalid="ignore"), warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)   # bins of bare floor in every snapshot: NaN
        return np.nanmean(np.array(shares), axis=0) if shares else np.array([])


def front_plate_cut(snaps: list[dict]) -> dict:
    """The deposit's composition in the cut along the front plate (:func:`segregation.cut_history`)."""
    times = np.array([float(s["time_s"]) for s in snaps])
    heights = np.array([s["static_cm"][:, 0] for s in snaps], dtype=float)
    with np.errstate(invalid="ignore", divide="ignore"):
        shares = np.array([np.where(s["active_cm"][:, 0] > 0, s["active_coarse_cm"][:, 0] / s["active_cm"][:, 0], np.nan)
                           for s in snaps])
    share_cut, time_cut = segregation.cut_history(times, heights, shares, CUT_DZ_CM)
    return {"share": share_cut, "time": time_cut, "dz_cm": CUT_DZ_CM}


def stratification(cut: dict, t_ci, x: np.ndarray, length: float) -> dict:
    """The layering of the cut: the rms, down each column, of the coarse share about its running mean
    over :data:`LAYER_CM` (so the slow rise of the share towards the old foot does not count, only
    layers thinner than that), averaged over the columns of the heap's slope (10 % to 90 % of its
    length), for the material laid before and after t_ci."""
    t_split = float(t_ci) if t_ci is not None and math.isfinite(float(t_ci)) else math.inf
    n_avg = max(3, int(round(LAYER_CM / cut["dz_cm"])))
    cols = (x > 0.1 * length) & (x < 0.9 * length)
    out = {}
    for label, laid in (("before", lambda t: t < t_split), ("after", lambda t: t >= t_split)):
        rms = []
        for i in np.flatnonzero(cols):
            share = cut["share"][i]
            sel = np.isfinite(share) & laid(cut["time"][i])
            if sel.sum() >= 2 * n_avg:   # at least two windows of deposit in the column
                seq = share[sel]
                trend = np.convolve(seq, np.ones(n_avg) / n_avg, mode="valid")
                rms.append(float(np.sqrt(np.mean((seq[n_avg // 2:n_avg // 2 + trend.size] - trend) ** 2))))
        out[f"strat_std_{label}"] = float(np.mean(rms)) if rms else float("nan")
    return out


def plot_segregation(path: Path, rows: list[dict], cuts: dict) -> None:
    """Four panels: x_ci against the coarse share, the share against distance, the roughness ramp, a cut."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(2, 2, figsize=(10, 7.5))
    ax = axes[0, 0]
    pts = np.array([(r["coarse_share"], r["x_ci_cm"]) for r in rows
                    if r.get("x_ci_cm") is not None and math.isfinite(r["x_ci_cm"])]).reshape(-1, 2)
    if len(pts):
        ax.plot(*pts.T, "o", alpha=0.5, label="one heap")
        levels = sorted(set(pts[:, 0]))
        ax.plot(levels, [pts[pts[:, 0] == v, 1].mean() for v in levels], "-", label="seed mean")
    ax.axhline(7.0, color="k", ls=":", label="paper x_ci (w = 4 mm)")
    ax.set(xlabel="coarse share of the poured sand", ylabel="x_ci (cm)", title="transition against coarse share")
    ax.legend(fontsize=7)
    ax = axes[0, 1]
    for r in rows:
        if "share_profile" in r:
            ax.plot(*r["share_profile"], label=f"{r['case']}, seed {r['seed']}", lw=1)
            ax.axhline(r["coarse_share"], color=ax.lines[-1].get_color(), ls=":", lw=0.8)
    ax.set(xlabel="distance from the side wall (cm)", ylabel="coarse share of the static surface",
           title="segregation (mean over the last third)")
    ax.legend(fontsize=7)
    ax = axes[1, 0]
    for r in rows:
        ax.plot(*r["rough_profile"], label=f"{r['case']}, seed {r['seed']}", lw=1)
    ax.plot([0.6, 6.6], [0.1, 0.3], "k--", lw=2, alpha=0.5, label="paper: 0.1 mm top, 0.3 mm foot")
    ax.set(xlabel="distance from the top (cm)", ylabel="rms elevation over 12 mm (mm)",
           title="roughness ramp (lattice surface, final heap)")
    ax.legend(fontsize=7)
    _plot_cut(axes[1, 1], rows, cuts)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def _plot_cut(ax, rows: list[dict], cuts: dict) -> None:
    """The cut of the heap with the largest coarse share, coloured by the deposit's coarse share."""
    two = [r for r in rows if cuts.get(r["case"]) is not None and r["seed"] == rows[0]["seed"]]
    if not two:
        ax.set_axis_off()
        return
    r = max(two, key=lambda row: row["coarse_share"])
    cut = cuts[r["case"]]
    n, nz = cut["share"].shape
    dx = r["rough_profile"][0][1] - r["rough_profile"][0][0]
    im = ax.imshow(cut["share"].T, origin="lower", aspect="auto", cmap="copper_r", vmin=0, vmax=1,
                   extent=(0, n * dx, 0, nz * cut["dz_cm"]))
    t_ci = r.get("t_ci_s")
    if t_ci is not None and math.isfinite(float(t_ci)):
        ax.contour(np.arange(n) * dx + dx / 2, np.arange(nz) * cut["dz_cm"], np.ma.masked_invalid(cut["time"].T),
                   levels=[float(t_ci)], colors="c", linewidths=1)
    ax.set(xlabel="distance from the side wall (cm)", ylabel="height (cm)",
           title=f"cut along the front plate, {r['case']} (cyan: laid at t_ci)")
    ax.figure.colorbar(im, ax=ax, label="coarse share as laid")
