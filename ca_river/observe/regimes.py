"""The river's regime along a pile's history: ``unstable``, ``continuous`` or ``intermittent``.

Criteria (each over a trailing window of ``window_s`` seconds of samples; defined in
``docs/model.md``):

- *flowing*: a sample is flowing when the mobile volume at the foot exceeds
  ``flow_threshold_cm3``;
- *quiet share*: the share of samples in the window that are not flowing. Flow that
  arrives in bursts separated by quiet spells is **intermittent** when the quiet share is
  at least ``quiet_share_min`` (0.3);
- *stop-up fronts*: deposition climbing from the foot towards the apex in the river's
  sector (:mod:`ca_river.observe.stopup`; a per-sample uphill speed, 0 where none). A window
  holding at least ``fronts_min`` (1) separate fronts is **intermittent** too: the flow
  stopped at the foot and jammed backwards, whatever the quiet share;
- otherwise the flow is steady, and it is **continuous** when one river carries it
  (median ``river_share`` at least ``share_min``, 0.5) and keeps one direction (direction
  consistency of the azimuth's steps at least ``consistency_min``, 0.7; a switch to another
  stream, :func:`ca_river.observe.river.is_switch`, counts as a step in neither direction);
  else **unstable**
  (rivers that appear and disappear, or wander both ways).

From the labels of a growing pile: ``r1`` is the radius where the first continuous
stretch of at least one window begins; ``r2`` the radius of the first intermittent
sample after it; ``r3`` the radius where the final, all-intermittent stretch (at least
one window long) begins. Any of them is NaN when the history never gets there.

The transition radii of a grown pile read from the regime shares over a sliding radius window
(:func:`share_radii`, the paper's P1-P4; what the phase-diagram experiment reports): the
shares of each label are taken over the settled samples whose foot radius lies within
``WINDOW_CM / 2`` (0.25 cm) of a centre c, the centres ``STEP_CM`` apart:

- **r1** (P1 -> P2, one stable continuous river): the first centre from which the continuous
  share stays at least ``CONTINUOUS_MIN`` (0.5) for ``R1_HOLD_CM`` (0.5 cm);
- **r2** (P2 -> P3): the first centre from r1 on (from the river's first continuous sample
  where there is no r1, from the start where there is none of those either: a direct
  transition) whose window is intermittent in at least ``INTERMITTENT_MIN`` (0.25) of its
  samples, and the samples to ``R2_HOLD_CM`` (1 cm) past it too (samples before r1 left out),
  so that one stop-up front does not set it;
- **r3** (P3 -> P4): the first centre from r2 on from which the continuous share stays at
  most ``CONTINUOUS_GONE`` (0.05) and the intermittent share at least ``INTERMITTENT_MIN``
  (0.25) to the end, with at least a window of history after it (an unstable pile is not
  intermittent only);
- the **continuous window** is [r1, r2): its width and its continuous share.

:func:`transition_radii` is the older, first-sample reading (r2 is the first intermittent
sample after r1), which the run-time observer still reports.

Examples
--------
>>> import numpy as np
>>> t = np.arange(0, 60, 0.5)
>>> steady = classify(t, foot_flux_cm3=np.full(t.size, 0.01), azimuth_deg=10 * t,
...                   river_share=np.full(t.size, 0.8))
>>> steady[-1]
'continuous'
"""

from __future__ import annotations

import math

import numpy as np

from ca_river.observe import river, stopup
from ca_river.errors import SceneError

LABELS = ("unstable", "continuous", "intermittent")


def classify(time_s, foot_flux_cm3, azimuth_deg, river_share, *, stopup_cm_s=None, window_s: float = 10.0,
             flow_threshold_cm3: float = 1e-4, quiet_share_min: float = 0.3, share_min: float = 0.5,
             consistency_min: float = 0.7, fronts_min: int = 1) -> list[str]:
    """One label per sample, from the trailing window ending at that sample.

    ``stopup_cm_s`` (optional, one value per sample, > 0 while a stop-up front climbs)
    adds the stop-up criterion; without it only the quiet share marks intermittency.
    """
    t = np.asarray(time_s, float)
    fronts = np.zeros(t.size, bool) if stopup_cm_s is None else np.nan_to_num(np.asarray(stopup_cm_s, float)) > 0
    # a front event starts where a run of front samples starts
    front_start = fronts & ~np.r_[False, fronts[:-1]]
    flux = np.asarray(foot_flux_cm3, float)
    az = np.asarray(azimuth_deg, float)
    share = np.asarray(river_share, float)
    flowing = np.nan_to_num(flux) > flow_threshold_cm3
    labels = []
    start = 0
    for k in range(t.size):
        while t[k] - t[start] > window_s:
            start += 1
        sl = slice(start, k + 1)
        quiet = 1.0 - flowing[sl].mean()
        events = int(front_start[sl].sum()) + int(fronts[start] and not front_start[start])
        if quiet >= quiet_share_min or (fronts_min > 0 and events >= fronts_min):
            labels.append("intermittent")
            continue
        shares = share[sl][flowing[sl] & np.isfinite(share[sl])]
        moving = flowing[sl] & np.isfinite(az[sl])
        steps, dts = np.diff(az[sl][moving]), np.diff(t[sl][moving])
        steps, dts = steps[steps != 0], dts[steps != 0]
        # a switch to another stream is no step of the river either way, and it counts against one river
        signs = np.where(river.is_switch(steps, dts), 0.0, np.sign(steps))
        consistency = abs(signs.sum()) / steps.size if steps.size else 0.0
        one_river = shares.size > 0 and np.median(shares) >= share_min
        labels.append("continuous" if one_river and consistency >= consistency_min else "unstable")
    return labels


def label_history(series: dict, scene: dict) -> tuple[list[str], np.ndarray]:
    """Regime labels and stop-up speeds (cm/s, 0 where none) of a pile's samples.

    ``series`` holds the time-series columns (``time_s``, ``radius_cm``, ``foot_flux_cm3``,
    ``river_azimuth_deg``, ``river_share``, ``front_radius_cm``, ``front_azimuth_deg``), from a
    run in progress or from its ``timeseries.csv``; the window is half ``observe.river_window_s``.
    """
    if "front_radius_cm" not in series:
        raise SceneError("the run's timeseries.csv has no front_radius_cm column: it was written with "
                         "observe.river off or by an older version; run it again.")
    speeds = stopup.front_speed_cm_s(series["time_s"], series["front_radius_cm"], series["front_azimuth_deg"],
                                     dx_cm=scene["lattice"]["dx_cm"], foot_radius=series["radius_cm"])
    labels = classify(series["time_s"], series["foot_flux_cm3"], series["river_azimuth_deg"], series["river_share"],
                      stopup_cm_s=speeds, window_s=scene["observe"]["river_window_s"] / 2)
    return labels, speeds


def intermittent_share(time_s, labels, window_s: float) -> np.ndarray:
    """Share of intermittent samples in the trailing window ending at each sample."""
    t = np.asarray(time_s, float)
    inter = np.array([lab == "intermittent" for lab in labels], float)
    out = np.empty(t.size)
    start = 0
    for k in range(t.size):
        while t[k] - t[start] > window_s:
            start += 1
        out[k] = inter[start:k + 1].mean()
    return out


def transition_radii(time_s, radius_cm, labels, window_s: float = 10.0) -> dict[str, float]:
    """``r1``, ``r2``, ``r3`` (cm) of a growing pile's labelled history (NaN where never reached).

    Examples
    --------
    >>> t = np.arange(100.0)
    >>> labels = ["unstable"] * 20 + ["continuous"] * 40 + ["intermittent", "continuous"] * 10 + ["intermittent"] * 20
    >>> {k: round(v, 1) for k, v in transition_radii(t, t / 10, labels).items()}
    {'r1': 2.0, 'r2': 6.0, 'r3': 8.0}
    """
    t = np.asarray(time_s, float)
    r = np.asarray(radius_cm, float)
    nan = math.nan
    r1 = r2 = r3 = nan
    k1 = None
    run_start = None
    for k, lab in enumerate(labels):
        if lab == "continuous":
            run_start = k if run_start is None else run_start
            if t[k] - t[run_start] >= window_s:
                k1 = run_start
                break
        else:
            run_start = None
    if k1 is not None:
        r1 = float(r[k1])
        after = [k for k in range(k1, len(labels)) if labels[k] == "intermittent"]
        if after:
            r2 = float(r[after[0]])
    tail = len(labels)
    while tail > 0 and labels[tail - 1] == "intermittent":
        tail -= 1
    if tail < len(labels) and t[-1] - t[tail] >= window_s:
        r3 = float(r[tail])
    return {"r1": r1, "r2": r2, "r3": r3}


# --------------------------------------------------------------------------- share radii

WINDOW_CM = 0.5                  # the sliding radius window of the regime shares
STEP_CM = 0.05                   # spacing of its centres
CONTINUOUS_MIN = 0.5             # r1: the continuous river holds the majority of a window ...
R1_HOLD_CM = 0.5                 # ... at every centre over this much radius
INTERMITTENT_MIN = 0.25          # r2: a quarter of the samples intermittent ...
R2_HOLD_CM = 1.0                 # ... in the window and from it to this far past the centre
CONTINUOUS_GONE = 0.05           # r3: the continuous share at most this, to the end


def regime_profile(radius_cm, labels, settled, window_cm: float = WINDOW_CM,
                   step_cm: float = STEP_CM) -> dict:
    """Each label's share over the settled samples within ``window_cm / 2`` of each centre.

    The centres are ``step_cm`` apart, the first and last ``window_cm / 2`` inside the
    settled history's radii; a centre whose window holds no sample is left out.

    Examples
    --------
    >>> r = np.linspace(1.0, 3.0, 201)
    >>> lab = np.where(r < 2.0, "unstable", "continuous")
    >>> prof = regime_profile(r, lab, np.ones(r.size, bool), window_cm=0.5, step_cm=0.25)
    >>> [float(round(c, 2)) for c in prof["centre"]], [float(round(v, 2)) for v in prof["continuous"]]
    ([1.25, 1.5, 1.75, 2.0, 2.25, 2.5, 2.75], [0.0, 0.0, 0.02, 0.51, 1.0, 1.0, 1.0])
    """
    r, lab, ok = np.asarray(radius_cm, float), np.asarray(labels), np.asarray(settled, bool)
    r, lab = r[ok], lab[ok]
    half = window_cm / 2
    n = int(math.floor((r.max() - r.min() - window_cm) / step_cm + 1e-9)) + 1 if r.size else 0
    centres = [float(r.min() + half + k * step_cm) for k in range(max(n, 0))]
    prof = {"centre": [], **{name: [] for name in LABELS}}
    for c in centres:
        inside = lab[np.abs(r - c) <= half + 1e-12]
        if inside.size == 0:
            continue
        prof["centre"].append(c)
        for name in LABELS:
            prof[name].append(float(np.mean(inside == name)))
    return {key: np.asarray(val, float) for key, val in prof.items()}


def longest_majority(centre, share, floor: float = CONTINUOUS_MIN) -> tuple[float, float]:
    """(start, length in cm) of the longest run of centres whose share is at least ``floor``
    (length 0 for a single centre; NaN, 0 where there is none).

    Examples
    --------
    >>> longest_majority(np.arange(6) * 0.1, np.array([0.6, 0.2, 0.7, 0.8, 0.9, 0.1]))
    (0.2, 0.2)
    """
    best, run_start = (math.nan, 0.0), None
    for k, c in enumerate(centre):
        if share[k] >= floor:
            run_start = k if run_start is None else run_start
            length = float(centre[k] - centre[run_start])
            if math.isnan(best[0]) or length > best[1] + 1e-9:
                best = (round(float(centre[run_start]), 9), round(length, 9))
        else:
            run_start = None
    return best


def _first_r1(centre, continuous, hold_cm: float) -> float:
    """The first centre from which the continuous share stays at least CONTINUOUS_MIN for hold_cm."""
    for k, c in enumerate(centre):
        stretch = (centre >= c - 1e-9) & (centre <= c + hold_cm + 1e-9)
        if centre[-1] >= c + hold_cm - 1e-9 and (continuous[stretch] >= CONTINUOUS_MIN).all():
            return float(c)
    return math.nan


def pile_radii(time_s, radius_cm, labels, window_s: float) -> dict:
    """:func:`share_radii` of a run's history, over its settled samples: those a labelling window
    ``window_s`` after the first sample, with a pile (label not ``none``). What ``summary.json``
    and the phase-diagram experiment report.

    Examples
    --------
    >>> t = np.arange(0.0, 100.0, 0.5)
    >>> labels = ["unstable"] * 40 + ["continuous"] * 80 + ["intermittent"] * 80
    >>> {k: round(v, 2) for k, v in pile_radii(t, 1 + t / 20, labels, 10.0).items() if k in ("r1", "r2", "r3")}
    {'r1': 2.0, 'r2': 3.9, 'r3': 4.25}
    """
    return share_radii(radius_cm, labels, settled_samples(time_s, labels, window_s))


def settled_samples(time_s, labels, window_s: float) -> np.ndarray:
    """Which samples have a settled label: a labelling window ``window_s`` after the first sample
    (the first window's labels read a partial window), with a pile (label not ``none``)."""
    t = np.asarray(time_s, float)
    return (t - t[0] >= window_s) & (np.asarray(labels) != "none")


def share_radii(radius_cm, labels, settled, window_cm: float = WINDOW_CM, step_cm: float = STEP_CM,
                r1_hold_cm: float = R1_HOLD_CM, r2_min: float = INTERMITTENT_MIN,
                r2_hold_cm: float = R2_HOLD_CM) -> dict:
    """r1, r2, r3 (cm), the continuous window's width and continuous share, read from the regime
    shares over a sliding radius window (the module's docstring states the definitions).

    NaN where the history does not get there; ``r3`` NaN too where the run ends before the
    continuous share has stayed gone for a window; ``window_cm`` of the result 0 where there
    is no r1, and measured to the end of the history where there is no r2 (``window_open``);
    ``longest_continuous_from`` / ``_cm``: the longest stretch of centres with a continuous
    majority, whatever its length; ``continuous_max``: the largest continuous share of a
    window. ``r1_hold_cm``, ``r2_min`` and ``r2_hold_cm`` replace
    ``R1_HOLD_CM``, ``INTERMITTENT_MIN`` and ``R2_HOLD_CM`` (to read the radii's sensitivity).
    """
    r, lab, ok = np.asarray(radius_cm, float), np.asarray(labels), np.asarray(settled, bool)
    prof = regime_profile(r, lab, ok, window_cm, step_cm)
    centre, cont = prof["centre"], prof["continuous"]
    out = {"r1": math.nan, "r2": math.nan, "r3": math.nan, "window_cm": 0.0, "window_continuous": math.nan,
           "window_open": False, "longest_continuous_from": math.nan, "longest_continuous_cm": 0.0,
           "continuous_max": math.nan}
    if centre.size == 0:
        return out
    out["longest_continuous_from"], out["longest_continuous_cm"] = longest_majority(centre, cont)
    out["continuous_max"] = float(cont.max())
    r1 = _first_r1(centre, cont, r1_hold_cm)
    cont_any = np.nonzero(ok & (lab == "continuous"))[0]
    start = r1 if np.isfinite(r1) else (float(r[cont_any[0]]) if cont_any.size else -math.inf)
    rs, ls = r[ok], lab[ok]
    r2 = math.nan
    inter = ls == "intermittent"
    for c in centre[centre >= start - 1e-9]:
        # only samples from r1 (or the onset) on: the window at r1 reaches back into the unstable start
        first = rs >= max(c - window_cm / 2, start)
        window, ahead = first & (rs <= c + window_cm / 2), first & (rs <= c + r2_hold_cm)
        if inter[window].mean() >= r2_min and inter[ahead].mean() >= r2_min:
            r2 = float(c)
            break
    r3 = math.nan
    if np.isfinite(r2):
        # intermittent only: the continuous river gone for good and the intermittent share kept
        # (a pile that stays unstable, its river never settled, has no r3)
        gone = (cont <= CONTINUOUS_GONE) & (prof["intermittent"] >= r2_min)
        for k in np.nonzero(centre >= r2 - 1e-9)[0]:
            if gone[k:].all():
                r3 = float(centre[k]) if centre[-1] - centre[k] >= window_cm - 1e-9 else math.nan
                break
    out.update(r1=r1, r2=r2, r3=r3)
    if np.isfinite(r1):
        end = r2 if np.isfinite(r2) else float(rs.max())
        inside = (rs >= r1) & (rs < end) if end > r1 else np.zeros(rs.size, bool)
        out.update(window_cm=max(end - r1, 0.0), window_open=not np.isfinite(r2),
                   window_continuous=float(np.mean(ls[inside] == "continuous")) if inside.any() else math.nan)
    return out
