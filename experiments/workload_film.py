"""What keeps the default pile's blocks awake: the rolling layer's thickness and speed.

Grows the default BCII pile on the 20 cm table (one thread) for SIM_S simulated seconds,
then samples 200 steps and prints, over the footprint's cell-steps, how thick the rolling
layer is (in quanta; a grain, 0.02 cm, is 51 quanta) and how fast it moves.

    python experiments/workload_film.py 200      # r = 5 cm
"""

from __future__ import annotations

import os
import sys

import numpy as np

os.environ.setdefault("TI_SKIP_VERSION_CHECK", "ON")

from ca_river.model.engine import Engine, init_taichi  # noqa: E402
from ca_river.observe.observables import FOOT_THRESHOLD_CM, footprint_radius_cm  # noqa: E402
from ca_river.model.params import make_params  # noqa: E402
from ca_river.model.scene import load_scene  # noqa: E402


def main() -> None:
    sim_s = float(sys.argv[1]) if len(sys.argv) > 1 else 200.0
    scene, _ = load_scene("bcii", ["lattice.size_cm=20"])
    p = make_params(scene)
    init_taichi("cpu", threads=1)
    eng = Engine(p)
    eng.advance(int(sim_s / p.dt_s))
    h = eng.state()["static"]
    foot = h * p.q_cm > FOOT_THRESHOLD_CM
    print(f"t = {sim_s} s, r = {footprint_radius_cm(h * p.q_cm, p.dx_cm):.2f} cm, {foot.sum()} footprint cells")
    mobs, speeds = [], []
    for _ in range(200):
        eng.advance(1)
        mobs.append(eng.mobile.to_numpy()[foot])
        speeds.append(np.hypot(eng.vel_x.to_numpy(), eng.vel_y.to_numpy())[foot])
    m, v = np.concatenate(mobs), np.concatenate(speeds) / p.vmax * p.vmax_cm_s
    grain = 0.02 / p.q_cm
    print(f"a grain (0.02 cm) is {grain:.0f} quanta; stop speed {p.stop_speed / p.vmax * p.vmax_cm_s:.1f} cm/s")
    print(f"mobile == 0: {(m == 0).mean():.3f} of the footprint's cell-steps")
    for lo, hi in [(1, 1), (2, 4), (5, 16), (17, int(grain)), (int(grain) + 1, None)]:
        sel = (m >= lo) & ((m <= hi) if hi else True)
        label = f"{lo}-{hi}" if hi else f">{lo - 1}"
        print(f"mobile {label:>6} quanta: {sel.mean():.3f}, mean speed {v[sel].mean() if sel.any() else 0:.2f} cm/s")
    rolling = m > 0
    print(f"where rolling: median {np.median(m[rolling]):.0f} quanta, mean {m[rolling].mean() * p.q_cm:.4f} cm; "
          f"thinner than a grain {(m[rolling] <= grain).mean():.3f}")


if __name__ == "__main__":
    main()
