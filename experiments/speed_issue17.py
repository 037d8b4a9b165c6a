"""Issue 17: the all-asleep floor and an awake pile, before and after, in one run.

Two workloads on the default rules (the model that makes the river), 20 cm table
(200^2 cells), frozen-block skipping on:

- ``floor``: an empty table with nothing poured, every block asleep: µs per step, as the
  scene runs it and with one launch per step (``numerics.serial_max_cells`` = 0);
- ``pile``: a pile grown by ``--grow`` (saved once, then loaded by every timing), 200
  warm-up steps after ``load_state`` (which wakes every block), then ``--steps`` timed
  steps: µs per step, and the sha256 of the final state (the same hash before and
  after shows the same bits).

Each tree (``--trees``: a git revision, extracted with ``git archive``, or ``.`` for the
working tree) runs in its own subprocess with ``PYTHONPATH`` set to it, the trees
alternating within each round (``--rounds``), so that load from other processes hits
both alike; the table gives the median over rounds.

    PYTHONPATH=. python experiments/speed_issue17.py --grow /work/runs-speed/pile.npz --seconds 120
    PYTHONPATH=. python experiments/speed_issue17.py --pile /work/runs-speed/pile.npz \\
        --trees main . --threads 1 2 --rounds 3
"""

import argparse
import hashlib
import json
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[1]
TABLE = ["lattice.size_cm=20"]
#: The saved pile's table in cells (20 cm at 1 mm); ``--table`` crops its centre to a smaller one.
PILE_CELLS = 200


def _engine(sets, threads, **replace):
    import dataclasses

    from ca_river.model.engine import Engine, init_taichi
    from ca_river.model.params import make_params
    from ca_river.model.scene import load_scene

    init_taichi("cpu", threads=threads)
    scene, _ = load_scene("bcii", TABLE + list(sets))
    p = make_params(scene)
    return Engine(dataclasses.replace(p, **replace) if replace else p)


def grow(out: Path, seconds: float, threads: int) -> None:
    """Grow the default pile for ``seconds`` and save its state, counters and step."""
    eng = _engine([], threads)
    eng.advance(int(round(seconds / eng.p.dt_s)))
    st = eng.state()
    np.savez(out, **st, counters=np.array(eng.counters()), cap=eng.speed_cap_hits(), step=eng.step_count)
    print(f"saved {out}: step {eng.step_count}, mobile cells {(st['mobile'] > 0).sum()}")


def _time(eng, load, warm: int, steps: int) -> float:
    import taichi as ti

    load(eng)
    eng.advance(warm)
    ti.sync()
    t0 = time.perf_counter()
    eng.advance(steps)
    ti.sync()
    return (time.perf_counter() - t0) / steps * 1e6


def measure(pile: Path, threads: int, steps: int) -> dict:
    """µs per step of the floor and of the pile (one timing each), and the pile's final hash."""
    n = int(round(float(TABLE[0].split("=")[1]) * 10))
    zeros = np.zeros((n, n), np.int32)
    empty = {k: zeros for k in ("static", "mobile", "vel_x", "vel_y", "flight")}
    floor_eng = _engine([], threads, pour_steps=0.0)

    def load_empty(eng):
        eng.load_state(empty)
        eng.step_count = 0

    floor_us = _time(floor_eng, load_empty, 200, max(steps, 2000))   # the warm-up compiles both kernels
    # the same with one launch per step (never serial): the work list's floor alone
    launch_eng = _engine([], threads, pour_steps=0.0, serial_max_cells=0)
    launch_us = _time(launch_eng, load_empty, 200, max(steps, 2000))
    snap = np.load(pile)
    cut = slice((PILE_CELLS - n) // 2, (PILE_CELLS - n) // 2 + n)   # the centre, where the jet is
    state = {k: snap[k][cut, cut] for k in ("static", "mobile", "vel_x", "vel_y", "flight") if k in snap}

    def load_pile(eng):
        eng.load_state(state)
        eng.set_counters(*[int(c) for c in snap["counters"]])
        eng.set_speed_cap_hits(int(snap["cap"]))
        eng.step_count = int(snap["step"])

    pile_eng = _engine([], threads)
    pile_us = _time(pile_eng, load_pile, 200, steps)
    digest = hashlib.sha256()
    for k, v in sorted(pile_eng.state().items()):
        digest.update(k.encode() + np.ascontiguousarray(v).tobytes())
    digest.update(repr(pile_eng.counters()).encode())
    return {"floor_us": floor_us, "floor_launch_us": launch_us, "pile_us": pile_us, "hash": digest.hexdigest()[:16]}


def _tree_path(rev: str, tmp: Path) -> Path:
    if rev == ".":
        return REPO
    dest = tmp / rev.replace("/", "_")
    dest.mkdir()
    archive = subprocess.run(["git", "-C", str(REPO), "archive", rev], capture_output=True, check=True).stdout
    subprocess.run(["tar", "-x", "-C", str(dest)], input=archive, check=True)
    return dest


def compare(pile: Path, trees, threads_list, rounds: int, steps: int) -> list[str]:
    """Alternate the trees within each round; the median table as lines."""
    results = {}
    with tempfile.TemporaryDirectory() as tmp:
        paths = {rev: _tree_path(rev, Path(tmp)) for rev in trees}
        for threads in threads_list:
            for rnd in range(rounds):
                order = trees if rnd % 2 == 0 else list(reversed(trees))
                for rev in order:
                    env = dict(os.environ, PYTHONPATH=str(paths[rev]), TI_SKIP_VERSION_CHECK="ON")
                    cmd = [sys.executable, str(REPO / "experiments" / "speed_issue17.py"), "--pile", str(pile),
                           "--table", str(TABLE[0].split("=")[1]),
                           "--measure", "--threads", str(threads), "--steps", str(steps)]
                    res = subprocess.run(cmd, capture_output=True, text=True, env=env, check=True)
                    row = json.loads(res.stdout.strip().splitlines()[-1])
                    results.setdefault((rev, threads), []).append(row)
                    print(rev, threads, row, flush=True)
    lines = [f"{'tree':>10} {'threads':>7} {'floor us/step':>13} {'1 launch/step':>13} {'pile us/step':>12} "
             f"{'pile hash':>16}"]
    for (rev, threads), rows in results.items():
        hashes = {r["hash"] for r in rows}
        lines.append(f"{rev:>10} {threads:7d} {statistics.median(r['floor_us'] for r in rows):13.1f} "
                     f"{statistics.median(r['floor_launch_us'] for r in rows):13.1f} "
                     f"{statistics.median(r['pile_us'] for r in rows):12.1f} {','.join(sorted(hashes)):>16}")
    return lines


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--grow", type=Path, help="grow the default pile and save it here")
    ap.add_argument("--seconds", type=float, default=120.0, help="simulated seconds to grow (--grow)")
    ap.add_argument("--pile", type=Path, help="the saved pile to time")
    ap.add_argument("--measure", action="store_true", help="one timing with this PYTHONPATH (JSON line)")
    ap.add_argument("--trees", nargs="+", default=["main", "."], help="git revisions to compare ('.': working tree)")
    ap.add_argument("--threads", type=int, nargs="+", default=[1])
    ap.add_argument("--rounds", type=int, default=3)
    ap.add_argument("--steps", type=int, default=400)
    ap.add_argument("--table", type=float, default=20.0, help="table width (cm, 1 mm cells); the pile's centre is cut out")
    args = ap.parse_args()
    TABLE[0] = f"lattice.size_cm={args.table:g}"
    if args.grow:
        grow(args.grow, args.seconds, args.threads[0])
    elif args.measure:
        print(json.dumps(measure(args.pile, args.threads[0], args.steps)))
    else:
        lines = compare(args.pile, args.trees, args.threads, args.rounds, args.steps)
        print("\n".join(lines))
        print("command: python experiments/speed_issue17.py " + " ".join(sys.argv[1:]))


if __name__ == "__main__":
    main()
