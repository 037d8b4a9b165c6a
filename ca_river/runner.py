"""One run of a scene: the step loop, the time series, snapshots, the summary and progress."""

from __future__ import annotations

import json
import math
import sys
import time
from pathlib import Path

import numpy as np

from . import __version__
from .errors import SceneError
from .io import atomic_write_text, write_csv, write_json, write_npz
from .observables import apex_height_cm, footprint_radius_cm
from .params import make_params
from .scene import dumps_scene

TIMESERIES_COLUMNS = ["time_s", "mass_cm3", "mobile_cm3", "radius_cm", "apex_height_cm",
                      "injected_cm3", "outflow_cm3"]


def check_out_dir(out: Path, force: bool) -> None:
    """Refuse an output folder that cannot be written or already holds a complete run."""
    out = Path(out)
    if out.exists() and not out.is_dir():
        raise SceneError(f"--out {out} exists and is not a folder.")
    summary = out / "summary.json"
    if summary.exists() and not force:
        try:
            status = json.loads(summary.read_text()).get("status")
        except (OSError, ValueError):
            status = None
        if status == "complete":
            raise SceneError(f"--out {out} already holds a complete run; pass --force to overwrite it.")
    try:
        out.mkdir(parents=True, exist_ok=True)
        probe = out / ".write-test"
        probe.write_bytes(b"")
        probe.unlink()
    except OSError as exc:
        raise SceneError(f"--out {out} cannot be written: {exc.strerror or exc}.") from None


class Progress:
    """A one-line progress bar on stderr: simulated time, share done, time left."""

    def __init__(self, total_s: float, enabled: bool = True, stream=None):
        self.total = total_s
        self.enabled = enabled
        self.stream = stream or sys.stderr
        self.tty = hasattr(self.stream, "isatty") and self.stream.isatty()
        self.start = time.perf_counter()
        self.last_decile = -1

    def update(self, sim_s: float) -> None:
        if not self.enabled or self.total <= 0:
            return
        frac = min(sim_s / self.total, 1.0)
        elapsed = time.perf_counter() - self.start
        left = elapsed / frac - elapsed if frac > 0 else float("nan")
        bar = "#" * int(frac * 30)
        line = f"t = {sim_s:8.2f} / {self.total:g} s [{bar:<30}] {frac * 100:5.1f} %  wall {elapsed:6.1f} s, left ~{left:6.1f} s"
        if self.tty:
            self.stream.write("\r" + line)
            if frac >= 1.0:
                self.stream.write("\n")
            self.stream.flush()
        else:
            decile = int(frac * 10)
            if decile != self.last_decile:
                self.last_decile = decile
                self.stream.write(line + "\n")
                self.stream.flush()


def run_scene(scene: dict, out: Path, *, arch: str = "cpu", threads: int | None = None,
              gif: bool = False, force: bool = False, progress: bool = True) -> dict:
    """Run a resolved scene and write its outputs into ``out``; return the summary.

    Examples
    --------
    >>> import tempfile
    >>> from ca_river.scene import load_scene
    >>> scene, _ = load_scene("bcii", ["run.duration_s=0.2", "lattice.size_cm=2"])
    >>> summary = run_scene(scene, tempfile.mkdtemp(), progress=False)
    >>> summary["status"], summary["mass"]["residual_cm3"]
    ('complete', 0.0)
    """
    from .engine import Engine, init_taichi

    out = Path(out)
    check_out_dir(out, force)
    params = make_params(scene)
    atomic_write_text(out / "scene.toml", dumps_scene(scene))
    wall0 = time.perf_counter()
    arch_used = init_taichi(arch, threads)
    engine = Engine(params)

    run = scene["run"]
    dt = params.dt_s
    total_steps = int(math.ceil(run["duration_s"] / dt - 1e-9))
    sample_steps = max(1, int(round(run["sample_every_s"] / dt)))
    snap_steps = max(1, int(round(run["snapshot_every_s"] / dt)))
    rows: list[dict] = []
    snaps_dir = out / "snapshots"
    bar = Progress(total_steps * dt, enabled=progress)

    def record(step: int) -> None:
        st = engine.state()
        static_cm = st["static"] * params.q_cm
        mobile_q = int(st["mobile"].sum(dtype=np.int64))
        on_q = int(st["static"].sum(dtype=np.int64)) + mobile_q
        injected, outflow = engine.counters()
        if step % sample_steps == 0 or step == total_steps:
            rows.append({
                "time_s": step * dt,
                "mass_cm3": params.quanta_to_cm3(on_q),
                "mobile_cm3": params.quanta_to_cm3(mobile_q),
                "radius_cm": footprint_radius_cm(static_cm, params.dx_cm),
                "apex_height_cm": apex_height_cm(static_cm),
                "injected_cm3": params.quanta_to_cm3(injected),
                "outflow_cm3": params.quanta_to_cm3(outflow),
            })
        if step % snap_steps == 0 or step == total_steps:
            write_npz(snaps_dir / f"snap_{step:09d}.npz", static_cm=static_cm.astype(np.float32),
                      mobile_cm=(st["mobile"] * params.q_cm).astype(np.float32),
                      time_s=np.float64(step * dt), dx_cm=np.float64(params.dx_cm))

    record(0)
    step = 0
    while step < total_steps:
        nxt = min(total_steps, (step // sample_steps + 1) * sample_steps, (step // snap_steps + 1) * snap_steps)
        engine.advance(nxt - step)
        step = nxt
        record(step)
        bar.update(step * dt)
    write_csv(out / "timeseries.csv", TIMESERIES_COLUMNS, rows)

    balance = engine.mass_balance()
    summary = {
        "version": __version__,
        "status": "complete",
        "arch": "cpu" if arch_used in ("x64", "arm64") else arch_used,
        "arch_detail": arch_used,
        "threads": threads or 0,
        "seed": run["seed"],
        "steps": total_steps,
        "sim_time_s": total_steps * dt,
        "wall_s": time.perf_counter() - wall0,
        "dt_s": dt,
        "dx_cm": params.dx_cm,
        "lattice_cells": [params.nx, params.ny],
        "height_quantum_cm": params.q_cm,
        "mass": {
            "injected_cm3": params.quanta_to_cm3(balance["injected"]),
            "on_lattice_cm3": params.quanta_to_cm3(balance["on_lattice"]),
            "outflow_cm3": params.quanta_to_cm3(balance["outflow"]),
            "residual_cm3": params.quanta_to_cm3(balance["residual"]),
            "quanta": balance,
        },
        "final": {k: rows[-1][k] for k in ("radius_cm", "apex_height_cm", "mobile_cm3")},
    }
    if gif:
        from .render import render_run
        summary["gif"] = str(render_run(out))
    write_json(out / "summary.json", summary)
    return summary
