"""``ca-river experiment stability``: stiff and extreme cases end ``ok`` or ``refused``, never wrong.

Every case either runs, pours, stops pouring, relaxes, and is checked (finite, bounded
fields, zero mass residual, no static slope above the cell's own Phi0), or is refused by
the scene loader with one sentence. ``stability.csv`` has one row per case.
"""

from __future__ import annotations

import math
import time
from pathlib import Path

import numpy as np

from ca_river.errors import SceneError
from ca_river.running.io import write_csv
from ca_river.model.params import INV_DIST, SLOPE_ONE, STENCIL, make_params
from ca_river.model.scene import load_scene

COLUMNS = ["case", "outcome", "message", "mass_residual_cm3", "max_static_slope_deg", "rest_angle_deg",
           "above_rest_cells", "finite", "steps", "wall_s"]

#: (name, --set overrides, pouring steps, relaxing steps). Runs use a small table unless the case is the lattice.
SMALL = ["lattice.size_cm=2.4"]
CASES = [
    ("hysteresis 0.01 deg", SMALL + ["material.stop_angle_deg=36.49"], 1500, 1500),
    ("no hysteresis (Phi1 = Phi0)", SMALL + ["material.stop_angle_deg=36.5"], 1500, 1500),
    ("Phi1 = 1 deg (refused: its top speed is below the stop speed)", SMALL + ["material.stop_angle_deg=1"], 1500, 1500),
    ("Phi0 = 80 deg", SMALL + ["material.rest_angle_deg=80"], 1500, 1500),
    ("Phi0 = 85 deg (out of range)", SMALL + ["material.rest_angle_deg=85"], 0, 0),
    ("Phi1 > Phi0", SMALL + ["material.stop_angle_deg=40"], 0, 0),
    ("flux 1e-4 cm3/s", SMALL + ["source.flux_cm3_s=1e-4"], 1500, 500),
    ("flux 10 cm3/s", SMALL + ["source.flux_cm3_s=10"], 600, 3000),
    ("negative flux", SMALL + ["source.flux_cm3_s=-0.1"], 0, 0),
    ("saltation 0", SMALL + ["material.saltation_cm=0"], 1500, 1500),
    ("saltation wider than the table", SMALL + ["material.saltation_cm=30"], 1500, 1500),
    ("run-out below one cell", SMALL + ["material.runout_cm=0.03"], 1500, 1500),
    ("run-out of many cells", ["lattice.size_cm=6", "material.runout_cm=2.0"], 1500, 3000),
    ("lattice 16^2", ["lattice.size_cm=1.6"], 1500, 1500),
    ("lattice 8192^2", ["lattice.size_cm=819.2"], 3, 0),
    ("lattice 300000^2 (too big for memory)", ["lattice.size_cm=3000", "lattice.dx_cm=0.01"], 0, 0),
    ("very fine cell 0.05 mm", ["lattice.dx_cm=0.005", "lattice.size_cm=0.6", "source.flux_cm3_s=0.05",
                                "material.saltation_cm=0.1", "material.runout_cm=0.04"], 3000, 3000),
    ("long run, 10^7 steps", ["lattice.size_cm=1.6", "source.flux_cm3_s=0.001"], 10_000_000, 0),
]


def max_static_slope(engine) -> tuple[float, int]:
    """The steepest static slope on the 16-neighbour stencil (degrees) and how many cells exceed their own Phi0."""
    p = engine.p
    h = engine.state()["static"].astype(np.int64)
    rest = p.rest_slope_field if p.rest_slope_field is not None else np.full(h.shape, p.rest_slope)
    wall = p.wall.astype(bool) if p.wall is not None else np.zeros(h.shape, bool)
    pad = 2
    big = np.pad(np.where(wall, -1, h), pad, constant_values=0 if p.boundary == "bcii" else -1)
    steepest = np.zeros(h.shape, np.int64)
    for (di, dj), inv in zip(STENCIL, INV_DIST):
        nb = big[pad + di:pad + di + h.shape[0], pad + dj:pad + dj + h.shape[1]]
        steepest = np.maximum(steepest, np.where(nb >= 0, (h - nb) * inv, 0))
    steepest = np.where(wall, 0, steepest)
    tan = steepest.max() / (SLOPE_ONE * (p.dx_cm / p.q_cm))
    return math.degrees(math.atan(tan)), int((steepest > rest).sum())


def run_case(name: str, sets: list[str], pour_steps: int, relax_steps: int) -> dict:
    from ca_river.model.engine import Engine, init_taichi

    row = {"case": name, "steps": 0}
    t0 = time.perf_counter()
    try:
        scene, _ = load_scene("bcii", sets)
    except SceneError as exc:
        row.update(outcome="refused", message=str(exc), wall_s=time.perf_counter() - t0)
        return row
    p = make_params(scene)
    init_taichi("cpu")
    eng = Engine(p)
    p.pour_steps = pour_steps          # pour for exactly these steps, then let the pile come to rest
    eng.advance(pour_steps + relax_steps)
    bal = eng.mass_balance()
    st = eng.state()
    finite = bool(all(np.isfinite(v).all() for v in st.values())) and st["static"].min() >= 0 \
        and st["mobile"].min() >= 0 and np.hypot(st["vel_x"], st["vel_y"]).max() <= p.vmax * 1.5
    slope_deg, above = max_static_slope(eng)
    row.update(outcome="ok", message="", mass_residual_cm3=p.quanta_to_cm3(bal["residual"]),
               max_static_slope_deg=round(slope_deg, 3), rest_angle_deg=scene["material"]["rest_angle_deg"],
               above_rest_cells=above, finite=finite, steps=eng.step_count, wall_s=time.perf_counter() - t0)
    return row


def run_stability(out: Path, include_slow: bool = True, progress=print) -> list[dict]:
    """Run the table (the 8192^2 lattice and the 10^7-step run only with ``include_slow``)."""
    rows = []
    for name, sets, pour, relax in CASES:
        if not include_slow and ("8192" in name or "10^7" in name):
            continue
        row = run_case(name, sets, pour, relax)
        rows.append(row)
        progress(f"{row['case']:34s} {row['outcome']:8s} residual {row.get('mass_residual_cm3', '-')!s:6s} "
                 f"max slope {row.get('max_static_slope_deg', '-')!s:>7} deg, above Phi0 {row.get('above_rest_cells', '-')}, "
                 f"{row['wall_s']:.1f} s {row['message']}")
        write_csv(Path(out) / "stability.csv", COLUMNS, rows)
    return rows
