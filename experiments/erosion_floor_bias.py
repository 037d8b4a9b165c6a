"""How much of the exact erosion a floored lift delivers, on a run's snapshots, at several Courant numbers.

The erosion lifts ``E dt m (b - tan Phi1) / tan Phi1`` quanta a step (:mod:`ca_river.model.terms.erosion`).
Floored (before session 7), a layer lifted nothing until that reached one quantum, and E dt
halves with the step. For each snapshot of RUN (static and rolling heights), every layer
thicker than ``rules.thick_cm`` on a bed steeper than Phi1 taken as fast, this prints the
floored lift over the exact one (both capped as the rule caps them) at each Courant number
of the river scene (docs/model.md, "The river against the Courant number (session 7)").

Example::

    python experiments/erosion_floor_bias.py /work/runs-main/atrest_s3/snapshots
"""

from __future__ import annotations

import argparse
import os

import numpy as np

from ca_river.model.params import make_params
from ca_river.model.reference import ReferenceStepper
from ca_river.model.scene import load_scene
from ca_river.model.terms.survey import survey


def floored_share(p, ref, snapshot) -> float:
    """Floored over exact erosion on one snapshot (``ref``: a reference stepper for its masks)."""
    h = np.rint(snapshot["static_cm"] / p.q_cm).astype(np.int64)
    m = np.rint(snapshot["mobile_cm"] / p.q_cm).astype(np.int64)
    steepest, _, _, _, room = survey(ref.masks, p, h, m, ref.rest)
    erodes = (steepest > p.stop_slope) & (m > p.thick_quanta)
    excess = np.where(erodes, (steepest - p.stop_slope) * m // p.stop_slope, 0)
    cap = np.minimum(room, h)
    exact = np.minimum(excess * p.erosion_q16 / 65536, cap).sum()
    return float(np.minimum(excess * p.erosion_q16 // 65536, cap).sum() / max(exact, 1e-9))


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("snapshots", help="a run's snapshots/ folder")
    ap.add_argument("--courant", type=float, nargs="+", default=[1.0, 0.5, 0.25])
    ap.add_argument("--first", type=int, default=40, help="first snapshot used")
    ap.add_argument("--every", type=int, default=10, help="use every this many snapshots")
    args = ap.parse_args(argv)
    files = sorted(os.listdir(args.snapshots))[args.first::args.every]
    for courant in args.courant:
        scene, _ = load_scene("river", [f"numerics.courant={courant}"])
        p = make_params(scene)
        ref = ReferenceStepper(p)
        shares = []
        for name in files:
            snap = np.load(os.path.join(args.snapshots, name))
            shares.append(f"{float(snap['time_s']):.0f}s:{floored_share(p, ref, snap):.2f}")
        print(f"courant {courant}: floored / exact erosion  " + " ".join(shares))


if __name__ == "__main__":
    main()
