"""One run of a scene: the step loop, the time series, snapshots, the summary and progress."""

from __future__ import annotations

import contextlib
import math
import os
import shutil
import signal
import sys
import threading
import time
import tomllib
from pathlib import Path

import numpy as np

from ca_river import __version__
from ca_river.errors import SceneError
from ca_river.running.invariants import InvariantViolation, SpeedCapMonitor, check_state
from ca_river.running.io import atomic_write_text, write_csv, write_json, write_npz
from ca_river.observe.segregation import snapshot_fields
from ca_river.running.observers import Sample, observers_for
from ca_river.running.rundir import RunDir
from ca_river.model.generation import GENERATION, describe
from ca_river.model.params import make_params
from ca_river.model.scene import dumps_scene

#: Speed-cap hits per step above which a run is flagged: well-behaved runs show at most
#: about 0.3, runs in the flight counter's fast state (rules.impact_zone = false) 1-8 (docs/model.md; the
#: default stirred jet cells have none).
SPEED_CAP_WARNING = 0.5


def unresolved_jet(scene: dict) -> str:
    """The warning for a jet that lands on one cell: it bounces no grain anywhere (docs/model.md)."""
    return (f"the jet (source.jet_radius_cm = {scene['source']['jet_radius_cm']:g}) lands on one cell of "
            f"lattice.dx_cm = {scene['lattice']['dx_cm']:g}, the impact point itself, so no grain bounces off it "
            "and no crater forms: the revolving river was seen only with the jet over 4 cells or more "
            "(lattice.dx_cm at most about 0.14 cm at the default jet; docs/model.md, 'The one model of session 8').")


def check_out_dir(out: Path, force: bool = False, resume: bool = False) -> None:
    """Refuse an output folder that cannot be written or already holds a run.

    A complete run is overwritten only with ``force``; an unfinished one (it has a
    checkpoint) is continued with ``resume`` or restarted with ``force``.
    """
    out = Path(out)
    if out.exists() and not out.is_dir():
        raise SceneError(f"--out {out} exists and is not a folder.")
    run = RunDir(out)
    status = run.status()
    if resume:
        if not out.exists():
            raise SceneError(f"--resume {out}: no such folder.")
        if not run.has_checkpoint():
            raise SceneError(f"--resume {out}: there is no {RunDir.CHECKPOINT} to continue from.")
        if status == "complete":
            raise SceneError(f"--resume {out}: that run is already complete.")
    elif not force:
        if status == "complete":
            raise SceneError(f"--out {out} already holds a complete run; pass --force to overwrite it.")
        if run.has_checkpoint():
            raise SceneError(f"--out {out} holds an unfinished run; pass --resume to continue it or --force to start over.")
    try:
        out.mkdir(parents=True, exist_ok=True)
        probe = out / ".write-test"
        probe.write_bytes(b"")
        probe.unlink()
    except OSError as exc:
        raise SceneError(f"--out {out} cannot be written: {exc.strerror or exc}.") from None


def check_disk_space(out: Path, need_bytes: int) -> None:
    """Refuse, before the run starts, a folder whose disk cannot hold the run's outputs."""
    try:
        free = shutil.disk_usage(out).free
    except OSError:
        return
    if need_bytes > free:
        raise SceneError(f"--out {out}: the run needs about {need_bytes / 2**20:.0f} MiB but its disk has "
                         f"{free / 2**20:.0f} MiB free.")


class Progress:
    """Progress of a run on stderr, drawn by tqdm: simulated seconds done of the total, the
    wall time, the rate and the time left.

    The rate and the time left count from the first :meth:`update`, that is after the first
    chunk of steps, which holds the step's compile (the warm-up), and only the simulated
    time this process ran (a resumed run starts at its checkpoint's time). On a terminal the
    bar redraws in place; off one (a log file, a pipe) a plain line is written every
    ``every_s`` wall seconds and at the end. :meth:`stage` writes a line of its own (the
    compile, the outputs, the GIF) and :meth:`close` ends the bar's line, so a message after
    it (Ctrl-C) starts on a line of its own.
    """

    def __init__(self, total_s: float, enabled: bool = True, stream=None, every_s: float = 5.0):
        self.total = float(total_s)
        self.enabled = enabled and self.total > 0
        self.stream = stream or sys.stderr
        self.tty = hasattr(self.stream, "isatty") and self.stream.isatty()
        self.every_s = every_s
        self.bar = None            # the tqdm bar on a terminal, from the first update
        self.start = None          # wall clock and simulated time of the first update
        self.start_sim = 0.0
        self.last_line = -math.inf
        self.last_sim = None

    def stage(self, text: str) -> None:
        """One line naming what the run does now (the bar's line, if any, is ended first)."""
        if not self.enabled:
            return
        self.close()
        self.stream.write(f"ca-river: {text}\n")
        self.stream.flush()

    def update(self, sim_s: float) -> None:
        if not self.enabled:
            return
        sim_s = min(float(sim_s), self.total)
        now = time.perf_counter()
        self.last_sim = sim_s
        if self.start is None:            # the warm-up is over: rates count from here
            self.start, self.start_sim = now, sim_s
            if self.tty:
                from tqdm import tqdm

                self.bar = tqdm(total=self.total, initial=sim_s, file=self.stream, unit=" sim s",
                                ncols=self._columns(), nrows=50, mininterval=0.5, leave=True,
                                bar_format="t = {n:.1f} / {total:.1f} s |{bar}| {percentage:3.0f} % "
                                           "[wall {elapsed}, left ~{remaining}, {rate_fmt}]")
            else:
                self._line(now, sim_s)
            return
        if self.bar is not None:
            self.bar.update(sim_s - self.bar.n)
        elif now - self.last_line >= self.every_s or sim_s >= self.total:
            self._line(now, sim_s)

    def _columns(self) -> int:
        """The terminal's width (100 where it reports none, e.g. a fresh pseudo-terminal)."""
        try:
            return os.get_terminal_size(self.stream.fileno()).columns or 100
        except (OSError, AttributeError, ValueError):
            return 100

    def _line(self, now: float, sim_s: float) -> None:
        from tqdm import tqdm

        self.last_line = now
        meter = tqdm.format_meter(sim_s, self.total, now - self.start, unit=" sim s", initial=self.start_sim,
                                  bar_format="t = {n:.1f} / {total:.1f} s, {percentage:3.0f} % "
                                             "[wall {elapsed}, left ~{remaining}, {rate_fmt}]")
        self.stream.write(meter + "\n")
        self.stream.flush()

    def close(self) -> None:
        """End the bar's line (idempotent)."""
        if self.bar is not None:
            self.bar.close()
            self.bar = None


#: Exit status for each signal that stops a run at a step boundary.
SIGNAL_EXIT = {signal.SIGINT: 130, signal.SIGTERM: 143}


class RunInterrupted(Exception):
    """A run stopped by a signal after writing its checkpoint; ``exit_status`` is 130 or 143."""

    def __init__(self, exit_status: int):
        super().__init__(f"interrupted (exit {exit_status})")
        self.exit_status = exit_status


class _StopFlag:
    """Turns SIGINT / SIGTERM into a flag the step loop checks at step boundaries."""

    def __init__(self):
        self.signum = None
        self._old = {}

    def __enter__(self):
        if threading.current_thread() is threading.main_thread():
            for sig in SIGNAL_EXIT:
                self._old[sig] = signal.signal(sig, self._handle)
        return self

    def _handle(self, signum, frame):
        self.signum = signum

    def __exit__(self, *exc):
        for sig, old in self._old.items():
            signal.signal(sig, old)


def run_scene(scene: dict, out: Path, *, arch: str = "cpu", threads: int | None = None,
              gif: bool = False, force: bool = False, progress: bool = True) -> dict:
    """Run a resolved scene and write its outputs into ``out``; return the summary.

    Raises :class:`RunInterrupted` after a checkpoint when SIGINT or SIGTERM arrives.

    Examples
    --------
    >>> import tempfile
    >>> from ca_river.model.scene import load_scene
    >>> scene, _ = load_scene("bcii", ["run.duration_s=0.2", "lattice.size_cm=2"])
    >>> summary = run_scene(scene, tempfile.mkdtemp(), progress=False)
    >>> summary["status"], summary["mass"]["residual_cm3"]
    ('complete', 0.0)
    """
    out = Path(out)
    check_out_dir(out, force=force)
    # a forced restart must not leave the old run's files among the new ones
    for path in RunDir(out).outputs():
        path.unlink(missing_ok=True)
    return _Run(scene, out, arch, threads, gif, progress).execute()


def resume_run(out: Path, *, arch: str = "cpu", threads: int | None = None, gif: bool = False,
               progress: bool = True) -> dict:
    """Continue the run in ``out`` from its checkpoint; the result is bit-identical to an uninterrupted run."""
    out = Path(out)
    check_out_dir(out, resume=True)
    folder = RunDir(out)
    run = _Run(folder.scene(), out, arch, threads, gif, progress)
    run.restore(folder.checkpoint())
    return run.execute()


class _Run:
    """The step loop of one run, its outputs, and its checkpoints."""

    def __init__(self, scene, out, arch, threads, gif, progress):
        from ca_river.model.engine import Engine, init_taichi

        self.scene, self.out, self.threads, self.gif = scene, out, threads, gif
        self.folder = RunDir(out)
        self.params = params = make_params(scene)
        run = scene["run"]
        dt = params.dt_s
        self.total_steps = int(math.ceil(run["duration_s"] / dt - 1e-9))
        self.sample_steps = max(1, int(round(run["sample_every_s"] / dt)))
        self.snap_steps = max(1, int(round(run["snapshot_every_s"] / dt)))
        self.ckpt_steps = max(1, int(round(run["checkpoint_every_s"] / dt)))
        snaps = self.total_steps // self.snap_steps + 2
        cells = params.nx * params.ny
        check_disk_space(out, snaps * cells * 8 + 3 * cells * 20 + (2 << 20))
        self.scene_text = dumps_scene(scene)
        atomic_write_text(self.folder.scene_path, self.scene_text)
        self.wall0 = time.perf_counter()
        self.wall_before = 0.0
        self.cpu0 = time.process_time()     # CPU time of this process (all its threads)
        self.cpu_before = 0.0
        self.arch_used = init_taichi(arch, threads)
        self.engine = Engine(params)
        self.cap_monitor = SpeedCapMonitor(scene, params)
        self.rows: list[dict] = []
        self.step = 0
        self.observers = observers_for(scene, params)
        self.columns = [c for obs in self.observers for c in obs.columns]
        self.progress = Progress(self.total_steps * dt, enabled=progress)
        on_cpu = self.arch_used in ("x64", "arm64")
        where = f"the CPU, {self.threads_used()} threads" if on_cpu else self.arch_used
        self.progress.stage(f"{run['duration_s']:g} s to simulate in {self.total_steps} steps of {dt * 1e3:.3g} ms "
                            f"on {where}; the first steps compile the kernels")

    def threads_used(self) -> int:
        """The CPU threads Taichi runs with (its default is every core)."""
        import taichi as ti

        return int(self.threads or ti.lang.impl.current_cfg().cpu_max_num_threads or os.cpu_count() or 1)

    # -- checkpoints --------------------------------------------------------------
    def checkpoint(self) -> None:
        state = self.engine.state()
        injected, outflow = self.engine.counters()
        table = np.array([[row[c] for c in self.columns] for row in self.rows], dtype=np.float64)
        self.write_timeseries()
        remembered = {k: v for obs in self.observers for k, v in obs.checkpoint().items()}
        if self.engine.use_species:   # grains.two_sizes: the coarse counters, so a resumed run balances too
            remembered.update(zip(("coarse_injected", "coarse_outflow"), map(np.int64, self.engine.coarse_counters())))
        write_npz(self.folder.checkpoint_path, step=np.int64(self.step), injected=np.int64(injected),
                  outflow=np.int64(outflow), speed_cap_hits=np.int64(self.engine.speed_cap_hits()),
                  rows=table.reshape(-1, len(self.columns)), scene_toml=np.array(self.scene_text),
                  model_generation=np.int64(GENERATION),
                  wall_s=np.float64(self.wall_before + time.perf_counter() - self.wall0),
                  cpu_s=np.float64(self.cpu_before + time.process_time() - self.cpu0),
                  **remembered, **self.cap_monitor.remembered(), **{f"state_{k}": v for k, v in state.items()})

    def restore(self, ckpt: dict) -> None:
        # the values, not the text: the keys' comments may have changed with the package
        if tomllib.loads(str(ckpt["scene_toml"])) != tomllib.loads(self.scene_text):
            raise SceneError(f"--resume {self.out}: {RunDir.SCENE} no longer matches the checkpoint.")
        written_on = int(ckpt["model_generation"]) if "model_generation" in ckpt else None
        if written_on != GENERATION:
            raise SceneError(f"--resume {self.out}: the checkpoint was written on {describe(written_on)} of the rules, "
                             f"this code is generation {GENERATION}, so the run would not continue the same model; "
                             "start it again with --force.")
        self.engine.load_state({k[6:]: v for k, v in ckpt.items() if k.startswith("state_")})
        self.engine.set_counters(int(ckpt["injected"]), int(ckpt["outflow"]))
        self.engine.set_speed_cap_hits(int(ckpt.get("speed_cap_hits", 0)))
        self.cap_monitor.restore(ckpt)
        if self.engine.use_species:
            self.engine.set_coarse_counters(int(ckpt.get("coarse_injected", 0)), int(ckpt.get("coarse_outflow", 0)))
        self.step = int(ckpt["step"])
        self.engine.step_count = self.step
        self.rows = [dict(zip(self.columns, map(float, r))) for r in ckpt["rows"]]
        for obs in self.observers:
            obs.restore(ckpt, self.rows)
        self.wall_before = float(ckpt["wall_s"])
        self.cpu_before = float(ckpt.get("cpu_s", 0.0))

    # -- samples --------------------------------------------------------------------
    def record(self) -> None:
        p, step, st = self.params, self.step, self.engine.state()
        static_cm, mobile_cm = st["static"] * p.q_cm, st["mobile"] * p.q_cm
        if step % self.sample_steps == 0 or step == self.total_steps:
            self.check_invariants(st)
            injected, outflow = self.engine.counters()
            sample = Sample(step * p.dt_s, st, injected, outflow, static_cm, mobile_cm)
            row: dict = {}
            for obs in self.observers:    # each one sees the columns of those before it
                row.update(obs.sample(sample, row))
            self.rows.append(row)
        if step % self.snap_steps == 0 or step == self.total_steps:
            write_npz(self.folder.snapshot_path(step), static_cm=static_cm.astype(np.float32),
                      mobile_cm=mobile_cm.astype(np.float32),
                      time_s=np.float64(step * p.dt_s), dx_cm=np.float64(p.dx_cm), **snapshot_fields(p, st))

    def check_invariants(self, state: dict) -> None:
        """The invariants of :mod:`ca_river.running.invariants` on this sample's state, and its speed-cap
        check (:class:`~ca_river.running.invariants.SpeedCapMonitor`); on a violation
        the run stops at once: a checkpoint (the state to inspect), a summary marked ``"failed"``
        with the sentence, and :class:`InvariantViolation` (exit status 3)."""
        try:
            check_state(self.scene, self.params, state, self.step * self.params.dt_s, self.engine.counters())
            self.cap_monitor.check(self.engine.speed_cap_hits(), self.step, state["mobile"])
        except InvariantViolation as violation:
            if not self.rows:
                self.rows.append({c: float("nan") for c in self.columns})
            self.checkpoint()
            summary = self.summary("failed")
            summary["failure"] = violation.message
            summary["failure_invariant"] = violation.invariant
            write_json(self.folder.summary_path, summary)
            raise

    def write_timeseries(self) -> None:
        """The sampled columns, then those the observers derive from the whole history."""
        columns, rows = list(self.columns), [dict(row) for row in self.rows]
        for obs in self.observers:
            for name, values in obs.derive(self.rows).items():
                for row, value in zip(rows, values):
                    row[name] = value
            columns += obs.derived_columns
        write_csv(self.folder.timeseries_path, columns, rows)

    # -- the loop ---------------------------------------------------------------------
    def execute(self) -> dict:
        if self.step == 0:
            self.record()
            self.checkpoint()
        with _StopFlag() as stop, contextlib.closing(self.progress):
            while self.step < self.total_steps:
                nxt = min(self.total_steps, *((self.step // n + 1) * n for n in
                                              (self.sample_steps, self.snap_steps, self.ckpt_steps)))
                self.engine.advance(nxt - self.step)
                self.step = nxt
                self.record()
                if self.step % self.ckpt_steps == 0 and self.step < self.total_steps:
                    self.checkpoint()
                self.progress.update(self.step * self.params.dt_s)
                if stop.signum is not None:
                    self.checkpoint()
                    write_json(self.folder.summary_path, self.summary("interrupted"))
                    raise RunInterrupted(SIGNAL_EXIT[stop.signum])
        self.progress.stage("writing timeseries.csv and summary.json")
        self.write_timeseries()
        summary = self.summary("complete")
        for obs in self.observers:
            obs.finish(self.folder, self.rows, summary)
        if self.gif:
            from ca_river.running.render import render_run

            summary["gif"] = str(render_run(self.out, progress=self.progress.enabled))
        write_json(self.folder.summary_path, summary)
        self.folder.checkpoint_path.unlink(missing_ok=True)
        return summary

    def error_indicators(self, balance: dict) -> dict:
        """The run's own numerical error indicators (the ``errors`` block of summary.json).

        - ``mass_residual_cm3``: injected - on lattice - outflow (exact integer bookkeeping: 0);
        - ``speed_cap_hits``: cell-steps where gravity would have pushed a layer past ``vmax``
          (more than ``numerics.courant`` cells a step) and the cap held it there, counted in the
          kernel; ``speed_cap_hits_per_step`` is that per step, and
          ``speed_cap_hits_per_step_after_start_up`` per step after the pour's first
          :data:`~ca_river.running.invariants.START_UP_S` (None for a shorter run);
        - ``max_static_slope_deg`` and ``slope_violations``: the steepest static slope at the last
          step and how many static cells are steeper than their own Phi0 there. While the funnel
          still pours, cells above Phi0 are failing cells about to release (a few are expected);
          on a pile that has come to rest the count must be 0;
        - ``warnings``: sentences about indicators outside their normal range (the command line
          prints them), e.g. speed-cap hits above :data:`SPEED_CAP_WARNING` per step after the start-up.
        """
        from ca_river.experiments.stability import max_static_slope

        p = self.params
        slope_deg, above = max_static_slope(self.engine)
        hits = self.engine.speed_cap_hits()
        per_step = hits / self.step if self.step else 0.0
        after = self.cap_monitor.rate_after_start_up(hits, self.step)
        warnings = []
        if after is not None and after > SPEED_CAP_WARNING:
            from ca_river.running.invariants import START_UP_S, speed_cap_causes

            warnings.append(
                f"the speed cap bound {after:.2f} times per step after the pour's first {START_UP_S:g} s (at most "
                f"about 0.3 in well-behaved runs), which flattens the flank, so results are suspect; likely because "
                f"{'; '.join(speed_cap_causes(self.scene, p))}.")
        if (p.saltation or p.impact_zone) and len(p.jet_cells) == 1:
            warnings.append(unresolved_jet(self.scene))
        return {"mass_residual_cm3": p.quanta_to_cm3(balance["residual"]),
                "speed_cap_hits": hits,
                "speed_cap_hits_per_step": per_step,
                "speed_cap_hits_per_step_after_start_up": after,
                "max_static_slope_deg": slope_deg,
                "slope_violations": above,
                "warnings": warnings}

    def summary(self, status: str) -> dict:
        p, balance = self.params, self.engine.mass_balance()
        last = self.rows[-1]
        return {
            "version": __version__,
            "model_generation": GENERATION,
            "status": status,
            "arch": "cpu" if self.arch_used in ("x64", "arm64") else self.arch_used,
            "arch_detail": self.arch_used,
            "threads": self.threads_used(),
            "taichi": _taichi_version(),
            "taichi_ir_optimised": _ir_optimised(),
            "seed": self.scene["run"]["seed"],
            "steps": self.step,
            "sim_time_s": self.step * p.dt_s,
            "wall_s": self.wall_before + time.perf_counter() - self.wall0,
            "cpu_s": self.cpu_before + time.process_time() - self.cpu0,
            "dt_s": p.dt_s,
            "dx_cm": p.dx_cm,
            "lattice_cells": [p.nx, p.ny],
            "height_quantum_cm": p.q_cm,
            "mass": {
                "injected_cm3": p.quanta_to_cm3(balance["injected"]),
                "on_lattice_cm3": p.quanta_to_cm3(balance["on_lattice"]),
                "outflow_cm3": p.quanta_to_cm3(balance["outflow"]),
                "residual_cm3": p.quanta_to_cm3(balance["residual"]),
                "quanta": balance,
            },
            "final": {k: last[k] for k in ("radius_cm", "apex_height_cm", "mobile_cm3")},
            "errors": self.error_indicators(balance),
            **{k: v for obs in self.observers for k, v in obs.summary(self.rows).items()},
        }


def _taichi_version() -> str:
    import taichi as ti

    return ".".join(str(part) for part in ti.__version__)


def _ir_optimised() -> bool:
    from ca_river.model.engine import ir_optimised

    return ir_optimised()
