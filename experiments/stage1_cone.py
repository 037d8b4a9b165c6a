"""Stage 1: a round cone at Phi0 grown from a point source on the open table.

Measures, for one run of the ``bcii`` scene (crater off unless ``--saltation``):

- the footprint radius in 36 azimuth bins (where the static height, read along rays
  from the impact point with bilinear interpolation, first falls below ``--foot-mm``),
  and its largest relative deviation from the mean (criterion: < 5 %);
- the flank slope: a least-squares fit of static height against radius between
  0.3 R and 0.8 R, overall and per 45-degree octant (criterion: Phi0 within 1 deg);
- the median share of the mass that is mobile, sampled every ``--sample-s`` over the
  second half of the pour (criterion: < 1-2 %);
- the exact mass residual (must be 0);
- with ``--pour-s``: the source stops, the pile relaxes ``--relax-s`` more, then the
  largest static slope on the 16-neighbour stencil relative to each cell's own Phi0
  (integer test of the engine's pass 1; criterion: no cell above);
- with ``--runout``: a strip of mobile mass leaving at vmax over a flat floor, and
  where it stops (criterion: delta_r = runout_cm, to about a cell);
- with ``--saltation``: the crater depth (the apex's deficit below the highest
  point of the pile) against time.

Example::

    TI_SKIP_VERSION_CHECK=ON PYTHONPATH=. python experiments/stage1_cone.py \
        --duration 80 --pour-s 70 --runout
"""

from __future__ import annotations

import argparse
import math
import sys
import time

import numpy as np

from ca_river.model.engine import Engine, init_taichi
from ca_river.model.params import INV_DIST, STENCIL, VEL_ONE, make_params
from ca_river.observe.river import bilinear
from ca_river.model.scene import load_scene


def footprint(h_cm: np.ndarray, ci: float, cj: float, dx: float, foot_cm: float,
              bins: int = 36, rays_per_bin: int = 8):
    """Foot radius (cm) per azimuth bin: first crossing of foot_cm along rays, interpolated."""
    n = h_cm.shape[0]
    rmax = n / 2.0
    rs = np.arange(0.0, rmax, 0.1)
    radii = np.zeros(bins)
    for b in range(bins):
        vals = []
        for r_ in range(rays_per_bin):
            th = 2 * math.pi * (b + (r_ + 0.5) / rays_per_bin) / bins
            prof = bilinear(h_cm, ci + rs * math.cos(th), cj + rs * math.sin(th), clip=True)
            below = np.nonzero(prof < foot_cm)[0]
            if len(below) == 0:
                vals.append(rs[-1]); continue
            k = below[0]
            if k == 0:
                vals.append(0.0); continue
            a, c = prof[k - 1], prof[k]
            vals.append(rs[k - 1] + (a - foot_cm) / (a - c) * (rs[k] - rs[k - 1]))
        radii[b] = np.mean(vals) * dx
    return radii


def flank(h_cm: np.ndarray, ci: float, cj: float, dx: float, R_cm: float, sectors: int = 8):
    """Flank angle (deg) from a fit of h(r) over 0.3 R..0.8 R: overall and per sector."""
    n = h_cm.shape[0]
    ii, jj = np.meshgrid(np.arange(n), np.arange(n), indexing="ij")
    r = np.hypot(ii - ci, jj - cj) * dx
    th = np.mod(np.arctan2(jj - cj, ii - ci), 2 * math.pi)
    sel = (r >= 0.3 * R_cm) & (r <= 0.8 * R_cm)

    def fit(mask):
        if mask.sum() < 3:
            return float("nan")
        slope = np.polyfit(r[mask], h_cm[mask], 1)[0]
        return math.degrees(math.atan(-slope))

    overall = fit(sel)
    per = [fit(sel & (th >= 2 * math.pi * s / sectors) & (th < 2 * math.pi * (s + 1) / sectors))
           for s in range(sectors)]
    return overall, per


def max_static_slope(static: np.ndarray, rest: np.ndarray) -> tuple[float, int]:
    """Largest (steepest 16-neighbour slope / own Phi0 slope), as the engine's pass 1 computes it."""
    s64 = static.astype(np.int64)
    n0, n1 = s64.shape
    pad = np.zeros((n0 + 4, n1 + 4), dtype=np.int64)   # open table: off the lattice is height 0
    pad[2:-2, 2:-2] = s64
    steepest = np.zeros_like(s64)
    for (di, dj), inv in zip(STENCIL, INV_DIST):
        nb = pad[2 + di:2 + di + n0, 2 + dj:2 + dj + n1]
        steepest = np.maximum(steepest, (s64 - nb) * inv)
    over = int((steepest > rest).sum())
    return float((steepest / rest).max()), over


def run_cone(args) -> dict:
    sets = [f"lattice.size_cm={args.size}", f"lattice.dx_cm={args.dx}", f"source.flux_cm3_s={args.flux}",
            f"run.seed={args.seed}", f"rules.saltation={'true' if args.saltation else 'false'}"]
    if args.pour_s is not None:
        sets.append(f"source.pour_s={args.pour_s}")
    sets += args.set
    scene, _ = load_scene("bcii", sets)
    p = make_params(scene)
    eng = Engine(p)
    n = p.nx
    ci = cj = (n - 1) / 2.0
    mat = scene["material"]
    phi0 = mat["rest_angle_deg"]
    print(f"# lattice {n}^2, dt {p.dt_s * 1e3:.3f} ms, vmax {p.vmax_cm_s:.1f} cm/s, saltation {p.saltation}, "
          f"sets {sets}", flush=True)
    steps_total = round(args.duration / p.dt_s)
    sample = max(1, round(args.sample_s / p.dt_s))
    pour_end = p.pour_steps
    shares, shares_pour, crater = [], [], []
    t0 = time.time()
    done = 0
    while done < steps_total:
        k = min(sample, steps_total - done)
        eng.advance(k)
        done += k
        st = eng.state()
        tot = int(st["static"].sum(dtype=np.int64) + st["mobile"].sum(dtype=np.int64))
        mob = int(st["mobile"].sum(dtype=np.int64))
        t = done * p.dt_s
        if tot > 0:
            shares.append((t, mob / tot))
        if args.saltation:
            h = st["static"]
            c = int(round(ci))
            crater.append((t, (h.max() - h[c, c]) * p.q_cm))
    wall = time.time() - t0
    st = eng.state()
    h_cm = st["static"] * p.q_cm
    radii = footprint(h_cm, ci, cj, p.dx_cm, args.foot_mm / 10.0)
    R = radii.mean()
    dev = np.abs(radii - R).max() / R
    overall, per = flank(h_cm, ci, cj, p.dx_cm, R)
    # the mobile share while pouring, over the second half of the pour
    t_pour = min(args.duration, pour_end * p.dt_s)
    sh = np.array([s for t, s in shares if t_pour / 2 <= t <= t_pour])
    mb = eng.mass_balance()
    res = dict(R=R, dev=dev, flank=overall, per=per, share_med=float(np.median(sh)) if len(sh) else float("nan"),
               share_max=float(sh.max()) if len(sh) else float("nan"), residual=mb["residual"],
               centre=h_cm[int(round(ci)), int(round(cj))], phi0=phi0)
    print(f"t = {args.duration:g} s simulated in {wall:.1f} s wall ({steps_total} steps), outflow {mb['outflow']} quanta")
    print("foot radius per 10 deg bin (cm):", " ".join(f"{x:.2f}" for x in radii))
    print(f"foot radius mean {R:.3f} cm = {R / p.dx_cm:.1f} cells; max |dev|/mean = {100 * dev:.2f} %  (pass < 5 %)")
    print(f"flank (0.3R-0.8R fit) = {overall:.2f} deg, target Phi0 = {phi0:g} (pass within 1 deg)")
    print("flank per octant (deg):", " ".join(f"{x:.2f}" for x in per))
    print(f"centre height {res['centre']:.3f} cm = {res['centre'] / (R * math.tan(math.radians(phi0))):.3f} R tan(Phi0)")
    print(f"mobile share during the pour's 2nd half: median {100 * res['share_med']:.3f} %, max "
          f"{100 * res['share_max']:.3f} %  (pass: median < 1-2 %)")
    print(f"mass residual {mb['residual']} quanta (injected {mb['injected']})")
    if args.pour_s is not None and args.duration > args.pour_s:
        rest = p.rest_slope_field if p.quenched_noise else np.full((n, n), p.rest_slope, dtype=np.int64)
        ratio, over = max_static_slope(st["static"], rest)
        res["max_ratio"], res["over"] = ratio, over
        res["mobile_left"] = int(st["mobile"].sum())
        print(f"after the source stopped at {args.pour_s:g} s and {args.duration - args.pour_s:g} s of relaxation: "
              f"mobile left {res['mobile_left']} quanta; max static slope / own tan(Phi0) = {ratio:.4f}; "
              f"cells above Phi0: {over}")
    if args.saltation:
        print("crater depth (highest static point minus apex, cm) vs t:",
              " ".join(f"{t:.0f}s:{d:.3f}" for t, d in crater[:: max(1, len(crater) // 12)]))
        print(f"saltation distance {mat['saltation_cm']:g} cm vs foot radius {R:.2f} cm")
    return res


def run_runout(args) -> dict:
    """A 1-cell-wide strip of mobile mass leaving at vmax along +x over a flat floor."""
    sets = [f"lattice.size_cm={args.runout_size}", f"lattice.dx_cm={args.dx}", "source.flux_cm3_s=0",
            f"run.seed={args.seed}", "rules.saltation=false"] + args.set
    scene, _ = load_scene("bcii", sets)
    p = make_params(scene)
    out = {}
    for thick_mm in args.runout_mm:
        eng = Engine(p)
        n = p.nx
        st = {k: np.zeros((n, n), dtype=np.int32) for k in ("static", "mobile", "vel_x", "vel_y")}
        x0 = n // 4
        q = round(thick_mm / 10.0 / p.q_cm)
        st["mobile"][x0, n // 4: 3 * n // 4] = q
        st["vel_x"][x0, n // 4: 3 * n // 4] = p.vmax
        eng.load_state(st)
        for _ in range(200):
            eng.advance(50)
            if eng.state()["mobile"].sum() == 0:
                break
        s = eng.state()
        prof = s["static"][:, n // 4 + 2: 3 * n // 4 - 2].sum(axis=1).astype(float)
        x = np.arange(n) - x0
        mean = (prof * x).sum() / prof.sum()
        cum = np.cumsum(prof) / prof.sum()
        x95 = x[np.searchsorted(cum, 0.95)]
        xmax = x[np.nonzero(prof)[0].max()]
        ideal = scene["material"]["runout_cm"] / p.dx_cm
        out[thick_mm] = (mean, x95, xmax)
        print(f"run-out, strip {thick_mm:g} mm thick at vmax: deposit centroid {mean:.2f} cells, 95 % within "
              f"{x95} cells, furthest {xmax} cells, mobile left {int(s['mobile'].sum())}, "
              f"{eng.step_count} steps (delta_r = {ideal:g} cells)")
    return out


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--size", type=float, default=8.0, help="lattice side (cm)")
    ap.add_argument("--dx", type=float, default=0.1, help="cell size (cm)")
    ap.add_argument("--flux", type=float, default=0.5, help="flux (cm^3/s)")
    ap.add_argument("--duration", type=float, default=60.0, help="simulated time (s)")
    ap.add_argument("--pour-s", type=float, default=None, help="stop the source at this time (s)")
    ap.add_argument("--sample-s", type=float, default=0.25, help="sampling interval of the mobile share (s)")
    ap.add_argument("--foot-mm", type=float, default=1.0, help="static height that marks the foot (mm)")
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--saltation", action="store_true", help="crater on (rules.saltation=true)")
    ap.add_argument("--runout", action="store_true", help="also run the flat-floor run-out test")
    ap.add_argument("--runout-only", action="store_true")
    ap.add_argument("--runout-mm", type=float, nargs="+", default=[0.2, 1.0], help="strip thicknesses (mm)")
    ap.add_argument("--runout-size", type=float, default=4.0)
    ap.add_argument("--threads", type=int, default=None)
    ap.add_argument("--set", action="append", default=[], help="extra scene override KEY=VALUE")
    args = ap.parse_args(argv)
    init_taichi("cpu", args.threads)
    if not args.runout_only:
        run_cone(args)
    if args.runout or args.runout_only:
        run_runout(args)


if __name__ == "__main__":
    sys.exit(main())
