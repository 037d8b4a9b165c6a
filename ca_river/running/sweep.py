"""Sweeps: a base scene, fixed overrides, and lists of values whose cartesian product is run.

A sweep file (TOML, data only)::

    scene = "bcii"                      # a built-in scene or a path
    [set]
    "run.duration_s" = 600
    [values]
    "source.flux_cm3_s" = [0.2, 0.5, 1.0]
    "run.seed" = [1, 2, 3]

``ca-river sweep FILE --out DIR`` runs every point in its own folder ``DIR/runs/NNNN``
(each one an ordinary run, in its own process) and keeps ``DIR/results.csv``: one row
per finished point, the whole file replaced atomically after each, so a killed sweep
never leaves half a row. ``--resume`` skips finished points and continues or reruns
unfinished ones; the same points and seeds give the same numbers on either executor.

Examples
--------
>>> import tempfile, pathlib
>>> path = pathlib.Path(tempfile.mkdtemp()) / "s.toml"
>>> _ = path.write_text('scene = "bcii"\\n[values]\\n"run.seed" = [1, 2]\\n"source.flux_cm3_s" = [0.2]\\n')
>>> sweep = load_sweep(path)
>>> [p for p in sweep.points]
[{'run.seed': 1, 'source.flux_cm3_s': 0.2}, {'run.seed': 2, 'source.flux_cm3_s': 0.2}]
"""

from __future__ import annotations

import itertools
import os
import subprocess
import sys
import time
from concurrent.futures import ThreadPoolExecutor, as_completed
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from ca_river.errors import SceneError
from ca_river.model.generation import GENERATION, HISTORY, describe
from ca_river.running.io import atomic_write_text, write_csv, write_json
from ca_river.running.rundir import RunDir
from ca_river.model.scene import _toml_value, check_value, dumps_scene, load_scene, read_toml

#: Numbers of a run's summary.json copied into results.csv.
HEADLINE = ["status", "steps", "sim_time_s", "wall_s", "radius_cm", "mass_residual_cm3", "river_turns_after_onset",
            "river_direction", "x_ci_cm"]
MAX_POINTS = 100_000


@dataclass
class Sweep:
    """A parsed, validated sweep: its base scene, fixed overrides and points."""

    scene: str
    fixed: dict[str, Any]
    values: dict[str, list]

    @property
    def keys(self) -> list[str]:
        return list(self.values)

    @property
    def points(self) -> list[dict[str, Any]]:
        return [dict(zip(self.values, combo)) for combo in itertools.product(*self.values.values())]

    def scene_for(self, point: dict[str, Any]) -> dict:
        sets = [f"{k}={_toml_value(v)}" for k, v in {**self.fixed, **point}.items()]
        return load_scene(self.scene, sets)[0]


def load_sweep(path: str | Path, base_dir: Path | None = None) -> Sweep:
    """Read and validate a sweep file; every point's scene is resolved (and so checked) here."""
    doc = read_toml(Path(path), "sweep")
    unknown = sorted(set(doc) - {"scene", "set", "values", "description"})
    if unknown:
        raise SceneError(f"unknown key {unknown[0]!r} in sweep file {path}; a sweep has scene, [set] and [values].")
    scene = doc.get("scene", "bcii")
    if not isinstance(scene, str) or not scene:
        raise SceneError(f"'scene' in sweep file {path} must be a scene name or path, not {scene!r}.")
    scene_path = Path(scene)
    if not scene_path.is_absolute() and (Path(path).parent / scene_path).is_file():
        scene = str(Path(path).parent / scene_path)
    fixed, values = doc.get("set", {}), doc.get("values", {})
    for name, table in (("set", fixed), ("values", values)):
        if not isinstance(table, dict):
            raise SceneError(f"[{name}] in sweep file {path} must be a table of scene keys.")
    for key, value in fixed.items():
        check_value(key, value)
    count = 1
    for key, listed in values.items():
        if not isinstance(listed, list) or not listed:
            raise SceneError(f"[values] {key!r} in sweep file {path} must be a non-empty list of values.")
        for value in listed:
            check_value(key, value)
        if key in fixed:
            raise SceneError(f"{key!r} is both fixed in [set] and swept in [values] of sweep file {path}.")
        count *= len(listed)
        if count > MAX_POINTS:
            raise SceneError(f"sweep file {path} has more than {MAX_POINTS} points.")
    sweep = Sweep(scene, dict(fixed), {k: list(v) for k, v in values.items()})
    for point in sweep.points:
        sweep.scene_for(point)
    return sweep


def _run_point(scene_file: str, run_dir: str, threads: int, resume: bool) -> int:
    """Run one point in its own process (one Taichi runtime per process); return its exit status."""
    cmd = [sys.executable, "-m", "ca_river.cli", "run", "--quiet", "--threads", str(threads)]
    cmd += ["--resume", run_dir] if resume else [scene_file, "--out", run_dir, "--force"]
    env = dict(os.environ, TI_SKIP_VERSION_CHECK="ON")
    return subprocess.run(cmd, env=env, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE).returncode


def _row(sweep: Sweep, point: dict, run_dir: Path) -> dict:
    row = {k: point[k] for k in sweep.keys}
    row["run_dir"] = str(run_dir)
    try:
        s = RunDir(run_dir).summary()
    except (OSError, ValueError):
        s = {}
    river = s.get("river", {})
    row.update(status=s.get("status", "failed"), steps=s.get("steps", ""), sim_time_s=s.get("sim_time_s", ""),
               wall_s=s.get("wall_s", ""), radius_cm=s.get("final", {}).get("radius_cm", ""),
               mass_residual_cm3=s.get("mass", {}).get("residual_cm3", ""),
               river_turns_after_onset=river.get("turns_after_onset", ""), river_direction=river.get("direction", ""),
               x_ci_cm=s.get("hele_shaw", {}).get("x_ci_cm", ""))
    return row


def _check_same_scene(run_dir: Path, scene: dict, point: dict) -> None:
    """Refuse to resume into a run folder that ran another scene (a sweep file changed since) or
    on another generation of the rules (the code changed since)."""
    run = RunDir(run_dir)
    if run.scene_text() is None:
        return
    if run.status() is not None:
        ran_on = run.summary().get("model_generation")
        if ran_on != GENERATION:
            raise SceneError(
                f"--resume: {run_dir} ran on {describe(ran_on)} of the rules, this code is generation {GENERATION} "
                f"({HISTORY[GENERATION]}): its numbers would not be this model's; use a new --out or --force "
                "to start over.")
    ran = run.scene()
    for section, keys in scene.items():
        if not isinstance(keys, dict):
            continue
        for key, value in keys.items():
            if ran.get(section, {}).get(key) != value:
                raise SceneError(
                    f"--resume: {run_dir} ran {section}.{key} = {ran.get(section, {}).get(key)!r}, but point {point} "
                    f"of the sweep has {value!r}: the sweep file changed; use a new --out or --force to start over.")


def run_sweep(sweep: Sweep, out: Path, *, executor: str = "local", workers: int | None = None,
              scheduler: str | None = None, resume: bool = False, force: bool = False,
              progress: bool = True) -> list[dict]:
    """Run every point of ``sweep`` into ``out``; return the rows of ``results.csv``."""
    out = Path(out)
    results = out / "results.csv"
    if results.exists() and not (resume or force):
        raise SceneError(f"--out {out} already holds a sweep; pass --resume to continue it or --force to start over.")
    points = sweep.points
    scenes = [sweep.scene_for(point) for point in points]   # a bad point is refused before anything is written
    if resume:
        for index, scene in enumerate(scenes):
            _check_same_scene(out / "runs" / f"{index:04d}", scene, points[index])
    try:
        (out / "points").mkdir(parents=True, exist_ok=True)
        (out / "runs").mkdir(exist_ok=True)
    except OSError as exc:
        raise SceneError(f"--out {out} cannot be written: {exc.strerror or exc}.") from None
    todo = []
    rows: dict[int, dict] = {}
    for index, point in enumerate(points):
        run_dir = out / "runs" / f"{index:04d}"
        scene_file = out / "points" / f"{index:04d}.toml"
        if resume and RunDir(run_dir).status() == "complete":
            rows[index] = _row(sweep, point, run_dir)
            continue
        atomic_write_text(scene_file, dumps_scene(scenes[index]))
        unfinished = resume and RunDir(run_dir).has_checkpoint()
        todo.append((index, point, str(scene_file), str(run_dir), unfinished))
    write_json(out / "sweep.json", {"scene": sweep.scene, "set": sweep.fixed, "values": sweep.values,
                                    "points": len(points)})
    columns = sweep.keys + ["run_dir"] + HEADLINE
    write_csv(results, columns, [rows[i] for i in sorted(rows)])
    cores = os.cpu_count() or 1
    workers = max(1, min(workers or cores, len(todo) or 1))
    threads = max(1, cores // workers)
    bar = _PointBar(len(points), len(rows), progress)

    def finished(index, point, run_dir):
        rows[index] = _row(sweep, point, Path(run_dir))
        write_csv(results, columns, [rows[i] for i in sorted(rows)])
        bar.update()

    jobs = [(s, r, threads, u) for _, _, s, r, u in todo]
    if executor == "local":
        with ThreadPoolExecutor(max_workers=workers) as pool:
            futures = {pool.submit(_run_point, *job): item for job, item in zip(jobs, todo)}
            for fut in as_completed(futures):
                index, point, _, run_dir, _ = futures[fut]
                fut.result()
                finished(index, point, run_dir)
    elif executor == "dask":
        try:
            from dask.distributed import Client, LocalCluster, as_completed as dask_completed
        except ImportError:
            raise SceneError("--executor dask needs dask.distributed: pip install 'ca_river[cluster]'.") from None
        cluster = None
        if scheduler:
            client = Client(scheduler)
        else:
            cluster = LocalCluster(n_workers=workers, threads_per_worker=1, processes=True, dashboard_address=None)
            client = Client(cluster)
        try:
            futures = {client.submit(_run_point, *job, pure=False): item for job, item in zip(jobs, todo)}
            back = {fut.key: item for fut, item in futures.items()}
            for fut in dask_completed(list(futures)):
                index, point, _, run_dir, _ = back[fut.key]
                fut.result()
                finished(index, point, run_dir)
        finally:
            client.close()
            if cluster is not None:
                cluster.close()
    else:
        raise SceneError(f"--executor must be local or dask, not {executor!r}.")
    return [rows[i] for i in sorted(rows)]


class _PointBar:
    """Progress over points, with an estimate of the time left."""

    def __init__(self, total: int, done: int, enabled: bool):
        self.total, self.done, self.start_done = total, done, done
        self.enabled = enabled
        self.t0 = time.perf_counter()

    def update(self) -> None:
        self.done += 1
        if not self.enabled:
            return
        elapsed = time.perf_counter() - self.t0
        ran = self.done - self.start_done
        left = elapsed / ran * (self.total - self.done) if ran else float("nan")
        bar = "#" * int(30 * self.done / max(self.total, 1))
        print(f"points {self.done}/{self.total} [{bar:<30}] wall {elapsed:6.1f} s, left ~{left:6.1f} s",
              file=sys.stderr, flush=True)
