"""How fast the pile's rolling layer moves, by radius and at the foot, against the run-out's speed.

The paper's radius jump per passage, delta_r of about 4 mm, is the grains' Coulomb run-out on the
flat floor, v^2 / (2 g tan Phi1): grains that reach the foot at vmax = sqrt(2 g tan Phi1 delta_r)
(22.6 cm/s at delta_r = 0.4 cm, the speed that also sets the model's time step). This script grows
a scene to ``T0`` seconds, then samples every ``--every-s`` for ``--duration`` seconds the
mass-weighted speed of the rolling layer (cells with more than ``--wet-cm`` of it) in rings about
the pile's centre, and at its foot (within 0.5 cm inside and 0.3 cm outside the footprint, the
cells with more than 0.05 cm of static ground), and prints the run-out that foot speed implies
(docs/model.md, "How fast the pile's layer reaches the foot (session 15)").

Example (the river scene at 150 s; about 2 minutes)::

    python experiments/pile_speed.py 150
"""

from __future__ import annotations

import argparse
import math
import sys

import numpy as np

from ca_river.model.params import GRAVITY_CM_S2


def ring_speeds(mobile_cm, speed_cm_s, radius_cm, edges_cm, wet_cm: float) -> tuple[np.ndarray, np.ndarray]:
    """Per ring ``[edges[k], edges[k+1])``: the rolling layer's mass-weighted speed summed (speed
    times thickness, cm^2/s), and its thickness summed (cm), over the cells wetter than ``wet_cm``.

    Sums, so that samples add up; their ratio is the ring's mass-weighted speed.

    Examples
    --------
    >>> m = np.array([0.01, 0.03, 0.0, 0.02])
    >>> v = np.array([2.0, 4.0, 9.0, 6.0])
    >>> r = np.array([0.2, 0.4, 0.6, 0.8])
    >>> mv, mm = ring_speeds(m, v, r, [0.0, 0.5, 1.0], 0.005)
    >>> (mv / mm).round(3).tolist()      # (0.01*2 + 0.03*4) / 0.04; the dry cell at 0.6 cm left out
    [3.5, 6.0]
    """
    m, v, r = (np.asarray(a, dtype=np.float64) for a in (mobile_cm, speed_cm_s, radius_cm))
    wet = m > wet_cm
    edges = np.asarray(edges_cm, dtype=np.float64)
    idx = np.digitize(r, edges) - 1
    ok = wet & (idx >= 0) & (idx < edges.size - 1)
    mv = np.bincount(idx[ok], weights=(m * v)[ok], minlength=edges.size - 1)
    mm = np.bincount(idx[ok], weights=m[ok], minlength=edges.size - 1)
    return mv, mm


def runout_cm(speed_cm_s: float, stop_angle_deg: float) -> float:
    """The Coulomb run-out on the flat floor of grains arriving at ``speed_cm_s``: v^2 / (2 g tan Phi1).

    >>> round(runout_cm(22.6, 33.0), 2)     # the scene's vmax gives back its run-out
    0.4
    """
    return speed_cm_s ** 2 / (2.0 * GRAVITY_CM_S2 * math.tan(math.radians(stop_angle_deg)))


def sample(scene_name: str, sets: list[str], t0_s: float, duration_s: float, every_s: float, wet_cm: float,
           edges_cm: np.ndarray) -> dict:
    """Step ``scene_name`` to ``t0_s`` and sample the layer's speed (see the module's docstring)."""
    from ca_river.model.engine import Engine, init_taichi
    from ca_river.model.params import VEL_ONE, make_params
    from ca_river.model.scene import load_scene

    scene, _ = load_scene(scene_name, sets)
    init_taichi("cpu", 1)
    p = make_params(scene)
    eng = Engine(p)
    eng.advance(int(round(t0_s / p.dt_s)))
    ii, jj = np.meshgrid(np.arange(p.nx), np.arange(p.ny), indexing="ij")
    radius = np.hypot(ii - (p.nx - 1) / 2.0, jj - (p.ny - 1) / 2.0) * p.dx_cm
    mv = np.zeros(edges_cm.size - 1)
    mm = np.zeros(edges_cm.size - 1)
    foot = []
    for _ in range(max(1, int(duration_s / every_s))):
        eng.advance(max(1, int(round(every_s / p.dt_s))))
        st = eng.state()
        m = st["mobile"] * p.q_cm
        v = np.hypot(st["vel_x"], st["vel_y"]) / VEL_ONE * p.dx_cm / p.dt_s
        a, b = ring_speeds(m, v, radius, edges_cm, wet_cm)
        mv, mm = mv + a, mm + b
        ground = st["static"] * p.q_cm > 0.05
        if ground.any():
            r_foot = radius[ground].max()
            at = (m > wet_cm) & (radius > r_foot - 0.5) & (radius <= r_foot + 0.3)
            if at.any():
                foot.append(((v[at] * m[at]).sum() / m[at].sum(), float(np.percentile(v[at], 90)), r_foot))
    return {"ring_cm_s": np.where(mm > 0, mv / np.where(mm > 0, mm, 1.0), np.nan), "foot": np.array(foot),
            "vmax_cm_s": p.vmax_cm_s, "stop_angle_deg": scene["material"]["stop_angle_deg"],
            "runout_cm": scene["material"]["runout_cm"]}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("t0", type=float, help="simulated seconds before sampling (s)")
    ap.add_argument("--scene", default="river", help="built-in scene or file (default: river)")
    ap.add_argument("--duration", type=float, default=5.0, help="sampled time (s)")
    ap.add_argument("--every-s", type=float, default=0.05, help="time between samples (s)")
    ap.add_argument("--wet-cm", type=float, default=0.002, help="rolling layer that counts as flow (cm)")
    ap.add_argument("--set", action="append", default=[], metavar="KEY=VALUE", help="further scene keys")
    args = ap.parse_args(argv)
    from ca_river.errors import SceneError

    if args.t0 < 0 or args.duration <= 0 or args.every_s <= 0:
        print("t0 must not be negative; --duration and --every-s must be positive.", file=sys.stderr)
        return 2
    edges = np.arange(0.0, 12.01, 0.5)
    try:
        out = sample(args.scene, args.set, args.t0, args.duration, args.every_s, args.wet_cm, edges)
    except SceneError as err:
        print(err, file=sys.stderr)
        return 2
    print("ring (cm): mass-weighted speed of the rolling layer (cm/s)")
    for k, speed in enumerate(out["ring_cm_s"]):
        if np.isfinite(speed):
            print(f"  {edges[k]:.1f}-{edges[k + 1]:.1f}: {speed:.1f}")
    if out["foot"].size == 0:
        print("no rolling layer reached the foot in the sampled time")
        return 0
    mean, p90, r_foot = out["foot"].mean(axis=0)
    phi1 = out["stop_angle_deg"]
    print(f"foot (footprint r = {r_foot:.2f} cm): {mean:.1f} cm/s mass-weighted, {p90:.1f} cm/s 90th percentile; "
          f"the run-out's speed vmax = {out['vmax_cm_s']:.1f} cm/s; the run-out these speeds imply "
          f"{runout_cm(mean, phi1):.3f} / {runout_cm(p90, phi1):.3f} cm against material.runout_cm = {out['runout_cm']:g}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
