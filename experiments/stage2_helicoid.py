"""Stage 2 (and 3): does an imposed helicoidal step migrate one way at the mass-balance rate?

Initial state (``--init helicoid``): a cone at Phi0 whose foot radius rises by
``delta_r`` per turn, r_f(theta) = R0 + delta_r * ((theta - theta_s) mod 2 pi) / 2 pi,
so the surface steps down by about delta_r tan Phi0 across the azimuth theta_s going
counter-clockwise (+theta): the freshly covered side is at theta_s-, the side not covered
for a full turn at theta_s+. A crater of radius ``--crater-cm`` is cut at the apex: its
floor lies ``--crater-depth-cm`` below the lowest point of its rim, which is at the step.
The mass balance then predicts that the step migrates towards +theta at
omega = 2 F / (r^2 delta_r tan Phi0).  ``--init flat`` starts from an empty table
(stage 3: a spontaneous river, direction by seed).

Printed every ``--print-s`` of simulated time (windows of that length):

- ``foot``: azimuth (deg, unwrapped) of the mobile mass in the annulus at the foot
  (R - 0.6 cm .. R + 0.4 cm, R the footprint radius), averaged over the window: the
  busiest +-30 deg sector's circular mean; ``share``: the fraction of the annulus's
  mobile mass inside +-30 deg of it (isotropic: 0.17);
- ``step``: azimuth (deg, unwrapped) of the height step on the circle r = 0.6 R: the
  theta_s of the best least-squares sawtooth h = a + b ((theta - theta_s) mod 2 pi);
  ``stepq``: the step's size from that fit (cm);
- ``s_riv`` / ``s_far``: the radial flank slope (deg, fit over 0.3-0.8 R) inside +-20 deg
  of the foot-flux azimuth and in the 60 deg sector opposite it;
- ``w_pred``: 2F/(r^2 delta_r tan Phi0) at the current R.

Summary: revolutions of foot and step, omega measured (fit of unwrapped azimuth vs time)
against the prediction integrated over the run (``omega_law_ratio`` = measured angle /
predicted angle), and direction consistency (share of windows whose azimuth moved the
same way as the net motion).

Example::

    TI_SKIP_VERSION_CHECK=ON PYTHONPATH=. python experiments/stage2_helicoid.py --duration 120 --seed 1
"""

from __future__ import annotations

import argparse
import math
import sys
import time

import numpy as np

from ca_river.model.engine import Engine, init_taichi
from ca_river.model.initial import helicoid_state
from ca_river.model.params import make_params
from ca_river.observe.river import bilinear
from ca_river.model.scene import load_scene

FOOT_CM = 0.04


def build_helicoid(p, scene, R0, delta_r, theta_s, crater_r, crater_depth, mirror=False):
    st = helicoid_state(p, scene, R0, delta_r, theta_s, crater_r, crater_depth)
    if mirror:   # the step faces the other way: omega < 0 predicted
        st = {k: np.ascontiguousarray(v[::-1, :]) for k, v in st.items()}
    return st


class Geometry:
    def __init__(self, n, dx):
        c = (n - 1) / 2.0
        self.c = c
        ii, jj = np.meshgrid(np.arange(n), np.arange(n), indexing="ij")
        self.r = np.hypot(ii - c, jj - c) * dx
        self.th = np.mod(np.arctan2(jj - c, ii - c), 2 * math.pi)
        self.bin36 = (self.th / (2 * math.pi) * 36).astype(int) % 36
        self.dx = dx
        t = np.linspace(0, 2 * math.pi, 360, endpoint=False)
        self.t360 = t
        # sawtooth basis: for candidate theta_s, phase = (t - theta_s) mod 2pi
        self.phase = np.mod(t[None, :] - t[:, None], 2 * math.pi)   # [cand, t]


def foot_hist(geo, mobile, R):
    sel = (geo.r > R - 0.6) & (geo.r < R + 0.4)
    return np.bincount(geo.bin36[sel], weights=mobile[sel].astype(float), minlength=36)


def busiest(hist):
    """Circular mean of the busiest +-30 deg sector (7 bins of 10 deg), and its share."""
    tot = hist.sum()
    if tot <= 0:
        return float("nan"), float("nan")
    k = np.arange(36)
    win = np.array([hist[(k + d) % 36] for d in range(-3, 4)]).sum(axis=0)
    b = int(np.argmax(win))
    idx = [(b + d) % 36 for d in range(-3, 4)]
    ang = (np.array(idx) + 0.5) * 2 * math.pi / 36
    wts = hist[idx]
    mean = math.atan2((wts * np.sin(ang)).sum(), (wts * np.cos(ang)).sum())
    return mean % (2 * math.pi), float(win[b] / tot)


def step_azimuth(geo, h_cm, R, hand=0):
    rr = 0.6 * R / geo.dx
    prof = bilinear(h_cm, geo.c + rr * np.cos(geo.t360), geo.c + rr * np.sin(geo.t360), clip=True)
    # least squares h = a + b * phase for each candidate; pick the smallest residual with b > 0
    ph = geo.phase
    pm = ph.mean(axis=1, keepdims=True)
    hm = prof.mean()
    cov = ((ph - pm) * (prof[None, :] - hm)).sum(axis=1)
    var = ((ph - pm) ** 2).sum(axis=1)
    b = cov / var
    res = ((prof[None, :] - hm - b[:, None] * (ph - pm)) ** 2).sum(axis=1)
    # hand = +1: only sawtooths rising towards +theta (the imposed helicoid); -1: mirrored; 0: either
    if hand > 0:
        res = np.where(b > 0, res, np.inf)
    elif hand < 0:
        res = np.where(b < 0, res, np.inf)
    k = int(np.argmin(res))
    return geo.t360[k], b[k] * 2 * math.pi, prof


def sector_slope(geo, h_cm, R, centre, half_width):
    d = np.abs(np.mod(geo.th - centre + math.pi, 2 * math.pi) - math.pi)
    sel = (geo.r >= 0.3 * R) & (geo.r <= 0.8 * R) & (d <= half_width)
    if sel.sum() < 5:
        return float("nan")
    return math.degrees(math.atan(-np.polyfit(geo.r[sel], h_cm[sel], 1)[0]))


def unwrap_series(a):
    a = np.array(a, dtype=float)
    ok = ~np.isnan(a)
    out = np.full_like(a, np.nan)
    if ok.sum():
        out[ok] = np.unwrap(a[ok])
    return out


def consistency(u):
    d = np.diff(u[~np.isnan(u)])
    if len(d) == 0:
        return float("nan")
    net = np.sign(d.sum()) or 1.0
    return float((np.sign(d) == net).mean())


def run(args):
    sets = [f"lattice.size_cm={args.size}", f"lattice.dx_cm={args.dx}", f"source.flux_cm3_s={args.flux}",
            f"run.seed={args.seed}"] + args.set
    scene, _ = load_scene("bcii", sets)
    p = make_params(scene)
    eng = Engine(p)
    n = p.nx
    geo = Geometry(n, p.dx_cm)
    mat = scene["material"]
    tan0 = math.tan(math.radians(mat["rest_angle_deg"]))
    delta_r = mat["runout_cm"] if args.delta_r is None else args.delta_r
    theta_s = math.radians(args.theta_s)
    if args.init == "helicoid":
        st = build_helicoid(p, scene, args.R0, delta_r, theta_s, args.crater_cm, args.crater_depth_cm, args.mirror)
        eng.load_state(st)
        eng.set_counters(int(st["static"].sum(dtype=np.int64)), 0)   # the imposed pile counts as injected
    print(f"# {n}^2 cells, dt {p.dt_s * 1e3:.3f} ms, init {args.init} R0 {args.R0} cm delta_r {delta_r} cm "
          f"theta_s {args.theta_s} deg, crater {args.crater_cm} cm / {args.crater_depth_cm} cm, sets {sets}", flush=True)
    steps_win = max(1, round(args.print_s / p.dt_s))
    sub = max(1, round(args.sample_s / p.dt_s))
    total = round(args.duration / p.dt_s)
    rows = []
    t0 = time.time()
    done = 0
    print(f"{'t_s':>6} {'R_cm':>5} {'foot':>7} {'share':>5} {'step':>7} {'stepq':>6} {'s_riv':>6} "
          f"{'s_far':>6} {'w_pred':>7} {'mob%':>5}", flush=True)
    while done < total:
        hist = np.zeros(36)
        k = 0
        while k < steps_win and done < total:
            s = min(sub, steps_win - k, total - done)
            eng.advance(s)
            k += s
            done += s
            st = eng.state()
            h_cm = st["static"] * p.q_cm
            R = math.sqrt(np.count_nonzero(h_cm > FOOT_CM) * p.dx_cm ** 2 / math.pi)
            hist += foot_hist(geo, st["mobile"], R)
        t = done * p.dt_s
        if k < steps_win // 2:
            break   # a short last window would only add noise
        foot, share = busiest(hist)
        step, stepq, _ = step_azimuth(geo, h_cm, R, args.step_hand)
        if math.isnan(foot):
            s_riv = s_far = float("nan")
        else:
            s_riv = sector_slope(geo, h_cm, R, foot, math.radians(20))
            s_far = sector_slope(geo, h_cm, R, foot + math.pi, math.radians(30))
        w_pred = 2 * args.flux / (R * R * delta_r * tan0) if R > 0 else float("nan")
        if args.mirror:
            w_pred = -w_pred
        mob = st["mobile"].sum() / max(1, st["static"].sum() + st["mobile"].sum())
        rows.append((t, R, foot, share, step, stepq, s_riv, s_far, w_pred, mob))
        print(f"{t:6.1f} {R:5.2f} {math.degrees(foot) if not math.isnan(foot) else float('nan'):7.1f} {share:5.2f} "
              f"{math.degrees(step):7.1f} {stepq:6.3f} {s_riv:6.2f} {s_far:6.2f} {w_pred:7.4f} {100 * mob:5.2f}",
              flush=True)
    wall = time.time() - t0
    a = np.array(rows, dtype=float)
    t = a[:, 0]
    skip = t > args.skip_s
    res = {}
    print(f"# {args.duration:g} s simulated in {wall:.0f} s wall; mass residual {eng.mass_balance()['residual']}")
    pred_angle = float(np.sum(a[skip, 8] * args.print_s))
    for name, col in (("foot", 2), ("step", 4)):
        u = unwrap_series(a[:, col])
        us = u[skip]
        ts = t[skip]
        ok = ~np.isnan(us)
        if ok.sum() < 3:
            print(f"{name}: too few windows"); continue
        net = us[ok][-1] - us[ok][0]
        w_fit = np.polyfit(ts[ok], us[ok], 1)[0]
        ratio = net / pred_angle
        cons = consistency(us)
        res[name] = dict(turns=net / (2 * math.pi), omega=w_fit, ratio=ratio, cons=cons)
        print(f"{name}: net {math.degrees(net):8.1f} deg = {net / (2 * math.pi):+.2f} turns after t > {args.skip_s:g} s; "
              f"omega fit {w_fit:+.4f} rad/s vs predicted mean {pred_angle / (ts[ok][-1] - ts[ok][0] + args.print_s):.4f}; "
              f"omega_law_ratio {ratio:+.2f}; direction consistency {cons:.2f}")
    # the step's size over time (signed: > 0 rises towards +theta, the unmirrored helicoid)
    marks = [tm for tm in (2, 6, 10, 16, 20, 30, 40, 50, 60, 80, 100, 120) if tm <= t[-1] + 1e-9]
    sq = [float(a[np.argmin(np.abs(t - tm)), 5]) for tm in marks]
    res["stepq"] = dict(zip(marks, sq))
    print("stepq over time (cm): " + ", ".join(f"{tm:g}s {v:+.3f}" for tm, v in zip(marks, sq)))
    sh = a[skip, 3]
    res["share"] = float(np.nanmedian(sh))
    res["s_riv"] = float(np.nanmedian(a[skip, 6]))
    res["s_far"] = float(np.nanmedian(a[skip, 7]))
    print(f"foot share within +-30 deg: median {res['share']:.2f} (isotropic 0.17); slope river {res['s_riv']:.2f} deg "
          f"vs far {res['s_far']:.2f} deg (medians); R {a[0, 1]:.2f} -> {a[-1, 1]:.2f} cm; "
          f"predicted turns {pred_angle / (2 * math.pi):.2f}")
    if args.save:
        np.savez_compressed(args.save, rows=a, **eng.state())
    return res


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--init", choices=("helicoid", "flat"), default="helicoid")
    ap.add_argument("--size", type=float, default=12.0, help="lattice side (cm)")
    ap.add_argument("--dx", type=float, default=0.1)
    ap.add_argument("--flux", type=float, default=0.5)
    ap.add_argument("--duration", type=float, default=120.0)
    ap.add_argument("--R0", type=float, default=3.5, help="foot radius on the uncovered side of the step (cm)")
    ap.add_argument("--delta-r", type=float, default=None, help="radius jump per turn (cm; default material.runout_cm)")
    ap.add_argument("--theta-s", type=float, default=0.0, help="azimuth of the step (deg)")
    ap.add_argument("--crater-cm", type=float, default=1.0)
    ap.add_argument("--crater-depth-cm", type=float, default=0.15)
    ap.add_argument("--print-s", type=float, default=2.0, help="window and print interval (s)")
    ap.add_argument("--sample-s", type=float, default=0.1, help="sampling interval inside a window (s)")
    ap.add_argument("--skip-s", type=float, default=0.0, help="ignore windows before this time in the summary")
    ap.add_argument("--mirror", action="store_true", help="mirrored helicoid: the foot radius rises towards -theta (omega < 0 predicted)")
    ap.add_argument("--step-hand", type=int, default=0, choices=(-1, 0, 1),
                    help="step fit: +1 only sawtooths rising towards +theta (round 1), -1 only mirrored, 0 either (default)")
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--threads", type=int, default=None)
    ap.add_argument("--save", default=None, help="save rows and final state (.npz)")
    ap.add_argument("--set", action="append", default=[], help="scene override KEY=VALUE")
    args = ap.parse_args(argv)
    init_taichi("cpu", args.threads)
    run(args)


if __name__ == "__main__":
    sys.exit(main())
