"""Which rule acts per step: a rolling layer on a uniform slope at several Courant numbers.

The rules are in physical units, so a layer's heading, speed and spread after a given
time must not depend on ``numerics.courant`` (docs/model.md, "The river against the
Courant number (session 7)"). Two small engines per Courant number, erosion and the
source off, quenched noise off, static ground a plane at ``--slope-deg`` (between Phi1
and Phi0: no failure, the layer keeps moving):

- ``turn``: a sheet of rolling grains over the whole plane, launched across the slope at
  ``--speed`` of vmax; the mass-weighted heading of the sheet's central part against time
  (physics: it turns towards the fall line at g sin(Delta) tan(slope) / |v| per second,
  whatever the step); closed edges (``boundary.kind=box``), so the plane does not fail at its edges;
- ``slide``: the same sheet launched down the fall line; its acceleration (physics:
  g (tan(slope) - mu(m)), the same at any step; every integer division of the velocity,
  rounded towards zero, takes up to one velocity unit (dx / 4096 per step) a step: a drag
  of dx / (4096 dt^2) that grows fourfold when the step halves);
- ``stream``: a narrow strip (``--width`` cells) moving down the fall line; its lateral
  spread (the standard deviation across the fall line, and along it: donor-cell diffusion,
  D ~ v dx (1 - C) / 2, spreads along the motion) and how far its centre of mass went,
  against time;
- ``failure``: a plane just below Phi0 with a notch cut at its foot; how far up the plane
  the static ground has failed against time (a front that climbs one cell per step climbs
  dx / dt = vmax / courant per second).

Example::

    python experiments/courant_diagnosis.py --courant 0.25 0.5 1.0
"""

from __future__ import annotations

import argparse
import math
import os

import numpy as np

os.environ.setdefault("TI_SKIP_VERSION_CHECK", "ON")

from ca_river.model.engine import Engine, init_taichi  # noqa: E402
from ca_river.model.params import make_params  # noqa: E402
from ca_river.model.scene import load_scene  # noqa: E402

BASE = ["boundary.kind=box", "source.flux_cm3_s=0", "rules.quenched_noise_deg=0", "rules.erosion_per_s=0"]


def plane_engine(courant: float, size_cm: float, extra=()):
    """An engine on a ``size_cm`` table with nothing poured, at ``courant``."""
    scene, _ = load_scene("bcii", BASE + [f"lattice.size_cm={size_cm}", f"numerics.courant={courant}", *extra])
    init_taichi("cpu")
    return Engine(make_params(scene))


def plane(p, slope_deg: float, azimuth_deg: float) -> np.ndarray:
    """Static heights (quanta) of a plane falling at ``slope_deg`` towards ``azimuth_deg``."""
    ii, jj = np.meshgrid(np.arange(p.nx), np.arange(p.ny), indexing="ij")
    qpc = round(p.dx_cm / p.q_cm)
    tan = math.tan(math.radians(slope_deg)) * qpc
    a = math.radians(azimuth_deg)
    along = ii * math.cos(a) + jj * math.sin(a)
    return np.rint((along.max() - along) * tan + 4 * qpc).astype(np.int32)


def heading_of(st, mask) -> tuple[float, float]:
    """(mass-weighted heading in degrees, mass-weighted speed in velocity units) over ``mask``."""
    m = st["mobile"][mask].astype(float)
    vx = (st["vel_x"][mask] * m).sum() / max(m.sum(), 1)
    vy = (st["vel_y"][mask] * m).sum() / max(m.sum(), 1)
    return math.degrees(math.atan2(vy, vx)), math.hypot(vx, vy)


def turn_run(courant, args, launch_deg=90.0):
    """Heading (deg from the fall line +x) and speed (cm/s) of a sheet launched at ``launch_deg``
    from the fall line (90: across the slope, along +y)."""
    eng = plane_engine(courant, args.size, args.sets)
    p = eng.p
    st = {"static": plane(p, args.slope_deg, 0.0)}
    st["mobile"] = np.full((p.nx, p.ny), args.thick, np.int32)
    v, a = round(args.speed * p.vmax), math.radians(launch_deg)
    st["vel_x"] = np.full((p.nx, p.ny), round(v * math.cos(a)), np.int32)
    st["vel_y"] = np.full((p.nx, p.ny), round(v * math.sin(a)), np.int32)
    eng.load_state(st)
    c = p.nx // 2
    box = np.zeros((p.nx, p.ny), bool)
    box[c - 5:c + 5, c - 5:c + 5] = True
    rows = []
    for t in args.times:
        eng.advance(int(round(t / p.dt_s)) - eng.step_count)
        ang, sp = heading_of(eng.state(), box)
        rows.append((t, ang, sp * p.dx_cm / p.dt_s / 4096))
    return rows


def stream_run(courant, args):
    """Centre of mass travel, spread across and along (cm) of a strip moving down the fall line."""
    eng = plane_engine(courant, args.size, args.sets)
    p = eng.p
    a = math.radians(args.azimuth)
    st = {"static": plane(p, args.slope_deg, args.azimuth)}
    ii, jj = np.meshgrid(np.arange(p.nx), np.arange(p.ny), indexing="ij")
    c = p.nx // 4
    along = (ii - c) * math.cos(a) + (jj - c) * math.sin(a)
    across = -(ii - c) * math.sin(a) + (jj - c) * math.cos(a)
    strip = (np.abs(across) <= args.width / 2) & (np.abs(along) <= 3)
    st["mobile"] = np.where(strip, args.thick, 0).astype(np.int32)
    v = round(args.speed * p.vmax)
    st["vel_x"] = np.where(strip, round(v * math.cos(a)), 0).astype(np.int32)
    st["vel_y"] = np.where(strip, round(v * math.sin(a)), 0).astype(np.int32)
    eng.load_state(st)
    rows = []
    for t in args.times:
        eng.advance(int(round(t / p.dt_s)) - eng.step_count)
        m = eng.state()["mobile"].astype(float)
        total = max(m.sum(), 1)
        x_along = (m * along).sum() / total
        y_mean = (m * across).sum() / total
        y_std = math.sqrt(max((m * (across - y_mean) ** 2).sum() / total, 0))
        x_std = math.sqrt(max((m * (along - x_along) ** 2).sum() / total, 0))
        rows.append((t, x_along * p.dx_cm, y_std * p.dx_cm, x_std * p.dx_cm, total / (strip.sum() * args.thick)))
    return rows


def failure_run(courant, args):
    """How far up a plane at ``--slope-deg`` (just below Phi0) its static ground has failed (cm),
    against time, after a notch ``--notch`` cells deep is cut at its foot."""
    eng = plane_engine(courant, args.size, args.sets)
    p = eng.p
    h = plane(p, args.slope_deg, 0.0)
    qpc = round(p.dx_cm / p.q_cm)
    foot = p.nx - 3
    h[foot:, :] = np.maximum(h[foot:, :] - args.notch * qpc, 0)
    zeros = np.zeros((p.nx, p.ny), np.int32)
    eng.load_state({"static": h, "mobile": zeros, "vel_x": zeros, "vel_y": zeros})
    rows = []
    for t in args.times:
        eng.advance(int(round(t / p.dt_s)) - eng.step_count)
        st = eng.state()
        lowered = (st["static"] < h)[:foot, p.ny // 2]
        reach = (foot - np.nonzero(lowered)[0].min()) * p.dx_cm if lowered.any() else 0.0
        rows.append((t, reach, st["mobile"].sum() * p.quanta_volume_cm3))
    return rows


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--courant", type=float, nargs="+", default=[0.25, 0.5, 1.0])
    ap.add_argument("--size", type=float, default=6.0, help="table size (cm)")
    ap.add_argument("--slope-deg", type=float, default=35.0)
    ap.add_argument("--azimuth", type=float, default=0.0, help="the stream's fall line (deg from +x)")
    ap.add_argument("--thick", type=int, default=200, help="layer thickness (quanta)")
    ap.add_argument("--speed", type=float, default=0.5, help="launch speed (fraction of vmax)")
    ap.add_argument("--width", type=float, default=2.0, help="strip width (cells)")
    ap.add_argument("--times", type=float, nargs="+", default=[0.02, 0.05, 0.1, 0.15])
    ap.add_argument("--notch", type=float, default=2.0, help="depth of the notch at the foot (cells; failure)")
    ap.add_argument("--set", dest="sets", action="append", default=[], metavar="KEY=VALUE",
                    help="a scene key for every engine (repeatable)")
    ap.add_argument("--what", choices=["turn", "slide", "stream", "failure"], default="turn")
    args = ap.parse_args(argv)
    for courant in args.courant:
        if args.what == "slide":
            rows = turn_run(courant, args, launch_deg=0.0)
            for (t0, _, v0), (t1, _, v1) in zip(rows, rows[1:]):
                print(f"slide courant={courant} t={t0:.3f}-{t1:.3f}s speed={v0:5.2f}->{v1:5.2f}cm/s "
                      f"acceleration={(v1 - v0) / (t1 - t0):6.1f}cm/s2")
        elif args.what == "turn":
            for t, ang, sp in turn_run(courant, args):
                print(f"turn courant={courant} t={t:.3f}s heading={ang:6.1f}deg speed={sp:5.1f}cm/s")
        elif args.what == "failure":
            for t, reach, mobile in failure_run(courant, args):
                print(f"failure courant={courant} t={t:.4f}s failed_up_to={reach:5.2f}cm rolling={mobile:6.3f}cm3")
        else:
            for t, x, ys, xs, kept in stream_run(courant, args):
                print(f"stream courant={courant} az={args.azimuth} t={t:.3f}s travel={x:5.2f}cm "
                      f"spread_across={ys:5.3f}cm spread_along={xs:5.3f}cm moving={kept:4.2f}")


if __name__ == "__main__":
    main()
