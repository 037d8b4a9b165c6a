"""The real workload: how fast the default BCII pile grows, against its radius.

Grows the default scene's pile (0.5 cm^3/s, saltation and noise on) on a table wide
enough for the target radius, and prints every few simulated seconds the foot radius,
simulated time, wall time and the speed (simulated seconds per wall second), with and
without frozen-block skipping. Fits the wall time against the radius reached (a power
law) and compares it with the exponent of updating the whole lattice.

    python experiments/workload.py --radius 5 [--no-skip]

With ``--compare-skip``, at each radius of ``--compare-at`` reached during the growth
(the first 2 s chunk that reaches it), the pile's state is copied into two more engines,
skipping on and off (the same Params otherwise), and on that same state each runs a
warm-up (``load_state`` wakes every block) and then ``--steps`` timed steps, alternating
which goes first, median of ``--repeats``; the states after the timed steps must be the
same bits. A separate untimed pass of the skipping engine, one step per launch, reads
which blocks are awake at each step and which cells carry a rolling layer. The
comparisons' time is left out of the growth's wall time. The table is printed and
written to ``--skip-out`` (default docs/workload_skip.txt).

    python experiments/workload.py --radius 8.5 --threads 1 --wall-limit 2400 --compare-skip
    python experiments/workload.py --table 20 --radius 5.5 --threads 1 \\
        --compare-skip --compare-at 5.5 --skip-out docs/workload_skip_river.txt
"""

from __future__ import annotations

import argparse
import dataclasses
import os
import sys
import time

import numpy as np

os.environ.setdefault("TI_SKIP_VERSION_CHECK", "ON")

import taichi as ti  # noqa: E402

from ca_river.model.engine import Engine, init_taichi  # noqa: E402
from ca_river.observe.observables import FOOT_THRESHOLD_CM, footprint_radius_cm  # noqa: E402
from ca_river.model.params import BLOCK, make_params  # noqa: E402
from ca_river.model.scene import load_scene  # noqa: E402


def grow(radius_cm: float, skip: bool, table_cm: float, wall_limit_s: float, threads: int | None = None,
         preset: str | None = None, at_radius=(), on_radius=None):
    """Grow the pile to ``radius_cm``; rows of (radius, simulated s, wall s) every 2 s.

    At the first chunk that reaches each radius of ``at_radius``, ``on_radius(eng, p, r)``
    runs; its time is not counted in the growth's wall time.
    """
    sets = [f"lattice.size_cm={table_cm}", f"numerics.skip_frozen={str(skip).lower()}"]
    if preset:
        sets.append(f"rules.preset={preset}")
    scene, _ = load_scene("bcii", sets)
    p = make_params(scene)
    init_taichi("cpu", threads=threads)
    eng = Engine(p)
    chunk = int(round(2.0 / p.dt_s))
    pending = sorted(at_radius)
    rows = []
    t0 = time.perf_counter()
    while True:
        eng.advance(chunk)
        wall = time.perf_counter() - t0
        r = footprint_radius_cm(eng.state()["static"] * p.q_cm, p.dx_cm)
        rows.append((r, eng.step_count * p.dt_s, wall))
        if pending and r >= pending[0]:
            while pending and r >= pending[0]:
                pending.pop(0)
            paused = time.perf_counter()
            on_radius(eng, p, r)
            t0 += time.perf_counter() - paused
        if r >= radius_cm or wall > wall_limit_s:
            return rows, p


def _load(eng: Engine, snap: dict) -> None:
    eng.load_state(snap["state"])
    eng.set_counters(*snap["counters"])
    eng.set_speed_cap_hits(snap["cap"])
    eng.step_count = snap["step"]


def _snapshot(eng: Engine) -> dict:
    return {"state": eng.state(), "counters": eng.counters(), "cap": eng.speed_cap_hits(), "step": eng.step_count}


def _same(a: tuple, b: tuple) -> bool:
    (sa, ca, ka), (sb, cb, kb) = a, b
    return ca == cb and ka == kb and sa.keys() == sb.keys() and all(np.array_equal(sa[k], sb[k]) for k in sa)


class SkipComparison:
    """Skip on against skip off on the growing pile's own state (see the module docstring)."""

    def __init__(self, steps: int, warm: int, repeats: int, log):
        self.steps, self.warm, self.repeats, self.log = steps, warm, repeats, log
        self.engines: dict[bool, Engine] = {}
        self.rows: list[dict] = []

    def _engine(self, p, skip: bool) -> Engine:
        if skip not in self.engines:
            self.engines[skip] = Engine(dataclasses.replace(p, skip_frozen=skip))
        return self.engines[skip]

    def _time(self, eng: Engine, snap: dict) -> tuple[float, tuple]:
        _load(eng, snap)
        eng.advance(self.warm)
        ti.sync()
        t = time.perf_counter()
        eng.advance(self.steps)
        ti.sync()
        elapsed = time.perf_counter() - t
        return elapsed, (eng.state(), eng.counters(), eng.speed_cap_hits())

    def __call__(self, grower: Engine, p, r: float) -> None:
        snap = _snapshot(grower)
        on, off = self._engine(p, True), self._engine(p, False)
        times = {True: [], False: []}
        finals = []
        for rep in range(self.repeats):
            for skip in ((True, False) if rep % 2 == 0 else (False, True)):
                elapsed, final = self._time(on if skip else off, snap)
                times[skip].append(elapsed)
                finals.append(final)
        identical = all(_same(finals[0], f) for f in finals[1:])
        # untimed: which blocks are awake at each step, which cells roll
        static_q = snap["state"]["static"]
        foot = static_q * p.q_cm > FOOT_THRESHOLD_CM
        nbi, nbj = on.awake_blocks().shape
        pad = np.zeros((nbi * BLOCK, nbj * BLOCK), bool)
        pad[: p.nx, : p.ny] = foot
        foot_blocks = pad.reshape(nbi, BLOCK, nbj, BLOCK).any(axis=(1, 3))
        cells_per_block = np.zeros((nbi * BLOCK, nbj * BLOCK))
        cells_per_block[: p.nx, : p.ny] = 1
        cells_per_block = cells_per_block.reshape(nbi, BLOCK, nbj, BLOCK).sum(axis=(1, 3))
        _load(on, snap)
        on.advance(self.warm)
        awake_all, awake_foot, awake_cells, mob_all, mob_foot = [], [], [], [], []
        for _ in range(self.steps):
            a = on.awake_blocks()                 # the blocks this step updates
            awake_all.append(a.mean())
            awake_foot.append(a[foot_blocks].mean())
            awake_cells.append((a * cells_per_block).sum() / (p.nx * p.ny))
            on.advance(1)
            m = on.mobile.to_numpy() > 0
            mob_all.append(m.mean())
            mob_foot.append(m[foot].mean())
        after = (on.state(), on.counters(), on.speed_cap_hits())
        identical = identical and _same(finals[0], after)
        t_on, t_off = float(np.median(times[True])), float(np.median(times[False]))
        row = {"r": r, "sim_s": snap["step"] * p.dt_s, "foot_cells": int(foot.sum()),
               "foot_blocks": int(foot_blocks.sum()), "blocks": int(foot_blocks.size),
               "awake_all": float(np.mean(awake_all)), "awake_foot": float(np.mean(awake_foot)),
               "awake_cells": float(np.mean(awake_cells)),
               "mobile_all": float(np.mean(mob_all)), "mobile_foot": float(np.mean(mob_foot)),
               "on_us": t_on / self.steps * 1e6, "off_us": t_off / self.steps * 1e6,
               "on_spread": (max(times[True]) - min(times[True])) / t_on,
               "off_spread": (max(times[False]) - min(times[False])) / t_off,
               "identical": identical}
        self.rows.append(row)
        self.log(f"  compare at r = {r:.2f} cm: skip {row['on_us']:.0f} us/step, no skip {row['off_us']:.0f} "
                 f"us/step, awake {row['awake_foot']:.2f} of the footprint's blocks, identical {identical}")

    def floor(self, p) -> tuple[float, float]:
        """µs per step on an empty table with nothing poured: every block asleep (skip on)."""
        empty = dataclasses.replace(p, pour_steps=0.0)
        zeros = np.zeros((p.nx, p.ny), np.int32)
        state = {"static": zeros, "mobile": zeros, "vel_x": zeros, "vel_y": zeros, "flight": zeros}
        snap = {"state": state, "counters": (0, 0), "cap": 0, "step": 0}
        out = []
        for skip in (True, False):
            eng = Engine(dataclasses.replace(empty, skip_frozen=skip))
            out.append(float(np.median([self._time(eng, snap)[0] for _ in range(self.repeats)])) / self.steps * 1e6)
        return out[0], out[1]

    def table(self) -> list[str]:
        lines = [f"{'radius_cm':>9} {'sim_s':>6} {'foot_cells':>10} {'foot_blk':>8} {'awake_all':>9} "
                 f"{'awake_foot':>10} {'awake_cells':>11} {'mobile_foot':>11} {'skip_us':>7} {'noskip_us':>9} "
                 f"{'speedup':>7} {'spread':>6} {'identical':>9}"]
        for w in self.rows:
            lines.append(f"{w['r']:9.2f} {w['sim_s']:6.0f} {w['foot_cells']:10d} {w['foot_blocks']:4d}/{w['blocks']:<3d} "
                         f"{w['awake_all']:9.3f} {w['awake_foot']:10.3f} {w['awake_cells']:11.3f} "
                         f"{w['mobile_foot']:11.3f} {w['on_us']:7.0f} {w['off_us']:9.0f} "
                         f"{w['off_us'] / w['on_us']:7.2f} {max(w['on_spread'], w['off_spread']) * 100:5.0f}% "
                         f"{'yes' if w['identical'] else 'NO':>9}")
        lines.append("(spread: the larger of skip on's and off's max - min over the repeats, as a share of its median)")
        return lines


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--radius", type=float, default=5.0, help="stop at this foot radius (cm)")
    ap.add_argument("--wall-limit", type=float, default=600.0, help="or after this many wall seconds")
    ap.add_argument("--no-skip", action="store_true", help="update every cell (numerics.skip_frozen = false)")
    ap.add_argument("--threads", type=int, default=None, help="CPU threads (default: Taichi's, all cores)")
    ap.add_argument("--table", type=float, default=None, help="table width (cm); default 2 * radius + 3")
    ap.add_argument("--preset", default=None, help="rule preset (rules/NAME.toml) instead of the default rules")
    ap.add_argument("--compare-skip", action="store_true", help="at --compare-at radii, time skip on against off on the same state")
    ap.add_argument("--compare-at", type=float, nargs="+", default=[3.0, 5.0, 7.0, 8.5], help="radii of the comparisons (cm)")
    ap.add_argument("--steps", type=int, default=400, help="timed steps per comparison")
    ap.add_argument("--warm", type=int, default=50, help="untimed warm-up steps after load_state (which wakes every block)")
    ap.add_argument("--repeats", type=int, default=3, help="timings per engine per comparison (median)")
    ap.add_argument("--skip-out", default="docs/workload_skip.txt", help="where --compare-skip writes its report")
    args = ap.parse_args()
    table = args.table if args.table else 2 * args.radius + 3.0
    report: list[str] = []

    def log(line: str) -> None:
        print(line, flush=True)
        report.append(line)

    compare = SkipComparison(args.steps, args.warm, args.repeats, log) if args.compare_skip else None
    at = [r for r in args.compare_at if r <= args.radius] if compare else []
    rows, p = grow(args.radius, not args.no_skip, table, args.wall_limit, args.threads, args.preset, at, compare)
    log(f"table {table} cm ({p.nx}^2 cells), dt {p.dt_s * 1e3:.2f} ms, skip_frozen {not args.no_skip}"
        + (f", threads {args.threads}" if args.threads else "") + (f", rules {args.preset}" if args.preset else ""))
    log(f"{'radius_cm':>9} {'sim_s':>8} {'wall_s':>8} {'sim/wall':>8}")
    for r, sim, wall in rows[:: max(1, len(rows) // 15)] + [rows[-1]]:
        log(f"{r:9.2f} {sim:8.1f} {wall:8.1f} {sim / wall:8.2f}")
    r, sim, wall = (np.array(c) for c in zip(*rows))
    keep = r > 1.0
    if keep.sum() >= 3:
        exponent = np.polyfit(np.log(r[keep]), np.log(wall[keep]), 1)[0]
        log(f"wall time ~ r^{exponent:.2f} within this run (a fixed table updated whole gives r^3; a table sized to each final radius R, updated whole, costs R^5)")
    log(f"overall {sim[-1] / wall[-1]:.2f} simulated seconds per wall second")
    if compare:
        log("")
        log(f"frozen-block skipping on the growing pile's own state: {args.warm} warm-up steps after load_state, then "
            f"{args.steps} timed steps, skip on and off alternating, median of {args.repeats}; "
            f"threads {args.threads or 'all'}; blocks {BLOCK}x{BLOCK}")
        log("awake_all: mean fraction of all blocks awake per step; awake_foot: of the blocks holding footprint cells "
            f"(static > {FOOT_THRESHOLD_CM} cm); awake_cells: cells in awake blocks / all cells (the work done); "
            "mobile_foot: footprint cells with mobile > 0; identical: skip on, off and the untimed pass end on the same bits")
        for line in compare.table():
            log(line)
        on_floor, off_floor = compare.floor(p)
        log(f"empty table, nothing poured (every block asleep): skip {on_floor:.0f} us/step, no skip {off_floor:.0f} us/step")
        log("command: python experiments/workload.py " + " ".join(sys.argv[1:]))
        with open(args.skip_out, "w") as fh:
            fh.write("\n".join(report) + "\n")


if __name__ == "__main__":
    main()
