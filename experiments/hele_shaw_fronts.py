"""Stop-up front speed in the Hele-Shaw cell against the mean downhill speed of the rolling grains.

Makse, Ball, Stanley and Warr (1998) found the kink (the uphill front) climbing at about
the mean downhill speed of the rolling grains (issue 14, stage 1). The run's
``timeseries.csv`` samples every 0.1 s, too coarse for fronts that cross the heap in a
few hundredths of a second, so this script steps a heap itself: it runs the scene to
``--t0``, then samples every ``--every`` steps for ``--duration`` s the flow's reach (the
farthest cell whose gap-mean rolling layer exceeds ``--reach-cm``) and the mass-weighted
mean downhill velocity of all rolling mass. A front is a run of samples in which the reach
retreats by at least ``--min-cells`` cells (at most one sample without retreat inside it);
its speed is the retreat over the run's duration.

Example (docs/model.md, "Stage 1, session 5"; about 30 s)::

    python experiments/hele_shaw_fronts.py --flux 0.25 --size-cm 16 --t0 100 --duration 10
"""

import argparse
import sys

import numpy as np


def retreat_fronts(reach_cells, dt_s: float, dx_cm: float, min_cells: int = 5, max_pause: int = 1) -> np.ndarray:
    """Speeds (cm/s) of the runs of samples in which the reach retreats by at least ``min_cells``.

    Parameters
    ----------
    reach_cells : array_like of int
        The flow's reach in cells, one value per sample.
    dt_s : float
        Time between samples.
    dx_cm : float
        Cell size.
    min_cells : int
        Smallest total retreat of a front.
    max_pause : int
        Samples in a row without retreat that a front may hold inside it.

    Returns
    -------
    numpy.ndarray
        One speed per front, in the order found.

    Examples
    --------
    >>> reach = [40, 40, 38, 36, 36, 33, 30, 30, 30, 31, 40, 39, 38]
    >>> retreat_fronts(reach, 0.01, 0.1).tolist()   # 40 -> 30 in 5 sample intervals; the last dip is too short
    [20.0]
    """
    reach = np.asarray(reach_cells, dtype=np.int64)
    speeds, i = [], 0
    while i < reach.size - 1:
        j, pause = i, 0
        while j + 1 < reach.size and (reach[j + 1] < reach[j] or (reach[j + 1] == reach[j] and pause < max_pause)):
            pause = pause + 1 if reach[j + 1] == reach[j] else 0
            j += 1
        while j > i and reach[j] == reach[j - 1]:   # a front ends at its last retreat
            j -= 1
        start = i
        while start < j and reach[start + 1] == reach[start]:   # and starts at its first
            start += 1
        if reach[start] - reach[j] >= min_cells:
            speeds.append((reach[start] - reach[j]) * dx_cm / ((j - start) * dt_s))
            i = j
        else:
            i += 1
    return np.asarray(speeds, dtype=np.float64)


def sample_heap(sets: list[str], t0_s: float, duration_s: float, every: int, reach_cm: float) -> dict:
    """Run the ``hele_shaw`` scene with ``sets`` to ``t0_s``, then sample reach and downhill speed.

    Returns
    -------
    dict
        ``reach`` (cells, per sample), ``downhill_cm_s`` (per sample), ``toe_cm`` (first and
        last sample), ``dt_s`` (between samples) and ``dx_cm``.
    """
    from ca_river.model.engine import Engine, init_taichi
    from ca_river.model.params import VEL_ONE, make_params
    from ca_river.model.scene import load_scene

    resolved, _ = load_scene("hele_shaw", sets)
    init_taichi("cpu", 1)
    p = make_params(resolved)
    eng = Engine(p)
    eng.advance(int(round(t0_s / p.dt_s)))
    per_cm_s = p.dt_s / p.dx_cm * VEL_ONE
    reach, downhill, toe = [], [], []
    for _ in range(max(1, int(duration_s / (p.dt_s * every)))):
        st = eng.state()
        m = st["mobile"].astype(np.int64)
        wet = np.nonzero(m.mean(axis=1) * p.q_cm > reach_cm)[0]
        reach.append(int(wet.max()) if wet.size else 0)
        total = m.sum()
        downhill.append(float((m * st["vel_x"]).sum()) / total / per_cm_s if total else 0.0)
        toe.append(int(np.nonzero((st["static"] + m).sum(axis=1) > 0)[0].max()) * p.dx_cm)
        eng.advance(every)
    return {"reach": np.array(reach), "downhill_cm_s": np.array(downhill), "toe_cm": (toe[0], toe[-1]),
            "dt_s": every * p.dt_s, "dx_cm": p.dx_cm}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--flux", type=float, default=0.125, help="source.flux_cm3_s (cm^3/s)")
    ap.add_argument("--size-cm", type=float, default=12.0, help="lattice.size_cm, the cell's length (cm)")
    ap.add_argument("--t0", type=float, default=100.0, help="simulated time before sampling starts (s)")
    ap.add_argument("--duration", type=float, default=10.0, help="sampled time (s)")
    ap.add_argument("--every", type=int, default=2, help="steps between samples")
    ap.add_argument("--reach-cm", type=float, default=0.002, help="gap-mean layer that counts as flow (cm)")
    ap.add_argument("--min-cells", type=int, default=5, help="smallest retreat of a front (cells)")
    ap.add_argument("--set", action="append", default=[], metavar="KEY=VALUE", help="further scene keys")
    args = ap.parse_args(argv)
    from ca_river.errors import SceneError

    if args.every < 1 or args.duration <= 0 or args.t0 < 0:
        print("--every must be at least 1, --duration positive and --t0 not negative.", file=sys.stderr)
        return 2
    sets = [f"source.flux_cm3_s={args.flux}", f"lattice.size_cm={args.size_cm}"] + args.set
    try:
        heap = sample_heap(sets, args.t0, args.duration, args.every, args.reach_cm)
    except SceneError as err:
        print(err, file=sys.stderr)
        return 2
    speeds = retreat_fronts(heap["reach"], heap["dt_s"], heap["dx_cm"], args.min_cells)
    quart = np.percentile(speeds, [25, 50, 75]) if speeds.size else [np.nan] * 3
    print(f"toe {heap['toe_cm'][0]:.1f}-{heap['toe_cm'][1]:.1f} cm; {speeds.size} fronts in {args.duration:g} s; "
          f"front speed median {quart[1]:.1f} cm/s (quartiles {quart[0]:.1f}-{quart[2]:.1f}); "
          f"mean downhill speed of the rolling mass {heap['downhill_cm_s'].mean():.2f} cm/s")
    return 0


if __name__ == "__main__":
    sys.exit(main())
