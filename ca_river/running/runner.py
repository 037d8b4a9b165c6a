"""One run of a scene: the step loop, the time series, snapshots, the summary and progress."""

from __future__ import annotations

import json
import math
import shutil
import signal
import sys
import threading
import time
from pathlib import Path

import numpy as np

from ca_river import __version__
from ca_river.errors import SceneError
from ca_river.running.io import atomic_write_text, read_npz, write_csv, write_json, write_npz
from ca_river.observe.observables import apex_height_cm, footprint_radius_cm, impact_centre
from ca_river.observe import hele_shaw
from ca_river.observe import regimes
from ca_river.observe import river
from ca_river.observe import stopup
from ca_river.model.params import make_params
from ca_river.observe.river import RiverTracker
from ca_river.model.scene import dumps_scene

TIMESERIES_COLUMNS = ["time_s", "mass_cm3", "mobile_cm3", "radius_cm", "apex_height_cm",
                      "injected_cm3", "outflow_cm3"]
RIVER_COLUMNS = ["river_azimuth_deg", "omega_rad_s", "river_share", "foot_flux_cm3", "foot_radius_at_river_cm",
                 "helicoid_jump_cm", "helicoid_jump_azimuth_deg", "front_radius_cm", "front_azimuth_deg"]
#: Written after RIVER_COLUMNS: the stop-up front's uphill speed (from the front radii so far) and the regime.
DERIVED_COLUMNS = ["stopup_front_cm_s", "regime"]
#: Columns of a Hele-Shaw cell (boundary.kind = hele_shaw), where radius_cm is the heap's length on the base.
HELE_SHAW_COLUMNS = ["foot_x_cm", "flow_reach_cm", "stopup_front"]
#: Speed-cap hits per step above which a run is flagged: well-behaved runs show at most
#: about 0.3, runs in the saltation rule's fast state 1-8 (docs/model.md).
SPEED_CAP_WARNING = 0.5


def check_out_dir(out: Path, force: bool = False, resume: bool = False) -> None:
    """Refuse an output folder that cannot be written or already holds a run.

    A complete run is overwritten only with ``force``; an unfinished one (it has a
    checkpoint) is continued with ``resume`` or restarted with ``force``.
    """
    out = Path(out)
    if out.exists() and not out.is_dir():
        raise SceneError(f"--out {out} exists and is not a folder.")
    status = read_status(out)
    if resume:
        if not (out / CHECKPOINT).is_file():
            raise SceneError(f"--resume {out}: there is no {CHECKPOINT} to continue from.")
        if status == "complete":
            raise SceneError(f"--resume {out}: that run is already complete.")
    elif not force:
        if status == "complete":
            raise SceneError(f"--out {out} already holds a complete run; pass --force to overwrite it.")
        if (out / CHECKPOINT).is_file():
            raise SceneError(f"--out {out} holds an unfinished run; pass --resume to continue it or --force to start over.")
    try:
        out.mkdir(parents=True, exist_ok=True)
        probe = out / ".write-test"
        probe.write_bytes(b"")
        probe.unlink()
    except OSError as exc:
        raise SceneError(f"--out {out} cannot be written: {exc.strerror or exc}.") from None


def read_status(out: Path) -> str | None:
    """The ``status`` of ``out/summary.json``, or None when there is no readable one."""
    try:
        return json.loads((Path(out) / "summary.json").read_text()).get("status")
    except (OSError, ValueError, AttributeError):
        return None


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


CHECKPOINT = "checkpoint.npz"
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
    stale = [out / CHECKPOINT, out / "summary.json", out / "timeseries.csv", out / "pile.gif",
             out / "spatiotemporal.npz", out / "spatiotemporal.png"]
    stale += list((out / "snapshots").glob("snap_*.npz")) + list((out / "frames").glob("frame_*.png"))
    for path in stale:
        path.unlink(missing_ok=True)
    return _Run(scene, out, arch, threads, gif, progress).execute()


def resume_run(out: Path, *, arch: str = "cpu", threads: int | None = None, gif: bool = False,
               progress: bool = True) -> dict:
    """Continue the run in ``out`` from its checkpoint; the result is bit-identical to an uninterrupted run."""
    from ca_river.model.scene import load_scene

    out = Path(out)
    check_out_dir(out, resume=True)
    scene, _ = load_scene(str(out / "scene.toml"))
    run = _Run(scene, out, arch, threads, gif, progress)
    run.restore(read_npz(out / CHECKPOINT))
    return run.execute()


class _Run:
    """The step loop of one run, its outputs, and its checkpoints."""

    def __init__(self, scene, out, arch, threads, gif, progress):
        from ca_river.model.engine import Engine, init_taichi

        self.scene, self.out, self.threads, self.gif = scene, out, threads, gif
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
        atomic_write_text(out / "scene.toml", self.scene_text)
        self.wall0 = time.perf_counter()
        self.wall_before = 0.0
        self.cpu0 = time.process_time()     # CPU time of this process (all its threads)
        self.cpu_before = 0.0
        self.arch_used = init_taichi(arch, threads)
        self.engine = Engine(params)
        self.rows: list[dict] = []
        self.step = 0
        self.hele_shaw = scene["boundary"]["kind"] == "hele_shaw"
        # the river's observables need a pile with a centre: a Hele-Shaw cell has its own
        self.observe_river = scene["observe"]["river"] and not self.hele_shaw
        self.columns = TIMESERIES_COLUMNS + (RIVER_COLUMNS if self.observe_river else []) + \
            (HELE_SHAW_COLUMNS if self.hele_shaw else [])
        self.profiles: list[np.ndarray] = []   # hele_shaw: the surface h + m against the front plate, every sample (cm)
        self.centre = impact_centre(scene, (params.nx, params.ny), params.dx_cm)
        self.tracker = RiverTracker(window_s=scene["observe"]["river_window_s"]) if self.observe_river else None
        self.progress = Progress(self.total_steps * dt, enabled=progress)

    # -- checkpoints --------------------------------------------------------------
    def checkpoint(self) -> None:
        state = self.engine.state()
        injected, outflow = self.engine.counters()
        table = np.array([[row[c] for c in self.columns] for row in self.rows], dtype=np.float64)
        self.write_timeseries()
        tracker = json.dumps(self.tracker.state()) if self.tracker else ""
        write_npz(self.out / CHECKPOINT, step=np.int64(self.step), injected=np.int64(injected),
                  outflow=np.int64(outflow), speed_cap_hits=np.int64(self.engine.speed_cap_hits()), rows=table.reshape(-1, len(self.columns)),
                  scene_toml=np.array(self.scene_text), tracker=np.array(tracker),
                  profiles=np.array(self.profiles if self.hele_shaw else [], dtype=np.float64),
                  wall_s=np.float64(self.wall_before + time.perf_counter() - self.wall0),
                  cpu_s=np.float64(self.cpu_before + time.process_time() - self.cpu0),
                  **{f"state_{k}": v for k, v in state.items()})

    def restore(self, ckpt: dict) -> None:
        if str(ckpt["scene_toml"]) != self.scene_text:
            raise SceneError(f"--resume {self.out}: scene.toml no longer matches the checkpoint.")
        self.engine.load_state({k[6:]: v for k, v in ckpt.items() if k.startswith("state_")})
        self.engine.set_counters(int(ckpt["injected"]), int(ckpt["outflow"]))
        self.engine.set_speed_cap_hits(int(ckpt.get("speed_cap_hits", 0)))
        self.step = int(ckpt["step"])
        self.engine.step_count = self.step
        self.rows = [dict(zip(self.columns, map(float, r))) for r in ckpt["rows"]]
        self.profiles = list(ckpt["profiles"]) if "profiles" in ckpt else []
        if self.tracker:
            self.tracker = RiverTracker.from_state(json.loads(str(ckpt["tracker"])))
        self.wall_before = float(ckpt["wall_s"])
        self.cpu_before = float(ckpt.get("cpu_s", 0.0))

    # -- samples --------------------------------------------------------------------
    def record(self) -> None:
        p, step, st = self.params, self.step, self.engine.state()
        static_cm = st["static"] * p.q_cm
        if step % self.sample_steps == 0 or step == self.total_steps:
            mobile_q = int(st["mobile"].sum(dtype=np.int64))
            on_q = int(st["static"].sum(dtype=np.int64)) + mobile_q
            injected, outflow = self.engine.counters()
            self.rows.append({
                "time_s": step * p.dt_s,
                "mass_cm3": p.quanta_to_cm3(on_q),
                "mobile_cm3": p.quanta_to_cm3(mobile_q),
                "radius_cm": (hele_shaw.heap_length_cm(static_cm, p.dx_cm) if self.hele_shaw
                              else footprint_radius_cm(static_cm, p.dx_cm)),
                "apex_height_cm": apex_height_cm(static_cm),
                "injected_cm3": p.quanta_to_cm3(injected),
                "outflow_cm3": p.quanta_to_cm3(outflow),
            })
            if self.observe_river:
                self.rows[-1].update(self.river_row(static_cm, st["mobile"] * p.q_cm, step * p.dt_s))
            if self.hele_shaw:
                self.rows[-1].update(self.hele_shaw_row(static_cm, st["mobile"] * p.q_cm))
        if step % self.snap_steps == 0 or step == self.total_steps:
            write_npz(self.out / "snapshots" / f"snap_{step:09d}.npz", static_cm=static_cm.astype(np.float32),
                      mobile_cm=(st["mobile"] * p.q_cm).astype(np.float32),
                      time_s=np.float64(step * p.dt_s), dx_cm=np.float64(p.dx_cm))

    def labels(self) -> tuple[list[str], np.ndarray]:
        """The regime label and stop-up speed of every row so far (trailing windows: earlier
        values never change)."""
        series = {c: np.array([r[c] for r in self.rows], dtype=float) for c in
                  ("time_s", "radius_cm", "foot_flux_cm3", "river_azimuth_deg", "river_share",
                   "front_radius_cm", "front_azimuth_deg")}
        return regimes.label_history(series, self.scene)

    def write_timeseries(self) -> None:
        if not self.observe_river:
            write_csv(self.out / "timeseries.csv", self.columns, self.rows)
            return
        labels, speeds = self.labels()
        rows = [dict(row, stopup_front_cm_s=float(v), regime=label)
                for row, label, v in zip(self.rows, labels, speeds)]
        write_csv(self.out / "timeseries.csv", self.columns + DERIVED_COLUMNS, rows)

    def river_row(self, static_cm, mobile_cm, time_s) -> dict:
        """The river's observables of one sample (NaN where nothing flows to the foot)."""
        dx, nan = self.params.dx_cm, float("nan")
        profile = river.foot_flux_by_azimuth(mobile_cm, static_cm, dx, self.centre)
        azimuth = river.river_azimuth_deg(profile)
        unwrapped = self.tracker.update(time_s, azimuth)
        radii = river.footprint_radius_by_azimuth(static_cm, dx, self.centre)
        jump = river.helicoid_jump(radii)
        front_r, front_az = stopup.front_radius_cm(mobile_cm, static_cm, dx, self.centre,
                                                   foot_radius_cm=self.rows[-1]["radius_cm"])
        at_river = nan
        if azimuth is not None:
            at_river = float(radii[int(azimuth % 360.0 / 360.0 * len(radii)) % len(radii)])
        return {"river_azimuth_deg": nan if unwrapped is None else float(unwrapped),
                "omega_rad_s": float(self.tracker.omega_rad_s),
                "river_share": float(river.river_share(profile, azimuth)),
                "foot_flux_cm3": float(profile.sum()),
                "foot_radius_at_river_cm": at_river,
                "helicoid_jump_cm": float(jump.size_cm), "helicoid_jump_azimuth_deg": float(jump.azimuth_deg),
                "front_radius_cm": front_r, "front_azimuth_deg": front_az}

    def hele_shaw_row(self, static_cm, mobile_cm) -> dict:
        """The heap's foot on the reading line, the flow's reach and the stop-up flag of one sample.

        The foot and the spatio-temporal diagram are read where the paper's camera saw
        them, against the front plate (the first column across the gap); the flow's reach
        and the toe are gap means.
        """
        dx, line = self.params.dx_cm, self.scene["observe"]["line_height_cm"]
        mobile = hele_shaw.gap_profile_cm(mobile_cm)
        front = static_cm[:, 0] + mobile_cm[:, 0]
        self.profiles.append(front)
        reach = hele_shaw.flow_reach_cm(mobile, dx)
        foot = hele_shaw.foot_position_cm(front, dx, line)
        before = self.rows[-2]["flow_reach_cm"] if len(self.rows) > 1 else 0.0
        toe = self.rows[-1]["radius_cm"]   # a Hele-Shaw row's radius is the heap's length on the base
        return {"foot_x_cm": foot, "flow_reach_cm": reach,
                "stopup_front": float(hele_shaw.stopup_front(before, reach, toe, mobile, dx))}

    def hele_shaw_summary(self) -> dict:
        """x_ci from the foot's motion and from the toe's feeding (:func:`ca_river.observe.hele_shaw.summarise`)."""
        series = {c: np.array([r[c] for r in self.rows]) for c in self.columns}
        return hele_shaw.summarise(series, self.scene, self.params.dx_cm)

    def write_hele_shaw(self, summary: dict) -> None:
        """spatiotemporal.npz (the surface against the front plate at every sample) and its picture, the paper's Fig. 9."""
        p = self.params
        t = np.array([r["time_s"] for r in self.rows])
        x = (np.arange(p.nx) + 0.5) * p.dx_cm
        surface = np.array(self.profiles)
        write_npz(self.out / "spatiotemporal.npz", time_s=t, x_cm=x, surface_cm=surface.astype(np.float32),
                  line_height_cm=np.float64(self.scene["observe"]["line_height_cm"]))
        hs = summary["hele_shaw"]
        title = (f"w = {hs['gap_cm']:g} cm, F = {self.scene['source']['flux_cm3_s']:g} cm$^3$/s: "
                 + (f"x_ci = {hs['x_ci_cm']:.1f} cm" if math.isfinite(hs["x_ci_cm"]) else "no transition"))
        hele_shaw.plot_spatiotemporal(self.out / "spatiotemporal.png", t, x, surface,
                                      self.scene["observe"]["line_height_cm"], hs["t_ci_s"], title,
                                      foot_cm=[r["foot_x_cm"] for r in self.rows])

    # -- the loop ---------------------------------------------------------------------
    def execute(self) -> dict:
        if self.step == 0:
            self.record()
            self.checkpoint()
        with _StopFlag() as stop:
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
                    write_json(self.out / "summary.json", self.summary("interrupted"))
                    raise RunInterrupted(SIGNAL_EXIT[stop.signum])
        self.write_timeseries()
        summary = self.summary("complete")
        if self.hele_shaw:
            self.write_hele_shaw(summary)
        if self.gif:
            from ca_river.running.render import render_run

            summary["gif"] = str(render_run(self.out))
        write_json(self.out / "summary.json", summary)
        (self.out / CHECKPOINT).unlink(missing_ok=True)
        return summary

    def river_summary(self) -> dict:
        labels, _ = self.labels()
        radii = regimes.transition_radii([r["time_s"] for r in self.rows], [r["radius_cm"] for r in self.rows],
                                         labels, window_s=self.scene["observe"]["river_window_s"] / 2)
        return {"revolutions": self.tracker.revolutions, "direction": self.tracker.direction,
                "flowing_samples": self.tracker.n_flowing,
                "regime_shares": {lab: labels.count(lab) / len(labels) for lab in regimes.LABELS},
                **{f"{k}_cm": v for k, v in radii.items()}}

    def error_indicators(self, balance: dict) -> dict:
        """The run's own numerical error indicators (the ``errors`` block of summary.json).

        - ``mass_residual_cm3``: injected - on lattice - outflow (exact integer bookkeeping: 0);
        - ``speed_cap_hits``: cell-steps where gravity would have pushed a layer past ``vmax``
          (more than ``numerics.courant`` cells a step) and the cap held it there, counted in the
          kernel; ``speed_cap_hits_per_step`` is that per step;
        - ``max_static_slope_deg`` and ``slope_violations``: the steepest static slope at the last
          step and how many static cells are steeper than their own Phi0 there. While the funnel
          still pours, cells above Phi0 are failing cells about to release (a few are expected);
          on a pile that has come to rest the count must be 0;
        - ``warnings``: sentences about indicators outside their normal range (the command line
          prints them), e.g. speed-cap hits above :data:`SPEED_CAP_WARNING` per step.
        """
        from ca_river.experiments.stability import max_static_slope

        p = self.params
        slope_deg, above = max_static_slope(self.engine)
        hits = self.engine.speed_cap_hits()
        per_step = hits / self.step if self.step else 0.0
        warnings = []
        if per_step > SPEED_CAP_WARNING:
            warnings.append(
                f"the speed cap bound {per_step:.2f} times per step (at most about 0.3 in well-behaved runs): "
                "the saltation rule is probably in its fast state, which flattens the flank; results at this "
                "cell size and jet footprint are suspect (docs/model.md, 'The saltation rule has two states').")
        return {"mass_residual_cm3": p.quanta_to_cm3(balance["residual"]),
                "speed_cap_hits": hits,
                "speed_cap_hits_per_step": per_step,
                "max_static_slope_deg": slope_deg,
                "slope_violations": above,
                "warnings": warnings}

    def summary(self, status: str) -> dict:
        p, balance = self.params, self.engine.mass_balance()
        last = self.rows[-1]
        return {
            "version": __version__,
            "status": status,
            "arch": "cpu" if self.arch_used in ("x64", "arm64") else self.arch_used,
            "arch_detail": self.arch_used,
            "threads": self.threads or 0,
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
            **({"river": self.river_summary()} if self.tracker else {}),
            **({"hele_shaw": self.hele_shaw_summary()} if self.hele_shaw else {}),
        }
