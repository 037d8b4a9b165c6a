"""Stop-up front speed in the Hele-Shaw cell against the mean downhill speed of the rolling grains.

Makse, Ball, Stanley and Warr (1998) found the kink (the uphill front) climbing at about
the mean downhill speed of the rolling grains (issue 14, stage 1). The run's
``timeseries.csv`` samples every 0.1 s, too coarse for fronts that cross the heap in a
few hundredths of a second, so this script steps a heap itself: it runs the scene to
``--t0``, then samples every ``--every`` steps for ``--duration`` s the flow's reach (the
farthest cell whose gap-mean rolling layer exceeds ``--reach-cm``) and the mass-weighted
mean downhill velocity of all rolling mass. A front is a run of samples in which the reach
retreats by at least ``--min-cells`` cells (at most one sample without retreat inside it);
its speed is the retreat over the run's duration. Those speeds are the lattice's own (one
cell a step, docs/model.md, session 13): the reach sees a layer thinning below a threshold.

``--mode kink`` reads the static surface instead. It keeps the gap-mean static profile at
every sample; each retreat of the flow (:func:`retreats`, a zigzag of the reach with
``--min-cells`` of hysteresis: only its turning points come from the reach) starts a
deposit Delta(x, t) = h_s(x, t) - h_s(x, t_start), and the kink is the uphill end of the
lowest run of cells, at or above the stopped flow's end, where Delta exceeds
``--threshold-cm`` (:func:`kink_position`); with ``--fraction f``, where Delta has reached f
of the retreat's final deposit (:func:`freeze_track`: where the deposit is complete). A
climb's speed is a straight-line fit of the kink against time up to where it is uppermost
(:func:`fit_climb`); climbs shorter than ``--min-climb-cm``, on fewer than
``--min-samples`` samples, or made mostly of one sample's jump (``--max-jump``) are
rejected and counted. Printed: the climbs' speeds, the step just below the kink, the
share of the deposit already laid ahead of the kink halfway up (0 for a kink), the mean
downhill speed of the rolling mass, their ratio and the mass balance q / step.

Examples (docs/model.md, "Stage 1, session 5"; about 30 s, and about 15 s)::

    python experiments/hele_shaw_fronts.py --flux 0.25 --size-cm 16 --t0 100 --duration 10
    python experiments/hele_shaw_fronts.py --mode kink --flux 0.125 --size-cm 12 --t0 100 --duration 10 --list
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


def retreats(reach_cells, min_cells: int = 5) -> list[tuple[int, int]]:
    """(peak, trough) sample indices of every retreat of the flow's reach by at least ``min_cells``.

    A zigzag with hysteresis: the reach turns from advancing to retreating once it has
    fallen ``min_cells`` below its running maximum, and back once it has risen
    ``min_cells`` above its running minimum; each retreat runs from the maximum to the
    minimum. Only the turning points come from the reach: what the kink does in between
    is read on the static surface (:func:`kink_track`).

    Parameters
    ----------
    reach_cells : array_like of int
        The flow's reach in cells, one value per sample.
    min_cells : int
        The hysteresis: the smallest advance or retreat that turns the zigzag.

    Returns
    -------
    list of (int, int)
        The sample at which each retreat starts (the reach's maximum) and ends (its minimum).

    Examples
    --------
    >>> retreats([5, 9, 12, 12, 10, 11, 6, 3, 3, 4, 9, 10, 8, 7, 8])   # 12 -> 3, then 10 -> 7 (too small)
    [(2, 7)]
    """
    r = np.asarray(reach_cells, dtype=np.int64)
    out, rising, i_ext = [], True, 0
    for k in range(1, r.size):
        if rising:
            if r[k] > r[i_ext]:
                i_ext = k
            elif r[i_ext] - r[k] >= min_cells:
                peak, rising, i_ext = i_ext, False, k
        else:
            if r[k] < r[i_ext]:
                i_ext = k
            elif r[k] - r[i_ext] >= min_cells:
                out.append((peak, i_ext))
                rising, i_ext = True, k
    if not rising and r[peak] - r[i_ext] >= min_cells:
        out.append((peak, i_ext))
    return out


def kink_position(deposit_cm, anchor_cell: int, threshold_cm: float) -> int:
    """The kink: the upper (uphill) end cell of the run of cells with deposit above ``threshold_cm``
    that lies lowest at or above ``anchor_cell``'s side of the slope; -1 when no cell up to the
    anchor has that deposit.

    The run is the contiguous region reaching down towards the stopped flow's end (the
    anchor, usually the flow's reach when it stopped advancing): the downhill-most cell at
    or uphill of the anchor with ``deposit > threshold_cm``, then uphill while the deposit
    stays above it.

    Parameters
    ----------
    deposit_cm : array_like of float
        The static height gained since the climb's start, per cell along x (cm).
    anchor_cell : int
        The downhill end: cells beyond it are not looked at.
    threshold_cm : float
        The deposit that counts as deposited.

    Returns
    -------
    int
        The kink's cell.

    Examples
    --------
    >>> d = [0.3, 0.0, 0.0, 0.1, 0.2, 0.1, 0.0, 0.4]
    >>> kink_position(d, 6, 0.05)    # the run 3-5; the top's deposit (cell 0) is cut off, cell 7 is past the anchor
    3
    >>> kink_position(d, 2, 0.05), kink_position([0.0, 0.01], 1, 0.05)
    (0, -1)
    """
    above = np.asarray(deposit_cm, dtype=np.float64)[: anchor_cell + 1] > threshold_cm
    cells = np.nonzero(above)[0]
    if cells.size == 0:
        return -1
    j = int(cells[-1])
    while j > 0 and above[j - 1]:
        j -= 1
    return j


def kink_track(static_cm, start: int, stop: int, anchor_cell: int, threshold_cm: float) -> np.ndarray:
    """The kink's cell (:func:`kink_position`) at samples ``start`` to ``stop`` (inclusive) of a
    climb, on the deposit ``static_cm[k] - static_cm[start]``; -1 where there is none yet.

    Parameters
    ----------
    static_cm : array_like, shape (samples, cells)
        The gap-mean static height profile at every sample (cm).
    start, stop : int
        The climb's first and last sample.
    anchor_cell : int
        The stopped flow's end (:func:`kink_position`).
    threshold_cm : float
        The deposit that counts as deposited.

    Examples
    --------
    A step of 0.1 cm climbing one cell a sample from cell 8:

    >>> h = np.array([[0.0] * 10] + [[0.0] * (8 - k) + [0.1] * (k + 2) for k in range(5)])
    >>> kink_track(h, 0, 5, 9, 0.05).tolist()
    [-1, 8, 7, 6, 5, 4]
    """
    h = np.asarray(static_cm, dtype=np.float64)
    return np.array([kink_position(h[k] - h[start], anchor_cell, threshold_cm) for k in range(start, stop + 1)],
                    dtype=np.int64)


def fit_climb(time_s, kink_cells, dx_cm: float, min_samples: int = 5, min_cm: float = 0.3,
              max_jump: float = 0.5) -> dict:
    """The climb's speed (cm/s, positive uphill): the slope of a least-squares line through the
    kink's positions against time, from its first position to where it is uppermost, or why not.

    Parameters
    ----------
    time_s : array_like of float
        The samples' times.
    kink_cells : array_like of int
        The kink's cell per sample (-1: none yet; those samples are left out).
    dx_cm : float
        Cell size.
    min_samples : int
        Fewest samples on the climb.
    min_cm : float
        Smallest climb (first position minus uppermost position).
    max_jump : float
        Largest share of the climb that one sample interval may hold: a climb made of one
        jump is not a front.

    Returns
    -------
    dict
        ``speed_cm_s``, ``climb_cm``, ``samples``, ``jump_share`` (the largest single-interval
        climb over the whole climb; above 1 where the kink first slid downhill) and ``reason``
        (None when kept, else why it was rejected:
        ``"no kink"``, ``"too few samples"``, ``"too short"`` or ``"a jump"``).

    Examples
    --------
    A kink climbing 2 cells every 0.01 s (20 cm/s with dx = 0.1 cm), absent at the first sample:

    >>> t = np.arange(12) * 0.01
    >>> cells = np.r_[-1, np.arange(60, 38, -2)]
    >>> res = fit_climb(t, cells, 0.1)
    >>> round(res["speed_cm_s"], 6), round(res["climb_cm"], 6), res["samples"], res["reason"]
    (20.0, 2.0, 11, None)
    >>> fit_climb(t, np.r_[-1, 60, 60, 20, 20, 20, 19, 19, 19, 19, 19, 19], 0.1)["reason"]
    'a jump'
    """
    t = np.asarray(time_s, dtype=np.float64)
    c = np.asarray(kink_cells, dtype=np.int64)
    nan = float("nan")
    have = c >= 0
    res = {"speed_cm_s": nan, "climb_cm": 0.0, "samples": 0, "jump_share": nan, "reason": "no kink"}
    if not have.any():
        return res
    t, c = t[have], c[have]
    top = int(np.argmin(c))            # the first time the kink is uppermost
    t, c = t[: top + 1], c[: top + 1]
    climb = float(c[0] - c[-1]) * dx_cm
    res.update(climb_cm=climb, samples=int(c.size))
    if c.size < min_samples:
        res["reason"] = "too few samples"
        return res
    if climb < min_cm - 1e-12:
        res["reason"] = "too short"
        return res
    res["jump_share"] = float(np.max(-np.diff(c))) * dx_cm / climb
    slope = np.polyfit(t, c * dx_cm, 1)[0]
    res["speed_cm_s"] = float(-slope)
    res["reason"] = "a jump" if res["jump_share"] > max_jump else None
    return res


def sample_heap(sets: list[str], t0_s: float, duration_s: float, every: int, reach_cm: float) -> dict:
    """Run the ``hele_shaw`` scene with ``sets`` to ``t0_s``, then sample reach and downhill speed.

    Returns
    -------
    dict
        ``reach`` (cells, per sample), ``downhill_cm_s`` (per sample), ``toe_cm`` (first and
        last sample), ``dt_s`` (between samples) and ``dx_cm``.
    """
    reach, downhill, toe = [], [], []
    for p, _, st in _stepped_states(sets, t0_s, duration_s, every):
        m = st["mobile"].astype(np.int64)
        r, v = _reach_and_downhill(p, m, st["vel_x"], reach_cm)
        reach.append(r)
        downhill.append(v)
        toe.append(int(np.nonzero((st["static"] + m).sum(axis=1) > 0)[0].max()) * p.dx_cm)
    return {"reach": np.array(reach), "downhill_cm_s": np.array(downhill), "toe_cm": (toe[0], toe[-1]),
            "dt_s": every * p.dt_s, "dx_cm": p.dx_cm}


def _stepped_states(sets: list[str], t0_s: float, duration_s: float, every: int):
    """Run the ``hele_shaw`` scene with ``sets`` to ``t0_s``, then yield (params, resolved scene,
    state) every ``every`` steps for ``duration_s`` (at least once)."""
    from ca_river.model.engine import Engine, init_taichi
    from ca_river.model.params import make_params
    from ca_river.model.scene import load_scene

    resolved, _ = load_scene("hele_shaw", sets)
    init_taichi("cpu", 1)
    p = make_params(resolved)
    eng = Engine(p)
    eng.advance(int(round(t0_s / p.dt_s)))
    for _ in range(max(1, int(duration_s / (p.dt_s * every)))):
        yield p, resolved, eng.state()
        eng.advance(every)


def _reach_and_downhill(p, mobile, vel_x, reach_cm: float) -> tuple[int, float]:
    """The flow's reach (the farthest cell whose gap-mean rolling layer exceeds ``reach_cm``; 0
    without one) and the mass-weighted mean downhill velocity of all rolling mass (cm/s)."""
    from ca_river.model.params import VEL_ONE

    wet = np.nonzero(mobile.mean(axis=1) * p.q_cm > reach_cm)[0]
    total = mobile.sum()
    downhill = float((mobile * vel_x).sum()) / total / (p.dt_s / p.dx_cm * VEL_ONE) if total else 0.0
    return (int(wet.max()) if wet.size else 0), downhill


def freeze_track(static_cm, start: int, stop: int, anchor_cell: int, fraction: float,
                 threshold_cm: float) -> np.ndarray:
    """Like :func:`kink_track`, but a cell counts as deposited once it holds ``fraction`` of the
    deposit it holds at ``stop`` (cells whose deposit at ``stop`` is not above ``threshold_cm``
    never count): the front behind which the deposit is (mostly) complete.

    Examples
    --------
    The deposit grows everywhere at once, but is complete one cell a sample from cell 5 uphill:

    >>> final = np.full(6, 0.1)
    >>> h = np.array([np.zeros(6)] + [np.where(np.arange(6) >= 5 - k, final, 0.5 * final) for k in range(6)])
    >>> freeze_track(h, 0, 6, 5, 0.9, 0.01).tolist(), kink_track(h, 0, 6, 5, 0.01).tolist()
    ([-1, 5, 4, 3, 2, 1, 0], [-1, 0, 0, 0, 0, 0, 0])
    """
    h = np.asarray(static_cm, dtype=np.float64)
    final = h[stop] - h[start]
    counted = final > threshold_cm
    return np.array([kink_position(np.where(counted, h[k] - h[start] - fraction * final, -1.0), anchor_cell, 0.0)
                     for k in range(start, stop + 1)], dtype=np.int64)


def sample_profiles(sets: list[str], t0_s: float, duration_s: float, every: int, reach_cm: float) -> dict:
    """Run the ``hele_shaw`` scene with ``sets`` to ``t0_s``, then keep every ``every`` steps the
    gap-mean static and rolling profiles along x (axis 0 of the lattice; axis 1 is the gap), the
    foot (on the reading line against the front plate, as the runner reads it), the flow's reach
    and the mean downhill speed of the rolling mass (as :func:`sample_heap`).

    Returns
    -------
    dict
        ``time_s`` (since ``t0_s``), ``static_cm`` and ``mobile_cm`` (samples, cells), ``foot_cm``,
        ``reach`` (cells), ``downhill_cm_s``, ``dt_s`` (between samples), ``dx_cm``, ``gap_cm``
        and ``flux_cm3_s``.
    """
    from ca_river.observe.hele_shaw import foot_position_cm

    static, mobile, foot, reach, downhill = [], [], [], [], []
    for p, resolved, st in _stepped_states(sets, t0_s, duration_s, every):
        s, m = st["static"].astype(np.int64), st["mobile"].astype(np.int64)
        static.append(s.mean(axis=1) * p.q_cm)
        mobile.append(m.mean(axis=1) * p.q_cm)
        foot.append(foot_position_cm((s[:, 0] + m[:, 0]) * p.q_cm, p.dx_cm, resolved["observe"]["line_height_cm"]))
        r, v = _reach_and_downhill(p, m, st["vel_x"], reach_cm)
        reach.append(r)
        downhill.append(v)
    n = len(reach)
    return {"time_s": np.arange(n) * every * p.dt_s, "static_cm": np.array(static), "mobile_cm": np.array(mobile),
            "foot_cm": np.array(foot), "reach": np.array(reach), "downhill_cm_s": np.array(downhill),
            "dt_s": every * p.dt_s, "dx_cm": p.dx_cm, "gap_cm": resolved["boundary"]["gap_cm"],
            "flux_cm3_s": resolved["source"]["flux_cm3_s"]}


def kink_climbs(heap: dict, threshold_cm: float, min_cells: int = 5, min_samples: int = 5, min_cm: float = 0.3,
                max_jump: float = 0.5, fraction: float | None = None) -> list[dict]:
    """Every retreat of the flow (:func:`retreats`) read on the static surface: the kink's track
    (:func:`kink_track`, or :func:`freeze_track` with ``fraction``) on the deposit since the
    retreat's start, anchored at the reach there, and its fit (:func:`fit_climb`).

    Each dict also holds ``t_s`` (the start), ``anchor_cm``, ``fed`` (the flow reached the foot at
    the start: the tail of an avalanche, not a pulse that died on the slope), ``step_cm`` (the
    median over the climb of the deposit on the three cells just below the kink),
    ``final_step_cm`` (the median deposit at the end between the kink's top and the anchor),
    ``reach_cm_s`` (the reach's own retreat, fitted over the same samples), ``ahead_share`` (when the
    kink is halfway up its climb, the share of the retreat's final deposit between the climb's top and
    the kink that is already laid: about 0 for a kink, about the elapsed share of the climb's time
    for a deposit that grows everywhere at once), ``track`` (cells)
    and ``times`` (s).
    """
    dx, t, h = heap["dx_cm"], heap["time_s"], heap["static_cm"]
    out = []
    for start, stop in retreats(heap["reach"], min_cells):
        anchor = int(heap["reach"][start])
        if fraction is None:
            track = kink_track(h, start, stop, anchor, threshold_cm)
        else:
            track = freeze_track(h, start, stop, anchor, fraction, threshold_cm)
        times = t[start: stop + 1]
        res = fit_climb(times, track, dx, min_samples, min_cm, max_jump)
        steps = [np.mean(h[start + k, c + 1: c + 4] - h[start, c + 1: c + 4]) for k, c in enumerate(track)
                 if 0 <= c < anchor - 1]
        top = int(track[track >= 0].min()) if (track >= 0).any() else anchor
        final = h[stop, top: anchor + 1] - h[start, top: anchor + 1]
        r = heap["reach"][start: stop + 1]
        ahead = float("nan")          # share of the final deposit already laid uphill of the kink, halfway up
        if res["reason"] != "no kink" and res["climb_cm"] > 0:
            have = np.nonzero(track >= 0)[0]
            mid = track[have[0]] - 0.5 * res["climb_cm"] / dx
            k = int(have[np.argmin(np.abs(track[have] - mid))])
            lo, hi = top, int(track[k])
            if hi > lo:
                laid = (h[start + k, lo:hi] - h[start, lo:hi]).sum()
                whole = (h[stop, lo:hi] - h[start, lo:hi]).sum()
                ahead = float(laid / whole) if whole > 0 else float("nan")
        res.update(ahead_share=ahead, t_s=float(t[start]), anchor_cm=(anchor + 0.5) * dx, track=track, times=times,
                   fed=bool((anchor + 0.5) * dx >= heap["foot_cm"][start] - 2 * dx),
                   step_cm=float(np.median(steps)) if steps else float("nan"),
                   final_step_cm=float(np.median(final)) if final.size else float("nan"),
                   reach_cm_s=float(-np.polyfit(times, r * dx, 1)[0]) if r.size > 1 else float("nan"))
        out.append(res)
    return out


def plot_climbs(path, heap: dict, climbs: list[dict], title: str = "") -> None:
    """The deposit since each retreat's start (colour) with the kink's track and the reach over it."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    h, t, dx = heap["static_cm"], heap["time_s"], heap["dx_cm"]
    base = np.zeros(len(t), dtype=np.int64)
    for c in climbs:
        k0 = int(round(c["t_s"] / heap["dt_s"]))
        base[k0:] = k0
    fig, ax = plt.subplots(figsize=(7, 7))
    im = ax.imshow(np.clip(h - h[base], -0.1, 0.1), aspect="auto", cmap="RdBu_r", interpolation="nearest",
                   extent=(0.0, h.shape[1] * dx, float(t[-1]), float(t[0])))
    fig.colorbar(im, ax=ax, label="static height gained since the retreat's start (cm)")
    ax.plot((heap["reach"] + 0.5) * dx, t, color="k", lw=0.6, label="flow's reach")
    ax.plot(heap["foot_cm"], t, color="tab:green", lw=0.8, label="foot")
    for c in climbs:
        have = c["track"] >= 0
        ax.plot((c["track"][have] + 0.5) * dx, c["times"][have], ".", ms=2,
                color="tab:orange" if c["reason"] is None else "tab:gray")
    ax.plot([], [], ".", color="tab:orange", label="kink (kept climbs)")
    ax.plot([], [], ".", color="tab:gray", label="kink (rejected)")
    ax.set_xlabel("x along the cell (cm)")
    ax.set_ylabel("time since t0 (s)")
    ax.set_title(title, fontsize=9)
    ax.legend(fontsize=7, loc="lower left")
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)


def _quartiles(values) -> str:
    v = np.asarray([x for x in values if np.isfinite(x)], dtype=np.float64)
    if v.size == 0:
        return "n/a"
    q = np.percentile(v, [25, 50, 75])
    return f"{q[1]:.2f} cm/s ({q[0]:.2f}-{q[2]:.2f})"


def report_kinks(heap: dict, climbs: list[dict], args) -> None:
    """Print the kink mode's lines for one heap."""
    kept = [c for c in climbs if c["reason"] is None]
    why = {}
    for c in climbs:
        if c["reason"] is not None:
            why[c["reason"]] = why.get(c["reason"], 0) + 1
    downhill = float(heap["downhill_cm_s"].mean())
    q = heap["flux_cm3_s"] / heap["gap_cm"]
    rule = (f"deposit >= {args.fraction:g} of the retreat's final deposit (> {args.threshold_cm:g} cm)"
            if args.fraction is not None else f"deposit > {args.threshold_cm:g} cm")
    print(f"foot {heap['foot_cm'][0]:.2f}-{heap['foot_cm'][-1]:.2f} cm; samples every {heap['dt_s'] * 1e3:.1f} ms; "
          f"kink: {rule}; {len(climbs)} retreats of the reach by >= {args.min_cells} cells in {args.duration:g} s, "
          f"{len(kept)} climbs kept ({sum(c['fed'] for c in kept)} after an avalanche that fed the foot), rejected: "
          + (", ".join(f"{n} {r}" for r, n in sorted(why.items())) or "none"))
    if args.list:
        for c in climbs:
            print(f"  t {c['t_s']:6.3f} s anchor {c['anchor_cm']:5.2f} cm{' fed' if c['fed'] else '    '} "
                  f"climb {c['climb_cm']:5.2f} cm in {c['samples']:3d} samples, largest jump {c['jump_share']:.2f}, "
                  f"kink {c['speed_cm_s']:7.2f} cm/s, laid ahead {c['ahead_share']:.2f}, "
                  f"reach {c['reach_cm_s']:7.2f} cm/s, step {c['step_cm']:.4f} cm, final {c['final_step_cm']:.4f} cm: "
                  f"{c['reason'] or 'kept'}")
    speeds = [c["speed_cm_s"] for c in kept]
    step = float(np.median([c["step_cm"] for c in kept])) if kept else float("nan")
    final = float(np.median([c["final_step_cm"] for c in kept])) if kept else float("nan")
    med = float(np.median(speeds)) if kept else float("nan")
    ahead = float(np.median([c["ahead_share"] for c in kept])) if kept else float("nan")
    print(f"kink speed median {_quartiles(speeds)}; the reach's retreat on the same climbs "
          f"{_quartiles([c['reach_cm_s'] for c in kept])}; laid ahead of the kink halfway up "
          f"{ahead:.2f}; step just below the kink {step:.4f} cm (final deposit {final:.4f} cm); "
          f"mean downhill speed of the rolling mass {downhill:.2f} cm/s; ratio kink / downhill {med / downhill:.2f}; "
          f"mass balance q / step = {q:.3f} / {step:.4f} = {q / step:.2f} cm/s "
          f"(q / final deposit {q / final:.2f} cm/s)")


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--mode", choices=("reach", "kink"), default="reach",
                    help="reach: the flow's reach retreating (session 5); kink: the static surface's kink")
    ap.add_argument("--flux", type=float, default=0.125, help="source.flux_cm3_s (cm^3/s)")
    ap.add_argument("--size-cm", type=float, default=12.0, help="lattice.size_cm, the cell's length (cm)")
    ap.add_argument("--t0", type=float, default=100.0, help="simulated time before sampling starts (s)")
    ap.add_argument("--duration", type=float, default=10.0, help="sampled time (s)")
    ap.add_argument("--every", type=int, default=None, help="steps between samples (default 2 for reach, 5 for kink)")
    ap.add_argument("--reach-cm", type=float, default=0.002, help="gap-mean layer that counts as flow (cm)")
    ap.add_argument("--min-cells", type=int, default=5,
                    help="smallest retreat of a front (cells); in kink mode the reach's zigzag hysteresis")
    ap.add_argument("--threshold-cm", type=float, default=0.005, help="kink: deposit that counts as deposited (cm)")
    ap.add_argument("--fraction", type=float, default=None,
                    help="kink: count a cell once it holds this share of the retreat's final deposit instead")
    ap.add_argument("--min-climb-cm", type=float, default=0.3, help="kink: smallest climb kept (cm)")
    ap.add_argument("--min-samples", type=int, default=5, help="kink: fewest samples on a climb kept")
    ap.add_argument("--max-jump", type=float, default=0.5, help="kink: largest share of a climb in one interval")
    ap.add_argument("--list", action="store_true", help="kink: one line per retreat")
    ap.add_argument("--png", default=None, help="kink: the deposit map with the kink's track, to this file")
    ap.add_argument("--set", action="append", default=[], metavar="KEY=VALUE", help="further scene keys")
    args = ap.parse_args(argv)
    from ca_river.errors import SceneError

    every = args.every if args.every is not None else (2 if args.mode == "reach" else 5)
    if every < 1 or args.duration <= 0 or args.t0 < 0 or args.threshold_cm < 0:
        print("--every must be at least 1, --duration positive and --t0 and --threshold-cm not negative.",
              file=sys.stderr)
        return 2
    sets = [f"source.flux_cm3_s={args.flux}", f"lattice.size_cm={args.size_cm}"] + args.set
    try:
        if args.mode == "kink":
            heap = sample_profiles(sets, args.t0, args.duration, every, args.reach_cm)
        else:
            heap = sample_heap(sets, args.t0, args.duration, every, args.reach_cm)
    except SceneError as err:
        print(err, file=sys.stderr)
        return 2
    if args.mode == "kink":
        climbs = kink_climbs(heap, args.threshold_cm, args.min_cells, args.min_samples, args.min_climb_cm,
                             args.max_jump, args.fraction)
        report_kinks(heap, climbs, args)
        if args.png:
            plot_climbs(args.png, heap, climbs, f"F = {args.flux:g} cm$^3$/s, L = {args.size_cm:g} cm, "
                        f"t = {args.t0:g} s + ({' '.join(args.set)})")
        return 0
    speeds = retreat_fronts(heap["reach"], heap["dt_s"], heap["dx_cm"], args.min_cells)
    quart = np.percentile(speeds, [25, 50, 75]) if speeds.size else [np.nan] * 3
    print(f"toe {heap['toe_cm'][0]:.1f}-{heap['toe_cm'][1]:.1f} cm; {speeds.size} fronts in {args.duration:g} s; "
          f"front speed median {quart[1]:.1f} cm/s (quartiles {quart[0]:.1f}-{quart[2]:.1f}); "
          f"mean downhill speed of the rolling mass {heap['downhill_cm_s'].mean():.2f} cm/s")
    return 0


if __name__ == "__main__":
    sys.exit(main())
