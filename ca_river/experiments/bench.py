"""``ca-river bench``: the full step's speed against the numpy reference and the memory bandwidth.

Every figure is a median of repeats measured in the same run, and the table reports
ratios (engine over numpy, engine traffic over the measured copy bandwidth), since the
machine's speed varies from run to run.
"""

from __future__ import annotations

import os
import statistics
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

from ca_river.model.params import make_params
from ca_river.model.scene import available_memory_bytes, resolve_scene

#: Bytes of state each cell reads and writes in one step: every field touched by a pass
#: counted once per pass (neighbour reads hit the cache). Default rules (saltation and
#: quenched noise on). Pass 1 reads h, m, v, Phi0, flight and writes h2, m2, surf, v;
#: pass 2 reads h2, m2, v, surf, flight, Phi0 and writes 8 shares, v2, flight2; pass 3
#: reads m2, h2, 8 shares, v2, flight2 and writes h, m, v, flight.
BYTES_PER_CELL_STEP = (4 + 4 + 8 + 8 + 4) + (4 + 4 + 8 + 8) + (4 + 4 + 8 + 8 + 4 + 8) + (32 + 8 + 4) \
    + (4 + 4 + 32 + 8 + 4) + (4 + 4 + 8 + 4)
#: Bytes the numpy reference needs per cell (int64 temporaries), for its memory check.
NUMPY_BYTES_PER_CELL = 600


def _scene_for(n: int, dx_cm: float = 0.1, serial_max_cells: int = 0) -> dict:
    return resolve_scene({"lattice": {"size_cm": n * dx_cm, "dx_cm": dx_cm},
                          "source": {"flux_cm3_s": 1.0}, "run": {"seed": 7},
                          "numerics": {"serial_max_cells": serial_max_cells}})


def small_lattice_rows(sizes=(16, 32, 64, 128), progress=print) -> list[dict]:
    """Microseconds per step on small lattices: one launch per step against 64 serial steps per launch (CPU)."""
    rows = []
    for n in sizes:
        per_step = {}
        for mode, serial in (("launch", 0), ("serial", n * n)):
            _, steps = _busy_engine(make_params(_scene_for(n, serial_max_cells=serial)), 64)
            per_step[mode] = 1e6 / (_median_rate(steps, 1, min_time=0.2))
        row = {"lattice": f"{n}x{n}", "cells": n * n, "launch_per_step_us": per_step["launch"],
               "serial_per_step_us": per_step["serial"], "serial_speedup": per_step["launch"] / per_step["serial"]}
        rows.append(row)
        progress(f"{row['lattice']:>10} {row['launch_per_step_us']:12.1f} {row['serial_per_step_us']:12.1f} "
                 f"{row['serial_speedup']:8.2f}x")
    return rows


def busy_state(params, seed: int = 7) -> dict[str, np.ndarray]:
    """A state in which every cell works: a noisy cone at Phi0 under a moving layer."""
    n = params.nx
    rng = np.random.default_rng(seed)
    ii, jj = np.indices((n, n))
    c = (n - 1) / 2
    r = np.hypot(ii - c, jj - c)
    slope_q = params.rest_slope / 65536.0 * 0.98            # quanta per cell, just below Phi0
    static = np.maximum(0.0, (c - r) * slope_q) + rng.integers(0, 8, (n, n))
    speed = rng.integers(0, params.vmax, (n, n))
    angle = rng.uniform(0, 2 * np.pi, (n, n))
    return {"static": static.astype(np.int32), "mobile": rng.integers(20, 200, (n, n)).astype(np.int32),
            "vel_x": (speed * np.cos(angle)).astype(np.int32), "vel_y": (speed * np.sin(angle)).astype(np.int32),
            "flight": np.zeros((n, n), np.int32)}


def _busy_engine(params, warm_steps: int, state: dict | None = None):
    """An engine on the busy state (``busy_state(params)`` unless given) stepped ``warm_steps`` steps
    (so its kernels are compiled), and a closure running ``k`` more steps to completion (for timing)."""
    from ca_river.model.engine import Engine

    import taichi as ti

    eng = Engine(params)
    eng.load_state(busy_state(params) if state is None else state)
    eng.advance(warm_steps)
    ti.sync()

    def steps(k):
        eng.advance(k)
        ti.sync()

    return eng, steps


def _median_rate(run_once, cells: int, min_time: float = 0.3, repeats: int = 3) -> float:
    """Cell-updates per second: the median over repeats of a batch lasting at least ``min_time``."""
    rates = []
    batch = 1
    for _ in range(repeats):
        while True:
            t0 = time.perf_counter()
            run_once(batch)
            dt = time.perf_counter() - t0
            if dt >= min_time or batch >= 4096:
                break
            batch *= 2
        rates.append(cells * batch / dt)
    return statistics.median(rates)


def stream_gb_s(n_bytes: int = 1 << 28, repeats: int = 5) -> float:
    """A STREAM-like copy on the engine's backend: bytes read plus written per second (GB/s)."""
    import taichi as ti

    n = n_bytes // 4
    src = ti.field(ti.i32, n)
    dst = ti.field(ti.i32, n)

    @ti.kernel
    def copy():
        for i in src:
            dst[i] = src[i]

    copy()
    ti.sync()
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        copy()
        ti.sync()
        times.append(time.perf_counter() - t0)
    return 2 * n * 4 / statistics.median(times) / 1e9


def launch_overhead_us(repeats: int = 2000) -> float:
    """Cost of one empty kernel launch from Python (microseconds)."""
    import taichi as ti

    flag = ti.field(ti.i32, ())

    @ti.kernel
    def nothing():
        flag[None] = 0

    nothing()
    ti.sync()
    t0 = time.perf_counter()
    for _ in range(repeats):
        nothing()
    ti.sync()
    return (time.perf_counter() - t0) / repeats * 1e6


def compile_seconds(arch: str, cached: bool) -> float:
    """Seconds from a fresh process's Engine to its first finished step, with Taichi started as every
    run starts it (:func:`~ca_river.model.runtime.init_taichi`), from an empty kernel cache or (``cached``)
    from the cache a first process filled."""
    import tempfile

    code = (
        "import time, taichi as ti\n"
        "from ca_river.model.params import make_params\nfrom ca_river.model.scene import resolve_scene\n"
        "from ca_river.model.engine import Engine, init_taichi\n"
        f"init_taichi({arch!r})\n"
        "e = Engine(make_params(resolve_scene({'lattice': {'size_cm': 3.2}})))\n"
        "t0 = time.perf_counter(); e.advance(1); ti.sync(); print(time.perf_counter() - t0)\n"
    )
    runs = 2 if cached else 1   # the first cached run fills the cache
    out = None
    with tempfile.TemporaryDirectory() as cache:
        env = dict(os.environ, TI_SKIP_VERSION_CHECK="ON", TI_OFFLINE_CACHE_FILE_PATH=cache)
        for _ in range(runs):
            res = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, env=env, timeout=600)
            if res.returncode != 0:
                return float("nan")
            out = float(res.stdout.strip().splitlines()[-1])
    return out


def child_rate(n: int, threads: int) -> float:
    """Cell-updates/s of the full step on an ``n`` x ``n`` busy lattice on ``threads`` CPU threads
    (run in a fresh process: a process's Taichi runtime has one thread count)."""
    from ca_river.model.engine import init_taichi

    init_taichi("cpu", threads)
    _, steps = _busy_engine(make_params(_scene_for(n)), 2)
    return _median_rate(steps, n * n, min_time=0.3, repeats=1)


def parallel_rows(sizes=(128, 256), rounds: int = 3, progress=print) -> list[dict]:
    """Parallel efficiency on the lattices users run: the median over ``rounds`` of 2-thread
    cell-updates/s over twice the 1-thread median; each timing in its own process, the thread
    counts alternating within a round so that load from other processes hits both alike."""
    code = "import sys; from ca_river.experiments.bench import child_rate; print(child_rate({n}, {t}))"
    env = dict(os.environ, TI_SKIP_VERSION_CHECK="ON")
    rows = []
    for n in sizes:
        rates = {1: [], 2: []}
        for rnd in range(rounds):
            for t in ((1, 2) if rnd % 2 == 0 else (2, 1)):
                res = subprocess.run([sys.executable, "-c", code.format(n=n, t=t)], capture_output=True, text=True,
                                     env=env, timeout=600, check=True)
                rates[t].append(float(res.stdout.strip().splitlines()[-1]))
        one, two = statistics.median(rates[1]), statistics.median(rates[2])
        row = {"lattice": f"{n}x{n}", "one_thread_cells_per_s": one, "two_threads_cells_per_s": two,
               "parallel_efficiency": two / (2 * one), "rounds": rounds}
        rows.append(row)
        progress(f"{row['lattice']:>10} {one / 1e6:10.2f} {two / 1e6:10.2f} {row['parallel_efficiency']:10.2f}")
    return rows


#: The step's parts, as :func:`pass_profile` names them.
PASSES = {1: "exchange (survey, failure, settling, erosion)", 2: "motion (transport, gravity, friction, rounding)",
          3: "gather"}


def pass_profile(n: int = 256, rounds: int = 5, progress=print) -> list[dict]:
    """Nanoseconds per cell of each pass of the step on the busy ``n`` x ``n`` state, and the rest.

    Every part is timed from the same state, the busy state advanced one step: it is loaded
    again before each timed call (the load and that step untimed), then one call of a pass
    alone (``Engine._one_pass``) or of the whole step; the calls are repeated until 0.2 s
    of timed calls, in turn for the parts, ``rounds`` times (so that a change of the
    machine's load hits them alike), and each part's median per call is kept. "Source and
    bookkeeping" is the whole step less its three passes. Frozen-block skipping is off, so
    that the step and each pass visit every cell. (Timing many steps in a row would time
    a calmer state: the busy state's layers settle within a few steps.)
    """
    import taichi as ti

    scene = _scene_for(n)
    scene["numerics"]["skip_frozen"] = False
    params = make_params(scene)
    state = busy_state(params)
    eng, _ = _busy_engine(params, 1, state)
    for pass_ in PASSES:
        eng._one_pass(pass_, 1)      # compiled outside the timing

    def per_call(part) -> float:
        spent, calls = 0.0, 0
        while spent < 0.2:
            eng.load_state(state)
            eng.advance(1)
            ti.sync()
            t0 = time.perf_counter()
            if part == "step":
                eng.advance(1)
            else:
                eng._one_pass(part, 1)
            ti.sync()
            spent += time.perf_counter() - t0
            calls += 1
        return spent / calls

    parts = (*PASSES, "step")
    times = {part: [] for part in parts}
    for _ in range(rounds):
        for part in parts:
            times[part].append(per_call(part))
    ns = {part: 1e9 * statistics.median(v) / (n * n) for part, v in times.items()}
    full = ns["step"]
    rows = [{"part": f"pass {k}: {name}", "ns_per_cell": ns[k], "share": ns[k] / full} for k, name in PASSES.items()]
    rest = full - sum(ns[k] for k in PASSES)
    rows.append({"part": "source and bookkeeping (the step less its passes)", "ns_per_cell": rest,
                 "share": rest / full})
    rows.append({"part": "the whole step", "ns_per_cell": full, "share": 1.0})
    for row in rows:
        progress(f"{row['part']:>52} {row['ns_per_cell']:8.1f} ns/cell {100 * row['share']:6.1f} %")
    return rows


def run_bench(sizes=(256, 1024, 4096, 8192), arch: str = "cpu", threads: int | None = None,
              numpy_max: int = 4096, progress=print, parallel_sizes=(128, 256), profile_size: int = 256) -> dict:
    """Measure the table; returns ``{"rows": [...], "machine": {...}}``."""
    from ca_river.model.engine import init_taichi
    from ca_river.model.reference import ReferenceStepper

    arch_used = init_taichi(arch, threads)
    # Mesa's software Vulkan device refuses buffers of 256 MB; GPUs and the CPU take them
    stream = stream_gb_s(1 << 28 if arch_used in ("x64", "arm64", "cuda") else 1 << 24)
    progress(f"copy bandwidth: {stream:.1f} GB/s")
    launch = launch_overhead_us()
    rows = []
    avail = available_memory_bytes() or 0
    for n in sizes:
        params = make_params(_scene_for(n))
        state = busy_state(params)
        try:
            eng, engine_steps = _busy_engine(params, 1, state)
        except RuntimeError as exc:   # e.g. a software Vulkan device's dispatch limit
            progress(f"{n}x{n}: the {arch_used} device refused this lattice ({str(exc).strip()[:60]}); skipped")
            continue
        engine_rate = _median_rate(engine_steps, n * n)
        numpy_rate = None
        if n <= numpy_max and n * n * NUMPY_BYTES_PER_CELL < avail / 2:
            ref = ReferenceStepper(params)
            ref.load_state(state)
            numpy_rate = _median_rate(ref.advance, n * n, min_time=0.3, repeats=3 if n <= 1024 else 1)
            del ref
        del eng
        engine_gb_s = engine_rate * BYTES_PER_CELL_STEP / 1e9
        row = {
            "lattice": f"{n}x{n}", "cells": n * n,
            "engine_cells_per_s": engine_rate,
            "numpy_cells_per_s": numpy_rate,
            "speedup_vs_numpy": engine_rate / numpy_rate if numpy_rate else None,
            "bytes_per_cell": BYTES_PER_CELL_STEP,
            "stream_gb_s": stream,
            "bandwidth_fraction": engine_gb_s / stream,
        }
        rows.append(row)
        progress(format_row(row))
    small = []
    if arch_used in ("x64", "arm64"):
        progress(f"{'small':>10} {'launch/step us':>12} {'serial us':>12} {'speed-up':>8}   (numerics.serial_max_cells)")
        small = small_lattice_rows(progress=progress)
    progress(f"profile of the step on the busy {profile_size}x{profile_size} state (each pass alone):")
    profile = pass_profile(profile_size, progress=progress)
    parallel = []
    if arch_used in ("x64", "arm64") and parallel_sizes:
        progress(f"{'parallel':>10} {'1 thr M/s':>10} {'2 thr M/s':>10} {'efficiency':>10}   "
                 "(2-thread speed / (2 x 1-thread speed), median of 3 rounds)")
        parallel = parallel_rows(parallel_sizes, progress=progress)
    machine = {"arch": arch_used, "threads": threads or os.cpu_count(), "launch_overhead_us": launch,
               "small_lattices": small, "parallel": parallel, "profile": profile,
               "compile_cold_s": compile_seconds("cpu" if arch_used in ("x64", "arm64") else arch_used, False),
               "compile_cached_s": compile_seconds("cpu" if arch_used in ("x64", "arm64") else arch_used, True)}
    return {"rows": rows, "machine": machine}


def format_row(row: dict) -> str:
    np_rate = f"{row['numpy_cells_per_s'] / 1e6:9.2f}" if row["numpy_cells_per_s"] else "  skipped"
    ratio = f"{row['speedup_vs_numpy']:7.1f}x" if row["speedup_vs_numpy"] else "      - "
    return (f"{row['lattice']:>10} {row['engine_cells_per_s'] / 1e6:10.1f} {np_rate} {ratio} "
            f"{row['bytes_per_cell']:6d} {row['stream_gb_s']:7.1f} {row['bandwidth_fraction'] * 100:8.1f} %")


HEADER = (f"{'lattice':>10} {'engine M/s':>10} {'numpy M/s':>9} {'ratio':>8} {'B/cell':>6} "
          f"{'copy GB/s':>7} {'of bandwidth':>10}")


def main_bench(json_path: Path | None, arch: str, threads: int | None, sizes, parallel_sizes=(128, 256)) -> int:
    print(HEADER)
    result = run_bench(sizes=sizes, arch=arch, threads=threads, progress=lambda line: print(line, flush=True),
                       parallel_sizes=parallel_sizes)
    m = result["machine"]
    print(f"arch {m['arch']}, threads {m['threads']}, launch overhead {m['launch_overhead_us']:.1f} us, "
          f"compile cold {m['compile_cold_s']:.2f} s, with offline cache {m['compile_cached_s']:.2f} s")
    if json_path:
        from ca_river.running.io import write_json

        write_json(Path(json_path), result["rows"] + m["parallel"] + m["profile"])
    return 0


if __name__ == "__main__":
    sys.exit(main_bench(None, "cpu", None, (256, 1024)))
