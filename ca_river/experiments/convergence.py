"""``ca-river experiment convergence``: the error of each measured quantity against run time.

Two reference scenes, both BCII piles of the model, are run at several
cell sizes ``lattice.dx_cm`` and Courant numbers ``numerics.courant`` (which set the time
step, ``dt = courant * dx / vmax``):

- ``pile``: a pile grown for a short time on a small table (no river yet). Its foot radius
  against time, its flank slope and its mass residual are measurable on any pile, so it
  can be run down to fine cells.
- ``river``: ``ca_river/scenes/river.toml``, a revolving river. The river's quantities
  (measured by :func:`ca_river.experiments.kinematics.measure_run`; ``omega_law_ratio`` takes the
  measured helicoid jump as delta_r, ``omega_law_ratio_runout`` the scene's run-out) exist
  only where a river formed in the run; where none did, their value is NaN.

Each quantity's error is taken against the finest run of its scene (the smallest cell,
then the smallest Courant number, at the scene's own seed) and against the paper's law.
A second seed at one cell size gives the seed-to-seed scatter the errors are compared with.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ca_river.observe import river
from ca_river.running.io import write_csv
from ca_river.running.rundir import RunDir
from ca_river.observe.observables import impact_centre
from ca_river.experiments.kinematics import measure_run
from ca_river.running.runner import run_scene
from ca_river.model.scene import SCHEMA, load_scene
from ca_river.model.generation import GENERATION
from ca_river.errors import SceneError

COLUMNS = ["dx_cm", "dt_s", "wall_s", "steps", "quantity", "value", "error_vs_finest", "error_vs_law"]
RUN_COLUMNS = ["run", "scene", "dx_cm", "courant", "seed", "dt_s", "steps", "cells", "wall_s", "cpu_s",
               "mass_residual_cm3", "speed_cap_hits", "speed_cap_hits_per_step", "max_static_slope_deg",
               "slope_violations"]
SCATTER_COLUMNS = ["quantity", "dx_cm", "seed_a", "seed_b", "value_a", "value_b", "scatter"]
ORDER_COLUMNS = ["quantity", "order_vs_finest", "order_vs_law", "largest_error_vs_finest", "seed_scatter",
                 "statement"]
#: An order is read only where the largest error against the finest run exceeds this many times the
#: seed-to-seed scatter: below it the slope of log |error| against log dx is a fit to noise.
ORDER_ABOVE_SCATTER = 2.0

#: The reference scenes: (scene file or built-in name, --set overrides).
SCENES = {
    "pile": ("bcii", ["lattice.size_cm=7", "run.duration_s=30",
                      "run.snapshot_every_s=30", "observe.river=false"]),
    "river": ("river", ["run.snapshot_every_s=10"]),
}
#: Quantities measured on every pile, and those measured only where a river formed.
PILE_QUANTITIES = ["r_t_exponent", "r_law_ratio", "flank_slope_deg", "mass_residual_cm3"]
RIVER_QUANTITIES = ["omega_r_exponent", "omega_t_exponent", "omega_law_ratio", "omega_law_ratio_runout",
                    "river_slope_deg",
                    "far_slope_deg", "delta_r_cm"]
DEFAULT_COURANT = SCHEMA["numerics"]["courant"].default


@dataclass(frozen=True)
class Point:
    """One run of the experiment: a reference scene at one cell size, Courant number and seed
    (``seed=None``: the scene's own)."""

    scene: str
    dx_cm: float
    courant: float = DEFAULT_COURANT
    seed: int | None = None

    @property
    def name(self) -> str:
        return f"{self.scene}_dx{self.dx_cm:g}_c{self.courant:g}" + ("" if self.seed is None else f"_s{self.seed}")


def plan(fast: bool = False) -> list[Point]:
    """The runs of the experiment (``fast``: the pile only, three cell sizes).

    Examples
    --------
    >>> sorted({p.dx_cm for p in plan(fast=True)})
    [0.05, 0.1, 0.2]
    """
    if fast:
        return ([Point("pile", dx) for dx in (0.2, 0.1, 0.05)] + [Point("pile", 0.1, 0.25)]
                + [Point("pile", 0.1, seed=2)])
    # the cell sizes are those a shared 2-core machine ran in about 25 minutes (0.035 and 0.025 cm
    # would take 3 and 8 times the 0.05 cm pile's CPU; the river at 0.071 cm about 4 CPU minutes)
    pile = [Point("pile", dx) for dx in (0.2, 0.141, 0.1, 0.071, 0.05)]
    pile += [Point("pile", 0.1, c) for c in (1.0, 0.25)] + [Point("pile", 0.1, seed=2)]
    # the river at 0.05 cm (about 7 CPU minutes) is its finest reference, and at courant 0.25 its
    # step dependence (session 8: steadier there than at the default 0.5)
    riv = [Point("river", dx) for dx in (0.2, 0.141, 0.1, 0.05)] + [Point("river", 0.1, 0.25)]
    riv += [Point("river", 0.141, seed=1)]
    return pile + riv


def resolve(point: Point, scenes: dict | None = None) -> dict:
    """The resolved scene of one point."""
    source, sets = (scenes or SCENES)[point.scene]
    sets = sets + [f"lattice.dx_cm={point.dx_cm!r}", f"numerics.courant={point.courant!r}"]
    if point.seed is not None:
        sets.append(f"run.seed={point.seed}")
    return load_scene(source, sets)[0]


def _reusable(run: RunDir, scene: dict) -> bool:
    """Whether ``run`` finished the same scene values (its comments and layout aside) on this generation."""
    if run.scene_text() is None or run.status() != "complete":
        return False
    if run.summary().get("model_generation") != GENERATION:
        return False
    try:
        return run.scene() == scene
    except SceneError:          # a scene this code refuses (written by an older one): run the point again
        return False


def run_point(point: Point, out: Path, scenes: dict | None = None, threads: int | None = 1) -> tuple[dict, Path]:
    """Run one point into ``out/runs/NAME`` (a complete run of the same scene values, on this
    generation of the rules, is reused); return its summary and folder."""
    scene = resolve(point, scenes)
    run = RunDir(Path(out) / "runs" / point.name)
    if _reusable(run, scene):
        return run.summary(), run.path
    return run_scene(scene, run.path, threads=threads, force=True, progress=False), run.path


def measure_pile(run_dir: Path) -> dict:
    """The quantities of :data:`PILE_QUANTITIES` from one run folder.

    ``r_t_exponent`` is the slope of log r against log t over the last two thirds of the
    run; ``r_law_ratio`` is r at the end over the cone of constant flux,
    ``(3 F t / (pi tan Phi0))^(1/3)``; ``flank_slope_deg`` is the median over azimuth of the
    slope between 0.3 r and 0.8 r on the last snapshot.
    """
    run = RunDir(run_dir)
    scene, ts = run.scene(), run.timeseries()
    t, r = ts["time_s"], ts["radius_cm"]
    late = (t >= t[-1] / 3) & (r > 0) & (t > 0)
    exponent = float(np.polyfit(np.log(t[late]), np.log(r[late]), 1)[0]) if late.sum() >= 3 else math.nan
    flux, phi0 = scene["source"]["flux_cm3_s"], math.radians(scene["material"]["rest_angle_deg"])
    law_r = (3 * flux * t[-1] / (math.pi * math.tan(phi0))) ** (1 / 3)
    last = run.last_snapshot()
    static, dx = last["static_cm"].astype(float), float(last["dx_cm"])
    centre = impact_centre(scene, static.shape, dx)
    R = float(r[-1])
    flank = float(np.nanmedian(river.slope_by_azimuth(static, dx, centre, 0.3 * R, 0.8 * R))) if R > 0 else math.nan
    summary = run.summary()
    return {"r_t_exponent": exponent, "r_law_ratio": float(R / law_r), "flank_slope_deg": flank,
            "mass_residual_cm3": float(summary["mass"]["residual_cm3"])}


def laws(scene: dict) -> dict:
    """The paper's value of each quantity for one resolved scene."""
    mat = scene["material"]
    return {"r_t_exponent": 1 / 3, "r_law_ratio": 1.0, "flank_slope_deg": mat["rest_angle_deg"],
            "mass_residual_cm3": 0.0, "omega_r_exponent": -2.0, "omega_t_exponent": -2 / 3,
            "omega_law_ratio": 1.0, "omega_law_ratio_runout": 1.0, "river_slope_deg": mat["stop_angle_deg"],
            "far_slope_deg": mat["rest_angle_deg"], "delta_r_cm": mat["runout_cm"]}


def measure(point: Point, run_dir: Path) -> dict:
    """Every quantity of one run, named ``SCENE:QUANTITY`` (river quantities on the river scene only)."""
    values = measure_pile(run_dir)
    if point.scene == "river":
        row = measure_run(run_dir)
        values.update({q: float(row[q]) for q in RIVER_QUANTITIES})
    return {f"{point.scene}:{q}": v for q, v in values.items()}


def finest(points: list[Point], scene: str) -> Point:
    """The finest run of a scene at its own seed: the smallest cell, then the smallest Courant number."""
    own = [p for p in points if p.scene == scene and p.seed is None]
    return min(own, key=lambda p: (p.dx_cm, p.courant))


def table(results: list[dict]) -> list[dict]:
    """The rows of ``convergence.csv`` from ``[{point, summary, values, laws}]`` (own seeds only)."""
    points = [res["point"] for res in results]
    by_point = {res["point"]: res for res in results}
    rows = []
    for res in results:
        point = res["point"]
        if point.seed is not None:
            continue
        ref = by_point[finest(points, point.scene)]["values"]
        for q, value in res["values"].items():
            rows.append({"dx_cm": point.dx_cm, "dt_s": res["summary"]["dt_s"], "wall_s": res["summary"]["wall_s"],
                         "steps": res["summary"]["steps"], "quantity": q, "value": float(value),
                         "error_vs_finest": float(value - ref[q]),
                         "error_vs_law": float(value - res["laws"][q.split(":")[1]]),
                         "courant": point.courant, "cpu_s": res["summary"].get("cpu_s", math.nan)})
    return rows


def observed_order(dx, err) -> float:
    """The observed order of convergence: the slope of log |err| against log dx.

    Points with a zero or non-finite error are left out; NaN when fewer than two remain.

    Examples
    --------
    >>> round(observed_order([0.2, 0.1, 0.05], [0.04, 0.01, 0.0025]), 6)
    2.0
    """
    dx, err = np.asarray(dx, float), np.abs(np.asarray(err, float))
    ok = np.isfinite(err) & (err > 0) & np.isfinite(dx) & (dx > 0)
    if len(np.unique(dx[ok])) < 2:
        return math.nan
    return float(np.polyfit(np.log(dx[ok]), np.log(err[ok]), 1)[0])


def _cell_series(rows: list[dict], quantity: str) -> tuple[list[dict], list[dict]]:
    """A quantity's rows at the default Courant number, all and without the finest cell."""
    sel = [r for r in rows if r["quantity"] == quantity and r["courant"] == DEFAULT_COURANT]
    finest_dx = min(r["dx_cm"] for r in sel)
    return sel, [r for r in sel if r["dx_cm"] > finest_dx]


def orders(rows: list[dict]) -> dict:
    """Observed order per quantity, against the finest run and against the law, over the cell
    sizes run at the default Courant number (the finest run itself left out)."""
    out = {}
    for q in dict.fromkeys(r["quantity"] for r in rows):
        sel, coarse = _cell_series(rows, q)
        out[q] = {"vs_finest": observed_order([r["dx_cm"] for r in coarse], [r["error_vs_finest"] for r in coarse]),
                  "vs_law": observed_order([r["dx_cm"] for r in sel], [r["error_vs_law"] for r in sel])}
    return out


def order_statement(order: float, largest_error: float, scatter: float | None) -> str:
    """Whether a quantity's observed order means anything, in one phrase.

    Examples
    --------
    >>> order_statement(2.0, 0.04, 0.001)
    'order 2.00 (errors above the seed scatter)'
    >>> order_statement(1.0, 0.9, 1.6)
    'no order: the errors lie within 2x the seed scatter (1.6)'
    >>> order_statement(float("nan"), float("nan"), None)
    'no order: fewer than two coarser runs with a finite error'
    >>> order_statement(float("nan"), 0.0, 0.0)                # the mass residual: always 0
    'exact at every cell size (no error to converge)'
    """
    if largest_error == 0.0:
        return "exact at every cell size (no error to converge)"
    if not (math.isfinite(order) and math.isfinite(largest_error)):
        return "no order: fewer than two coarser runs with a finite error"
    if scatter is None or not math.isfinite(scatter):
        return f"order {order:.2f} (no second seed to compare with)"
    if largest_error <= ORDER_ABOVE_SCATTER * scatter:
        return f"no order: the errors lie within {ORDER_ABOVE_SCATTER:g}x the seed scatter ({scatter:.3g})"
    return f"order {order:.2f} (errors above the seed scatter)"


def order_table(rows: list[dict], scatter: list[dict], observed: dict | None = None) -> list[dict]:
    """The rows of ``orders.csv``: each quantity's observed orders, and whether they can be read.

    The largest |error against the finest run| over the coarser cells at the default Courant
    number is set against the seed-to-seed scatter of the same quantity (:func:`seed_scatter`).
    ``observed``: :func:`orders` of ``rows`` where the caller has it already.
    """
    by_quantity = {s["quantity"]: s["scatter"] for s in scatter}
    out = []
    for q, order in (observed or orders(rows)).items():
        errors = [abs(r["error_vs_finest"]) for r in _cell_series(rows, q)[1] if math.isfinite(r["error_vs_finest"])]
        largest = max(errors) if errors else math.nan
        out.append({"quantity": q, "order_vs_finest": order["vs_finest"], "order_vs_law": order["vs_law"],
                    "largest_error_vs_finest": largest, "seed_scatter": by_quantity.get(q, math.nan),
                    "statement": order_statement(order["vs_finest"], largest, by_quantity.get(q))})
    return out


def seed_scatter(results: list[dict]) -> list[dict]:
    """Each quantity's difference between a second-seed run and the own-seed run at the same settings."""
    own = {(r["point"].scene, r["point"].dx_cm, r["point"].courant): r for r in results if r["point"].seed is None}
    rows = []
    for res in results:
        p = res["point"]
        base = own.get((p.scene, p.dx_cm, p.courant))
        if p.seed is None or base is None:
            continue
        for q, value in res["values"].items():
            rows.append({"quantity": q, "dx_cm": p.dx_cm, "seed_a": base["summary"]["seed"], "seed_b": p.seed,
                         "value_a": base["values"][q], "value_b": value, "scatter": abs(value - base["values"][q])})
    return rows


def run_row(res: dict) -> dict:
    """One row of ``runs.csv``: a run's settings, cost and the error indicators of its summary.json."""
    p, sm = res["point"], res["summary"]
    return {"run": p.name, "scene": p.scene, "dx_cm": p.dx_cm, "courant": p.courant, "seed": sm["seed"],
            "dt_s": sm["dt_s"], "steps": sm["steps"], "cells": sm["lattice_cells"][0] * sm["lattice_cells"][1],
            "wall_s": sm["wall_s"], "cpu_s": sm.get("cpu_s", math.nan), **sm["errors"]}


def plot(rows: list[dict], out: Path, clock: str = "cpu_s", scatter: list[dict] | None = None) -> Path:
    """``error_vs_runtime.png``: |error vs finest| / |finest value| against run time, log-log,
    one line per quantity over the cell sizes (crosses: other Courant numbers).

    ``clock`` is ``"cpu_s"`` (the CPU time of the 1-thread run: its wall time on an idle core,
    the default because the shared machine's load inflates wall time unevenly) or ``"wall_s"``.
    A dotted line marks a quantity's seed-to-seed scatter (from ``scatter``), on the same scale.
    Quantities with no nonzero error (the mass residual; a river quantity measured at one cell
    size only) have no line.
    """
    spread = {s["quantity"]: s["scatter"] for s in scatter or []}
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(7, 5))
    for q in dict.fromkeys(r["quantity"] for r in rows):
        sel = [r for r in rows if r["quantity"] == q]
        ref = next((r["value"] - r["error_vs_finest"] for r in sel if np.isfinite(r["value"])), math.nan)
        scale = abs(ref) if np.isfinite(ref) and ref != 0 else 1.0

        def pts(rs):
            good = [r for r in rs if np.isfinite(r["error_vs_finest"]) and r["error_vs_finest"] != 0]
            good.sort(key=lambda r: r[clock])
            return [r[clock] for r in good], [abs(r["error_vs_finest"]) / scale for r in good]

        x, y = pts([r for r in sel if r["courant"] == DEFAULT_COURANT])
        if not x:
            continue
        line, = ax.loglog(x, y, "o-", ms=4, label=q)
        if np.isfinite(spread.get(q, math.nan)) and spread[q] > 0:
            ax.axhline(spread[q] / scale, color=line.get_color(), ls=":", lw=0.8)
        xc, yc = pts([r for r in sel if r["courant"] != DEFAULT_COURANT])
        if xc:
            ax.loglog(xc, yc, "x", ms=6, color=line.get_color())
    ax.set_xlabel({"cpu_s": "CPU time of the run (s, 1 thread: its wall time on an idle core)",
                   "wall_s": "wall time of the run (s, 1 thread)"}[clock])
    ax.set_ylabel("|error vs finest run| / |finest value|")
    ax.set_title(f"one line per quantity over dx (courant {DEFAULT_COURANT:g}); x: other courant; "
                 "dotted: seed-to-seed scatter", fontsize=8)
    ax.legend(fontsize=6, loc="best")
    fig.tight_layout()
    path = Path(out) / "error_vs_runtime.png"
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def run_convergence(out: Path, points: list[Point] | None = None, scenes: dict | None = None,
                    threads: int | None = 1, progress=print) -> dict:
    """Run every point, write ``convergence.csv``, ``runs.csv``, ``seed_scatter.csv``, ``orders.csv``
    and the plot into ``out``.

    Returns ``{"rows", "orders", "order_rows", "scatter", "results"}``.
    """
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    points = points or plan()
    results = []
    for point in points:
        summary, folder = run_point(point, out, scenes, threads)
        res = {"point": point, "summary": summary, "values": measure(point, folder),
               "laws": laws(RunDir(folder).scene())}
        results.append(res)
        if progress:
            err = summary["errors"]
            progress(f"{point.name:26s} dt {summary['dt_s'] * 1e3:6.3f} ms, {summary['steps']:7d} steps, "
                     f"{summary['wall_s']:7.1f} s wall ({summary.get('cpu_s', math.nan):.1f} s CPU); cap hits/step {err['speed_cap_hits_per_step']:.2f}, "
                     f"slope violations {err['slope_violations']}")
    rows = table(results)
    write_csv(out / "convergence.csv", COLUMNS, rows)
    write_csv(out / "runs.csv", RUN_COLUMNS, [run_row(res) for res in results])
    scatter = seed_scatter(results)
    write_csv(out / "seed_scatter.csv", SCATTER_COLUMNS, scatter)
    observed = orders(rows)
    order_rows = order_table(rows, scatter, observed)
    write_csv(out / "orders.csv", ORDER_COLUMNS, order_rows)
    plot(rows, out, scatter=scatter)
    return {"rows": rows, "orders": observed, "order_rows": order_rows, "scatter": scatter, "results": results}


def report(result: dict) -> str:
    """The experiment as text: each quantity's values and errors by run, its observed orders,
    and the seed-to-seed scatter its errors are to be read against."""
    rows, scatter = result["rows"], {s["quantity"]: s for s in result["scatter"]}
    statements = {o["quantity"]: o["statement"] for o in result.get("order_rows", [])}
    lines = []
    for q, order in result["orders"].items():
        sc = scatter.get(q)
        lines.append(f"{q}: order vs finest {order['vs_finest']:.2f}, vs law {order['vs_law']:.2f}"
                     + (f"; seed scatter {sc['scatter']:.3g} at dx {sc['dx_cm']:g}" if sc else "")
                     + (f": {statements[q]}" if q in statements else ""))
        for r in sorted((r for r in rows if r["quantity"] == q), key=lambda r: (-r["dx_cm"], -r["courant"])):
            lines.append(f"  dx {r['dx_cm']:<6g} courant {r['courant']:<5g} dt {r['dt_s'] * 1e3:6.3f} ms "
                         f"wall {r['wall_s']:7.1f} s cpu {r['cpu_s']:7.1f} s  value {r['value']:10.4g}  vs finest {r['error_vs_finest']:+10.3g}"
                         f"  vs law {r['error_vs_law']:+10.3g}")
    return "\n".join(lines)
