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
  consistency of the azimuth's steps at least ``consistency_min``, 0.7); else **unstable**
  (rivers that appear and disappear, or wander both ways).

From the labels of a growing pile: ``r1`` is the radius where the first continuous
stretch of at least one window begins; ``r2`` the radius of the first intermittent
sample after it; ``r3`` the radius where the final, all-intermittent stretch (at least
one window long) begins. Any of them is NaN when the history never gets there.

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

from ca_river.observe import stopup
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
        steps = np.diff(az[sl][flowing[sl] & np.isfinite(az[sl])])
        steps = steps[steps != 0]
        consistency = abs(np.sign(steps).sum()) / steps.size if steps.size else 0.0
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
