"""The small Hele-Shaw heap's toe: is a "starved" sample a stall, or a film just short of the toe?

Issue 14, docs/model.md "Stage 1, session 6". A sample is starved
(:func:`ca_river.observe.hele_shaw.starved`) when the rolling layer (gap mean above
:data:`~ca_river.observe.hele_shaw.FLOW_CM`, 20 um) ends more than 2 cells short of the
toe (static height above 0.04 cm). Two modes:

- ``series RUN [RUN ...]`` reads a run's ``timeseries.csv`` while the foot is at
  ``--lo``..``--hi`` cm (samples after the heap spills left out): how far short the starved
  samples are, how long their runs last, and how the foot moves in the 0.1-s interval after
  a starved sample against one after a fed sample.
- ``step --t0 T0 --t1 T1 --seed S [--set KEY=VALUE ...]`` runs the ``hele_shaw`` scene (12 cm,
  F = 0.125) with the engine to ``T0``, then steps the numpy reference to ``T1`` and at
  every step tests the starved criterion on the state, charges each quantum settled within
  2 cells of the flow's end to its clause of :mod:`ca_river.model.terms.settling`, and books
  the mass the toe region (the last 3 heap cells and beyond) gains; every 0.1 s it samples
  the layer and speed of the flow's last cell, the film beyond it, and the starved share
  that a 10- or 5-um threshold would give.

Example::

    python experiments/hele_shaw_toe.py series RUN
    python experiments/hele_shaw_toe.py step --t0 2.8 --t1 14.7 --seed 1 --set rules.deposition_per_s=13.545
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np

from ca_river.observe.hele_shaw import FLOW_CM, FRONT_CELLS, starved
from ca_river.observe.observables import FOOT_THRESHOLD_CM

CLAUSES = ("pond_whole", "pond_rate", "rest_thin", "rest_thick_at_rest", "thin_law")
#: Steps between samples of the stepping mode (0.1 s at the default step).
SAMPLE_STEPS = 45


def run_lengths(flags: np.ndarray) -> np.ndarray:
    """Lengths of the runs of True in ``flags``.

    Examples
    --------
    >>> run_lengths(np.array([1, 1, 0, 1, 0, 0, 1, 1, 1], dtype=bool)).tolist()
    [2, 1, 3]
    """
    edges = np.diff(np.r_[0, np.asarray(flags, dtype=int), 0])
    return np.nonzero(edges == -1)[0] - np.nonzero(edges == 1)[0]


def series_summary(series: dict, dx_cm: float, lo_cm: float = 1.0, hi_cm: float = 3.0) -> dict:
    """The starved samples of a heap while its foot is at ``lo_cm``..``hi_cm`` (arrays of a time series).

    Examples
    --------
    >>> foot = np.linspace(1.0, 2.0, 11); toe = foot + 1.0
    >>> reach = np.where(np.arange(11) % 2 == 1, toe - 0.25, toe)    # every second sample 0.25 cm short
    >>> s = series_summary({"foot_x_cm": foot, "radius_cm": toe, "flow_reach_cm": reach,
    ...                     "outflow_cm3": np.zeros(11)}, 0.1)
    >>> s["starved"], s["short_median_cm"], s["longest_run"]
    (0.5, 0.25, 1)
    """
    keep = np.asarray(series["outflow_cm3"]) <= 0
    foot = np.asarray(series["foot_x_cm"])[keep]
    toe, reach = np.asarray(series["radius_cm"])[keep], np.asarray(series["flow_reach_cm"])[keep]
    advance = np.r_[np.diff(foot), 0.0]
    st = starved(reach, toe, dx_cm)
    sel = (foot >= lo_cm) & (foot < hi_cm)
    sel[-1] = False                  # the last sample has no interval after it
    short = (toe - reach)[sel & st]
    fed_after, starved_after = advance[sel & ~st], advance[sel & st]
    return {"samples": int(sel.sum()), "starved": float(st[sel].mean()),
            "short_median_cm": float(np.median(short)) if short.size else 0.0,
            "short_within_0.3": float((short <= 0.3 + 1e-9).mean()) if short.size else 0.0,
            "short_within_0.5": float((short <= 0.5 + 1e-9).mean()) if short.size else 0.0,
            "run_median": float(np.median(run_lengths(sel & st))) if short.size else 0.0,
            "longest_run": int(run_lengths(sel & st).max()) if short.size else 0,
            "stall_after_starved": float((starved_after <= 0).mean()) if short.size else 0.0,
            "advance_after_starved_um": float(starved_after.mean() * 1e4) if short.size else 0.0,
            "advance_after_fed_um": float(fed_after.mean() * 1e4) if fed_after.size else 0.0}


def toe_and_reach(static_cm: np.ndarray, mobile_cm: np.ndarray, threshold_cm: float = FLOW_CM) -> tuple[int, int]:
    """The heap's length in cells and the last cell whose gap-mean rolling layer exceeds ``threshold_cm`` (-1: none).

    Examples
    --------
    >>> toe_and_reach(np.array([[1.0], [0.5], [0.05], [0.0]]), np.array([[0.1], [0.001], [0.0], [0.0]]))
    (3, 0)
    """
    toe = int(np.count_nonzero(static_cm.mean(axis=1) > FOOT_THRESHOLD_CM))
    flowing = np.nonzero(mobile_cm.mean(axis=1) > threshold_cm)[0]
    return toe, int(flowing[-1]) if flowing.size else -1


def is_starved(toe: int, reach: int) -> bool:
    """The criterion of :func:`ca_river.observe.hele_shaw.starved` in cells: the reach more than 2 cells short."""
    return toe - reach - 0.5 > FRONT_CELLS


def clause_masks(ref, h, m) -> dict:
    """Which clause of the settling rule (and of the pond rate) settles each slow, landed layer this step."""
    from ca_river.model.terms import deposition, settling
    from ca_river.model.terms.survey import survey

    p = ref.p
    steepest, surface, _, _, _ = survey(ref.masks, p, h, m, ref.rest)
    slow = ref.vel_x ** 2 + ref.vel_y ** 2 <= p.stop_speed ** 2
    thick, at_rest = settling.is_thick(p, m), (ref.vel_x == 0) & (ref.vel_y == 0)
    layer = (m > 0) & slow & ref.active
    pond = layer & (surface < p.stop_slope)
    limited = np.zeros_like(pond)
    if p.deposition_q16 > 0:
        limited = pond & thick & ~at_rest
        if p.deposition_confined:
            limited &= deposition.confined(ref.masks, p, h, m, ref.vel_x, ref.vel_y)
    rest = layer & ~pond & (np.minimum(surface, steepest) <= ref.rest) & (at_rest | ~thick)
    return {"pond_whole": pond & ~limited, "pond_rate": limited, "rest_thin": rest & ~thick,
            "rest_thick_at_rest": rest & thick, "thin_law": layer & ~pond & ~rest}


def _sample(ref, h, m, toe, reach, cm_per_vel) -> dict:
    """The flow's last cell (layer, speed, free-surface slope) and the film beyond it, in cm and cm/s."""
    q = ref.p.q_cm
    gm = m.mean(axis=1) * q
    alt = {thr: is_starved(*toe_and_reach(h * q, m * q, thr)) for thr in (0.001, 0.0005)}
    if reach < 0:
        return {"layer_cm": 0.0, "speed_cm_s": 0.0, "film_cm": 0.0, "alt": alt}
    speed = np.hypot(ref.vel_x[reach], ref.vel_y[reach]) * cm_per_vel
    weight = max(int(m[reach].sum()), 1)
    return {"layer_cm": float(gm[reach]), "speed_cm_s": float((speed * m[reach]).sum() / weight),
            "film_cm": float(gm[reach + 1:toe].max()) if toe > reach + 1 else 0.0, "alt": alt}


def small_heap(t0_s: float, seed: int, sets: list[str]):
    """The F = 0.125 heap of a 12 cm cell (the 150-s ``hele_shaw`` scene with ``sets``), grown by the
    engine on one thread to ``t0_s``: (scene, params, engine). experiments/hele_shaw_jet.py uses it too."""
    from ca_river.model.engine import Engine, init_taichi
    from ca_river.model.params import make_params
    from ca_river.model.scene import load_scene

    scene, _ = load_scene("hele_shaw", ["lattice.size_cm=12", "source.flux_cm3_s=0.125", "run.duration_s=150",
                                        f"run.seed={seed}"] + sets)
    init_taichi("cpu", 1)
    p = make_params(scene)
    eng = Engine(p)
    eng.advance(int(round(t0_s / p.dt_s)))
    return scene, p, eng


def step_summary(t0_s: float, t1_s: float, seed: int, sets: list[str]) -> dict:
    """Step the F = 0.125 heap (12 cm) from ``t0_s`` to ``t1_s`` and collect the toe's numbers (see the module)."""
    from ca_river.model.params import VEL_ONE
    from ca_river.model.reference import ReferenceStepper

    _, p, eng = small_heap(t0_s, seed, sets)
    ref = ReferenceStepper(p)
    ref.load_state(eng.state())
    ref.set_counters(*eng.counters())
    ref.step_count = eng.step_count
    cm_per_vel = p.dx_cm / p.dt_s / VEL_ONE
    deposit = {k: {True: 0, False: 0} for k in CLAUSES}
    samples, intervals, gained = [], [], 0
    for n in range(int(round((t1_s - t0_s) / p.dt_s))):
        h, m = ref.static.copy(), ref.mobile.copy()
        masks = clause_masks(ref, h, m)
        toe, reach = toe_and_reach(h * p.q_cm, m * p.q_cm)
        hungry = is_starved(toe, reach)
        if n % SAMPLE_STEPS == 0:
            samples.append({"starved": hungry, "short_cells": toe - reach,
                            **_sample(ref, h, m, toe, reach, cm_per_vel)})
        zone = slice(max(toe - 3, 0), None)
        before = int((h + m)[zone].sum())
        ref.advance(1)
        settled = np.maximum(ref.scratch["static2"] - h, 0)[max(reach - 2, 0):reach + 3]
        for k in CLAUSES:
            deposit[k][hungry] += int(np.where(masks[k][max(reach - 2, 0):reach + 3], settled, 0).sum())
        gained += int((ref.static + ref.mobile)[zone].sum()) - before
        if n % SAMPLE_STEPS == SAMPLE_STEPS - 1:
            intervals.append((samples[-1]["starved"], gained))
            gained = 0
    return {"samples": samples, "intervals": intervals, "deposit": deposit}


def _print_step(res: dict) -> None:
    s, iv = res["samples"], np.array(res["intervals"], dtype=float)
    flag = np.array([x["starved"] for x in s])
    print(f"samples {len(s)}, starved {flag.mean():.2f}; with a 10 / 5 um threshold "
          f"{np.mean([x['alt'][0.001] for x in s]):.2f} / {np.mean([x['alt'][0.0005] for x in s]):.2f}")
    for name, want in (("starved", True), ("fed", False)):
        sub = [x for x in s if x["starved"] == want]
        if not sub:
            continue
        med = {k: np.median([x[k] for x in sub]) for k in ("short_cells", "layer_cm", "speed_cm_s", "film_cm")}
        speed_q = np.percentile([x["speed_cm_s"] for x in sub], [25, 75])
        after = iv[iv[:, 0] == want, 1]
        total = max(sum(res["deposit"][k][want] for k in CLAUSES), 1)
        shares = ", ".join(f"{k} {res['deposit'][k][want] / total:.2f}" for k in CLAUSES)
        print(f" {name}: cells short {med['short_cells']:.1f}; the flow's last cell {med['layer_cm'] * 1e4:.0f} um, "
              f"{med['speed_cm_s']:.1f} cm/s ({speed_q[0]:.1f}-{speed_q[1]:.1f}); film beyond {med['film_cm'] * 1e4:.1f} um; "
              f"next 0.1 s the toe region gains nothing in {(after <= 0).mean():.2f}, {after.mean():.0f} quanta on average; "
              f"settled within 2 cells of the end: {shares}")


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    sub = parser.add_subparsers(dest="mode", required=True)
    ser = sub.add_parser("series", help="from run folders' timeseries.csv")
    ser.add_argument("runs", nargs="+")
    ser.add_argument("--lo", type=float, default=1.0, help="foot from (cm)")
    ser.add_argument("--hi", type=float, default=3.0, help="foot to (cm)")
    stp = sub.add_parser("step", help="step the reference through the small heap")
    stp.add_argument("--t0", type=float, default=2.8, help="start (s)")
    stp.add_argument("--t1", type=float, default=14.7, help="end (s)")
    stp.add_argument("--seed", type=int, default=1)
    stp.add_argument("--set", action="append", default=[], metavar="KEY=VALUE")
    args = parser.parse_args(argv)
    if args.mode == "series":
        for run in args.runs:
            d = np.genfromtxt(f"{run}/timeseries.csv", delimiter=",", names=True)
            dx = float(np.load(sorted(Path(run, "snapshots").glob("*.npz"))[0])["dx_cm"])
            print(run, {k: round(v, 3) for k, v in series_summary({n: d[n] for n in d.dtype.names}, dx,
                                                                   args.lo, args.hi).items()})
    else:
        _print_step(step_summary(args.t0, args.t1, args.seed, args.set))


if __name__ == "__main__":
    main()
