"""The real workload: how fast the default BCII pile grows, against its radius.

Grows the default scene's pile (0.5 cm^3/s, saltation and noise on) on a table wide
enough for the target radius, and prints every few simulated seconds the foot radius,
simulated time, wall time and the speed (simulated seconds per wall second), with and
without frozen-block skipping. Fits the wall time against the radius reached (a power
law) and compares it with the exponent of updating the whole lattice.

    python experiments/workload.py --radius 5 [--no-skip]
"""

from __future__ import annotations

import argparse
import os
import time

import numpy as np

os.environ.setdefault("TI_SKIP_VERSION_CHECK", "ON")

from ca_river.engine import Engine, init_taichi  # noqa: E402
from ca_river.observables import footprint_radius_cm  # noqa: E402
from ca_river.params import make_params  # noqa: E402
from ca_river.scene import load_scene  # noqa: E402


def grow(radius_cm: float, skip: bool, table_cm: float, wall_limit_s: float):
    scene, _ = load_scene("bcii", [f"lattice.size_cm={table_cm}", f"numerics.skip_frozen={str(skip).lower()}"])
    p = make_params(scene)
    init_taichi("cpu")
    eng = Engine(p)
    chunk = int(round(2.0 / p.dt_s))
    rows = []
    t0 = time.perf_counter()
    while True:
        eng.advance(chunk)
        wall = time.perf_counter() - t0
        r = footprint_radius_cm(eng.state()["static"] * p.q_cm, p.dx_cm)
        rows.append((r, eng.step_count * p.dt_s, wall))
        if r >= radius_cm or wall > wall_limit_s:
            return rows, p


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--radius", type=float, default=5.0, help="stop at this foot radius (cm)")
    ap.add_argument("--wall-limit", type=float, default=600.0, help="or after this many wall seconds")
    ap.add_argument("--no-skip", action="store_true", help="update every cell (numerics.skip_frozen = false)")
    args = ap.parse_args()
    table = 2 * args.radius + 3.0
    rows, p = grow(args.radius, not args.no_skip, table, args.wall_limit)
    print(f"table {table} cm ({p.nx}^2 cells), dt {p.dt_s * 1e3:.2f} ms, skip_frozen {not args.no_skip}")
    print(f"{'radius_cm':>9} {'sim_s':>8} {'wall_s':>8} {'sim/wall':>8}")
    for r, sim, wall in rows[:: max(1, len(rows) // 15)] + [rows[-1]]:
        print(f"{r:9.2f} {sim:8.1f} {wall:8.1f} {sim / wall:8.2f}")
    r, sim, wall = (np.array(c) for c in zip(*rows))
    keep = r > 1.0
    if keep.sum() >= 3:
        exponent = np.polyfit(np.log(r[keep]), np.log(wall[keep]), 1)[0]
        print(f"wall time ~ r^{exponent:.2f} within this run (a fixed table updated whole gives r^3; a table sized to each final radius R, updated whole, costs R^5)")
    print(f"overall {sim[-1] / wall[-1]:.2f} simulated seconds per wall second")


if __name__ == "__main__":
    main()
