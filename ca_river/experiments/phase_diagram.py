"""``ca-river experiment phase-diagram``: the river's regimes over flux and pile radius (the paper's Fig. 1).

For each flux F, BCII piles of the model are grown with several seeds through
the sweep runner: in the full plan every pile receives the same volume (500 cm^3, so
r = (3 V / (pi tan Phi0))^(1/3) = 8.6 cm, the paper's intermittent pile, on a 22 cm table),
in ``--fast`` until the mass balance r(t) = (3 F t / (pi tan Phi0))^(1/3) reaches a share
of the table's half-side (capped in time). Each run's history is
labelled again from its ``timeseries.csv`` (:func:`ca_river.observe.regimes.classify` with the
stop-up front criterion, so a changed criterion needs no new run), which gives r1, r2
and r3 from the regime shares over a sliding radius window
(:func:`ca_river.observe.regimes.share_radii`: one stop-up front does not set r2). Written into ``--out``:

- ``phase_diagram.csv``: ``flux_cm3_s, seed, r1_cm, r2_cm, r3_cm`` (empty where a line
  does not exist in that run);
- ``phase_runs.csv``: per run, the final radius, the share of each regime, the number of
  stop-up fronts, the intermittent share in radial bands of 1 cm (after the first
  window, whose labels are not settled), and the topography of the last snapshot
  (:mod:`ca_river.observe.topography`);
- ``phase_diagram.png``: radius across, flux up; each run is a strip coloured by its
  regime along its radius, the measured lines R1, R2, R3 join the per-flux means, and
  what ``targets.md`` gives of the paper's diagram is drawn for comparison;
- ``top_views.png``: a snapshot in a continuous stretch and one in an intermittent
  stretch (the paper's Fig. 2), or a note saying which does not exist.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from ca_river.observe import regimes

from ca_river.observe import topography
from ca_river.errors import SceneError
from ca_river.running.io import read_npz, write_csv
from ca_river.running.rundir import RunDir
from ca_river.observe.observables import impact_centre

PHASE_COLUMNS = ["flux_cm3_s", "seed", "r1_cm", "r2_cm", "r3_cm"]
RUN_COLUMNS = ["flux_cm3_s", "seed", "final_radius_cm", "sim_time_s", "wall_s", "samples", "share_unstable",
               "share_continuous", "share_intermittent", "quiet_share", "stopup_fronts", "stopup_speed_cm_s",
               "intermittent_share_by_radius", "ring_width_cm", "inner_roughness_deg", "outer_roughness_deg",
               "valley_slope_deg", "crest_slope_deg", "outer_valley_slope_deg", "outer_crest_slope_deg",
               "deltas", "delta_base_cm", "delta_l_cm", "delta_l_predicted_cm", "delta_slope_deg",
               "cone_slope_deg", "run_dir"]

#: What ``targets.md`` says of the paper's diagram (its Fig. 1 itself is not in the text).
PAPER = {"f_star_cm3_s": 1.0,                       # P5: no stable continuous river above about 1 cm^3/s
         "continuous_pile_radius_cm": 5.5,          # P7: the pictured continuous pile, 11 cm across
         "intermittent_pile_radius_cm": 8.5,        # P7: the pictured intermittent pile, 17 cm across
         "ring_width_cm": 6.0}                      # P7: its undulating outer ring


@dataclass
class Plan:
    """What the experiment runs: fluxes, seeds, the table and how far each pile grows."""

    # F = 0.25 is left out for its cost (2000 s to pour 500 cm^3); three of its piles grown to 6 cm, and five
    # seeds at F = 0.5 and 2, are in docs/model.md ('The river against the seed, the step and the rounding').
    fluxes: tuple = (0.5, 1.0, 1.5, 2.0)
    seeds: tuple = (3, 4)
    size_cm: float = 22.0
    dx_cm: float = 0.1
    volume_cm3: float | None = 500.0    # grow every pile to this volume (cm^3); None: to target_frac
    target_frac: float = 0.9            # without a volume: grow until r(t) is this share of the half-side
    max_duration_s: float = 2000.0
    sample_every_s: float = 0.2
    snapshot_every_s: float = 5.0
    extra: dict = field(default_factory=dict)

    def duration_s(self, flux: float, phi0_deg: float) -> float:
        """Time (s) to pour the plan's volume at ``flux``, or for the mass-balance radius of a pile of
        rest angle ``phi0_deg`` to reach the target radius (capped at ``max_duration_s``).

        >>> FULL.duration_s(0.25, 36.5), FULL.duration_s(2.0, 36.5)
        (2000.0, 250.0)
        >>> FAST.duration_s(0.5, 36.5), FAST.duration_s(2.0, 36.5)
        (3.8, 1.0)
        """
        if self.volume_cm3 is not None:
            return float(min(self.max_duration_s, self.volume_cm3 / flux))
        r = self.target_frac * self.size_cm / 2.0
        t = math.pi * math.tan(math.radians(phi0_deg)) * r ** 3 / (3.0 * flux)
        return float(min(self.max_duration_s, round(t, 1)))


FULL = Plan()
FAST = Plan(fluxes=(0.5, 2.0),   # 3.0 is refused since issue 15 (a jet layer of 0.83 run-outs, more than 0.6)
            seeds=(1,), size_cm=3.0, volume_cm3=None, max_duration_s=4.0, sample_every_s=0.25,
            snapshot_every_s=1.0)


def _base(plan: Plan, flux: float) -> dict:
    """The fixed keys of one flux's sweep; the duration from the Phi0 of the scene the piles run."""
    from ca_river.running.sweep import Sweep

    phi0 = Sweep("bcii", dict(plan.extra), {}).scene_for({})["material"]["rest_angle_deg"]
    return {"lattice.size_cm": plan.size_cm, "lattice.dx_cm": plan.dx_cm,
            "run.duration_s": plan.duration_s(flux, phi0), "run.sample_every_s": plan.sample_every_s,
            "run.snapshot_every_s": plan.snapshot_every_s, "source.flux_cm3_s": flux, **plan.extra}


def run_phase_diagram(out: Path, plan: Plan = FULL, *, executor: str = "local", workers: int | None = None,
                      scheduler: str | None = None, progress: bool = True) -> list[dict]:
    """Run (or resume) every pile of ``plan`` into ``out/runs``, measure them, write the outputs.

    Finished piles are not run again (the sweep runner's resume), so calling this again
    on the same folder only measures and draws anew. Returns the rows of
    ``phase_diagram.csv``.
    """
    from ca_river.running.sweep import Sweep, run_sweep

    out = Path(out)
    if out.exists() and not out.is_dir():
        raise SceneError(f"--out {out} exists and is not a folder.")
    results = []
    for flux in plan.fluxes:
        sweep = Sweep("bcii", _base(plan, flux), {"run.seed": list(plan.seeds)})
        folder = out / "runs" / f"F{flux:g}"
        results += run_sweep(sweep, folder, executor=executor, workers=workers, scheduler=scheduler,
                             resume=(folder / "results.csv").exists(), progress=progress)
    runs = [measure_run(Path(r["run_dir"])) for r in results if r["status"] == "complete"]
    if not runs:
        raise SceneError(f"no pile of the phase diagram in {out} finished; see the run folders under {out / 'runs'}.")
    write_outputs(out, runs)
    return [{k: r[k] for k in PHASE_COLUMNS} for r in runs]


# --------------------------------------------------------------------------- measuring

def share_by_radius(radius_cm, labels, edges_cm) -> list[float]:
    """Share of intermittent samples among the samples whose radius falls in each band (NaN if none).

    Examples
    --------
    >>> share_by_radius([1, 1.5, 2.5, 2.6], ["unstable", "intermittent", "intermittent", "intermittent"], [1, 2, 3, 4])
    [0.5, 1.0, nan]
    """
    r = np.asarray(radius_cm, float)
    inter = np.array([lab == "intermittent" for lab in labels], float)
    out = []
    for lo, hi in zip(edges_cm[:-1], edges_cm[1:]):
        sel = (r >= lo) & (r < hi)
        out.append(float(inter[sel].mean()) if sel.any() else math.nan)
    return out


def measure_run(run_dir: Path) -> dict:
    """One run's row: r1, r2, r3, regime shares, stop-up fronts and the last snapshot's topography."""
    run = RunDir(run_dir)
    scene, ts = run.scene(), run.timeseries()
    labels, speeds = regimes.label_history(ts, scene)
    t, r = ts["time_s"], ts["radius_cm"]
    window = scene["observe"]["river_window_s"] / 2
    settled = regimes.settled_samples(t, labels, window)
    radii = regimes.pile_radii(t, r, labels, window)
    fronts = speeds > 0
    starts = fronts & ~np.r_[False, fronts[:-1]]
    flowing = np.nan_to_num(ts["foot_flux_cm3"]) > 1e-4
    edges = np.arange(0.0, math.ceil(float(np.nanmax(r))) + 1.0, 1.0)
    snaps = run.snapshots()
    try:
        summary = run.summary()
    except (OSError, ValueError):
        summary = {}
    row = {"flux_cm3_s": scene["source"]["flux_cm3_s"], "seed": scene["run"]["seed"],
           "r1_cm": radii["r1"], "r2_cm": radii["r2"], "r3_cm": radii["r3"],
           "final_radius_cm": float(r[-1]), "sim_time_s": float(t[-1]), "wall_s": summary.get("wall_s", math.nan),
           "samples": int(t.size), "quiet_share": float(1.0 - flowing.mean()),
           "stopup_fronts": int(starts.sum()),
           "stopup_speed_cm_s": float(np.median(speeds[fronts])) if fronts.any() else math.nan,
           "intermittent_share_by_radius": " ".join(f"{lo:g}-{hi:g}:{s:.2f}" for lo, hi, s in zip(
               edges[:-1], edges[1:], share_by_radius(r[settled], [labels[k] for k in np.nonzero(settled)[0]],
                                                      edges)) if np.isfinite(s)),
           "run_dir": str(run.path)}
    for lab in regimes.LABELS:
        row[f"share_{lab}"] = labels.count(lab) / len(labels)
    topo = {}
    if snaps:
        last = read_npz(snaps[-1])
        static, dx = last["static_cm"].astype(float), float(last["dx_cm"])
        topo = topography.measure(static, dx, impact_centre(scene, static.shape, dx))
    for key in RUN_COLUMNS[RUN_COLUMNS.index("ring_width_cm"):-1]:
        row[key] = topo.get(key, math.nan)
    row["_labels"], row["_radius"], row["_time"] = labels, r, t
    row["_snaps"] = snaps
    row["_window"] = scene["observe"]["river_window_s"] / 2
    return row


# --------------------------------------------------------------------------- outputs

def _blank(value):
    """An empty cell for a number that does not exist (NaN)."""
    return "" if isinstance(value, float) and not math.isfinite(value) else value


COLOURS = {"unstable": "#d9d9d9", "continuous": "#6baed6", "intermittent": "#fd8d3c"}


def write_outputs(out: Path, runs: list[dict]) -> None:
    """``phase_diagram.csv``, ``phase_runs.csv``, ``phase_diagram.png`` and ``top_views.png`` in ``out``."""
    out = Path(out)
    runs = sorted(runs, key=lambda r: (r["flux_cm3_s"], r["seed"]))
    write_csv(out / "phase_diagram.csv", PHASE_COLUMNS, [{k: _blank(r[k]) for k in PHASE_COLUMNS} for r in runs])
    write_csv(out / "phase_runs.csv", RUN_COLUMNS, [{k: _blank(r[k]) for k in RUN_COLUMNS} for r in runs])
    plot_phase_diagram(runs, out / "phase_diagram.png")
    note = plot_top_views(runs, out / "top_views.png")
    (out / "top_views.txt").write_text(note + "\n")


def plot_phase_diagram(runs: list[dict], path: Path) -> None:
    """Radius across, flux up (log): each run a strip coloured by regime, the lines R1-R3, the paper's marks."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.patches import Patch

    fluxes = sorted({r["flux_cm3_s"] for r in runs})
    fig, ax = plt.subplots(figsize=(6.4, 4.6))
    seeds = sorted({r["seed"] for r in runs})
    spread = 0.12  # strips of one flux spread over +-12 % in flux (log axis)
    for run in runs:
        k = seeds.index(run["seed"])
        y = run["flux_cm3_s"] * (1 + spread * ((k + 0.5) / len(seeds) - 0.5) * 2)
        r, labels, t = np.asarray(run["_radius"]), run["_labels"], np.asarray(run["_time"])
        for a in range(len(labels) - 1):
            if r[a + 1] > r[a]:
                colour = COLOURS[labels[a]] if t[a] - t[0] >= run["_window"] else "white"
                ax.plot([r[a], r[a + 1]], [y, y], color=colour, lw=6, solid_capstyle="butt")
    marks = {"r1_cm": ("R1", "k", "o"), "r2_cm": ("R2", "tab:red", "s"), "r3_cm": ("R3", "darkred", "^")}
    for key, (name, colour, marker) in marks.items():
        xs, ys = [], []
        for f in fluxes:
            vals = [r[key] for r in runs if r["flux_cm3_s"] == f and np.isfinite(r[key])]
            for v in vals:
                ax.plot(v, f, marker, color=colour, ms=4, mfc="none")
            if vals:
                xs.append(float(np.mean(vals)))
                ys.append(f)
        if xs:
            ax.plot(xs, ys, "-", marker=marker, color=colour, label=f"{name} (mean over seeds)")
    ax.axhline(PAPER["f_star_cm3_s"], color="k", ls="--", lw=0.8,
               label="paper: no stable continuous river above ~1 cm$^3$/s")
    for key, text in (("continuous_pile_radius_cm", "paper Fig. 2\ncontinuous pile"),
                      ("intermittent_pile_radius_cm", "paper Fig. 2\nintermittent pile")):
        ax.axvline(PAPER[key], color="grey", ls=":", lw=0.8)
        ax.text(PAPER[key], 0.98, text, fontsize=6, ha="right", va="top", rotation=90,
                transform=ax.get_xaxis_transform())
    ax.set_yscale("log")
    ax.set_ylim(min(min(fluxes), PAPER["f_star_cm3_s"]) / 1.6, max(max(fluxes), PAPER["f_star_cm3_s"]) * 1.6)
    ax.set_xlim(0, max(max(float(np.nanmax(r["_radius"])) for r in runs), PAPER["intermittent_pile_radius_cm"]) + 0.5)
    ax.set_xlabel("pile radius r (cm)")
    ax.set_ylabel("flux F (cm$^3$/s)")
    handles = [Patch(color=c, label=lab) for lab, c in COLOURS.items()]
    handles.append(Patch(facecolor="white", edgecolor="grey", label="first window (no label yet)"))
    h2, l2 = ax.get_legend_handles_labels()
    ax.legend(handles=handles + h2, fontsize=7, loc="upper left")
    ax.set_title("measured regimes (strips: one per run; the paper's R1-R3 lines are not in its text)", fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def _pick_snapshot(run: dict, regime: str):
    """The latest snapshot whose time lies in a stretch labelled ``regime`` (with its time and radius), or None."""
    t, labels, r = np.asarray(run["_time"]), run["_labels"], np.asarray(run["_radius"])
    best = None
    for path in run["_snaps"]:
        snap_t = float(read_npz(path)["time_s"])
        if snap_t - t[0] < run["_window"]:        # the first window has no settled label
            continue
        k = int(np.argmin(np.abs(t - snap_t)))
        if abs(t[k] - snap_t) < 1e-6 + 0.51 * (t[1] - t[0] if t.size > 1 else 1.0) and labels[k] == regime:
            best = (path, snap_t, float(r[k]))
    return best


def plot_top_views(runs: list[dict], path: Path) -> str:
    """Top views of a continuous and an intermittent pile (the largest of each); returns a note of what was drawn."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from ca_river.running.render import FLOWING_CM, hillshade

    picks = {}
    for regime in ("continuous", "intermittent"):
        cands = [(run, _pick_snapshot(run, regime)) for run in runs]
        cands = [(run, p) for run, p in cands if p is not None]
        if cands:
            picks[regime] = max(cands, key=lambda c: c[1][2])
    fig, axes = plt.subplots(1, 2, figsize=(8, 4.2))
    notes = []
    for ax, regime in zip(axes, ("continuous", "intermittent")):
        if regime not in picks:
            ax.text(0.5, 0.5, f"no {regime} pile\nin these runs", ha="center", va="center", transform=ax.transAxes)
            ax.set_axis_off()
            notes.append(f"no {regime} pile in these runs")
            continue
        run, (snap_path, snap_t, radius) = picks[regime]
        snap = read_npz(snap_path)
        static, mobile, dx = snap["static_cm"].astype(float), snap["mobile_cm"].astype(float), float(snap["dx_cm"])
        n_i, n_j = static.shape
        ext = [-(n_i * dx) / 2, (n_i * dx) / 2, -(n_j * dx) / 2, (n_j * dx) / 2]
        ax.imshow(hillshade(static + mobile, dx).T, cmap="gray", origin="lower", extent=ext, vmin=0, vmax=1)
        ax.imshow(np.ma.masked_less_equal(mobile, FLOWING_CM).T, cmap="autumn_r", origin="lower", extent=ext,
                  alpha=0.85, vmin=0, vmax=max(float(mobile.max()), 1e-3))
        ax.set_title(f"{regime}: F = {run['flux_cm3_s']:g}, seed {run['seed']}, t = {snap_t:.0f} s, "
                     f"r = {radius:.1f} cm", fontsize=8)
        ax.set_xlabel("x (cm)")
        early = not radius >= run["r1_cm"]          # NaN r1 counts as early too
        notes.append(f"{regime}: {snap_path} (F = {run['flux_cm3_s']:g}, seed {run['seed']}, t = {snap_t:.1f} s, "
                     f"r = {radius:.2f} cm" + (", before the pile's first continuous stretch r1)" if early else ")"))
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)
    return "; ".join(notes)
