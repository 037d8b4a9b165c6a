"""Observables of a heap in a Hele-Shaw cell, and the critical length x_ci.

The cell's lattice is ``nx`` cells along the base (x, from the side wall) by the gap's
cells across (y). Everything here works on gap-averaged profiles: the heap's height
h(x) and the rolling layer's thickness m(x), in cm.

- **Foot**: where the surface h + m crosses the reading line ``line_height_cm`` above
  the base (the paper reads a line 0.5 cm up), interpolated linearly between cells so
  that a foot fed continuously moves a little every sample.
- **Flow reach**: the farthest x where the rolling layer is thicker than
  :data:`FLOW_CM`.
- **Stop-up front**: between two samples the flow's reach retreated uphill by at least
  :data:`FRONT_CELLS` cells, short of the heap's toe, while mass still rolls above it:
  deposition climbing the slope from the foot (the paper's "stop-up front").
- **x_ci**: the foot's motion turns from smooth growth into a ladder. Each sample
  interval either advances the foot or not (a *stall*); the share of stalls in windows
  of ``window_s`` is low while the heap grows smoothly and high once it grows by
  avalanches (long stalls, then jumps). The transition is the start of the first
  window with a stall share of at least :data:`LADDER_SHARE` after which at least
  :data:`LADDER_PERSIST` of all windows are ladder windows; x_ci is the foot's position
  there.
"""

from __future__ import annotations

import math

import numpy as np

from .observables import FOOT_THRESHOLD_CM

#: A rolling layer thinner than this (cm, gap mean; about a tenth of a grain) is not a flow.
FLOW_CM = 0.002
#: A stop-up front is a retreat of the flow's reach by at least this many cells between samples.
FRONT_CELLS = 2
#: A window is a ladder window when the foot stalls in at least this share of its intervals.
LADDER_SHARE = 0.5
#: ... and the transition is where at least this share of all later windows are ladder windows.
LADDER_PERSIST = 0.75


def gap_profile_cm(field_cm: np.ndarray) -> np.ndarray:
    """The gap-averaged profile of a field shaped (x cells, gap cells), in cm.

    Examples
    --------
    >>> gap_profile_cm(np.array([[1.0, 3.0], [0.0, 1.0]])).tolist()
    [2.0, 0.5]
    """
    return np.asarray(field_cm, dtype=np.float64).mean(axis=1)


def heap_length_cm(static_cm: np.ndarray, dx_cm: float, threshold_cm: float = FOOT_THRESHOLD_CM) -> float:
    """The heap's length on the base: cells whose gap-mean static height exceeds the threshold (cm).

    Examples
    --------
    >>> heap_length_cm(np.array([[1.0, 1.0], [0.5, 0.5], [0.0, 0.0]]), 0.1)
    0.2
    """
    return float(np.count_nonzero(gap_profile_cm(static_cm) > threshold_cm) * dx_cm)


def foot_position_cm(surface_cm: np.ndarray, dx_cm: float, line_cm: float) -> float:
    """Distance from the side wall where the surface profile last crosses ``line_cm`` (cm).

    Cell i's centre lies at (i + 1/2) dx from the wall; between the last cell at or above
    the line and the next one the crossing is interpolated linearly. 0 when nothing
    reaches the line.

    Examples
    --------
    >>> foot_position_cm(np.array([3.0, 2.0, 1.0, 0.0]), 1.0, 0.5)   # crosses halfway between cells 2 and 3
    3.0
    >>> foot_position_cm(np.zeros(4), 1.0, 0.5)
    0.0
    """
    above = np.nonzero(np.asarray(surface_cm) >= line_cm)[0]
    if above.size == 0:
        return 0.0
    k = int(above[-1])
    x = (k + 0.5) * dx_cm
    if k + 1 < len(surface_cm):
        hk, hn = float(surface_cm[k]), float(surface_cm[k + 1])
        if hk > hn:
            x += dx_cm * (hk - line_cm) / (hk - hn)
    return float(x)


def flow_reach_cm(mobile_cm: np.ndarray, dx_cm: float, threshold_cm: float = FLOW_CM) -> float:
    """Distance from the wall of the farthest cell whose rolling layer exceeds ``threshold_cm`` (cm); 0 if none.

    Examples
    --------
    >>> round(flow_reach_cm(np.array([0.1, 0.05, 0.0, 0.0]), 0.1), 3)
    0.15
    """
    flowing = np.nonzero(np.asarray(mobile_cm) > threshold_cm)[0]
    return float((flowing[-1] + 0.5) * dx_cm) if flowing.size else 0.0


def stopup_front(reach_before_cm: float, reach_now_cm: float, toe_cm: float, mobile_now_cm: np.ndarray,
                 dx_cm: float, threshold_cm: float = FLOW_CM) -> bool:
    """True when deposition climbs the slope: the flow's reach retreated uphill by at least
    :data:`FRONT_CELLS` cells since the last sample, it stops short of the heap's toe
    (:func:`heap_length_cm`) by more than that, and mass still rolls above it.

    A whole layer stopping at once leaves nothing rolling and is not a front; a flow that
    ends at the foot is the continuous regime's (its reach flickers by a cell or so).

    Examples
    --------
    >>> m = np.array([0.1, 0.1, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0])
    >>> stopup_front(0.45, 0.15, 0.75, m, 0.1)      # the reach climbed from cell 4 to cell 1
    True
    >>> stopup_front(0.15, 0.45, 0.75, m, 0.1)      # advancing: an avalanche front, not a stop-up front
    False
    >>> stopup_front(0.45, 0.15, 0.75, np.zeros(8), 0.1)   # nothing rolls any more
    False
    """
    step = FRONT_CELLS * dx_cm - 1e-12
    if reach_now_cm <= 0.0 or reach_before_cm - reach_now_cm < step or toe_cm - reach_now_cm < step:
        return False
    return bool(np.count_nonzero(np.asarray(mobile_now_cm) > threshold_cm) >= 1)


def stall_shares(time_s, foot_cm, window_s: float) -> tuple[np.ndarray, np.ndarray]:
    """Start times of consecutive whole windows of ``window_s`` and the share of stalled intervals in each.

    An interval between two samples is stalled when the foot did not advance; a last,
    incomplete window is left out.

    Examples
    --------
    >>> t = np.arange(0, 10, 0.5); x = np.where(t < 5, t, 5.0)
    >>> starts, shares = stall_shares(t, x, 2.5)
    >>> starts.tolist(), shares.round(2).tolist()
    ([0.0, 2.5, 5.0], [0.0, 0.0, 1.0])
    """
    t = np.asarray(time_s, dtype=np.float64)
    x = np.asarray(foot_cm, dtype=np.float64)
    if t.size < 2:
        return np.zeros(0), np.zeros(0)
    stalled = np.diff(x) <= 0.0
    t_mid = t[:-1]
    n_win = int(math.floor((t[-1] - t[0]) / window_s + 1e-9))
    starts, shares = [], []
    for w in range(n_win):
        lo = t[0] + w * window_s
        sel = (t_mid >= lo - 1e-9) & (t_mid < lo + window_s - 1e-9)
        if sel.any():
            starts.append(lo)
            shares.append(float(stalled[sel].mean()))
    return np.array(starts), np.array(shares)


def critical_length(time_s, foot_cm, window_s: float, ignore_below_cm: float = 0.0) -> dict:
    """The continuous-to-intermittent transition of a heap's foot: ``x_ci_cm`` and ``t_ci_s``.

    Windows that start while the foot is still shorter than ``ignore_below_cm`` (the
    heap under the pour line) are not counted. NaN where the ladder never sets in.

    Examples
    --------
    Smooth growth x = sqrt(t) up to x = 7, then a ladder (stalls of 4 s, jumps of 0.3):

    >>> t = np.arange(0.0, 120.0, 0.1)
    >>> t7 = 49.0
    >>> ladder = 7.0 + 0.3 * np.floor((t - t7) / 4.0)
    >>> foot = np.where(t < t7, np.sqrt(t), ladder)
    >>> res = critical_length(t, foot, window_s=5.0)
    >>> round(res["x_ci_cm"], 1), res["t_ci_s"]
    (7.0, 50.0)
    """
    t = np.asarray(time_s, dtype=np.float64)
    x = np.asarray(foot_cm, dtype=np.float64)
    nan = float("nan")
    starts, shares = stall_shares(t, x, window_s)
    keep = np.interp(starts, t, x) >= ignore_below_cm if starts.size else np.zeros(0, bool)
    starts, shares = starts[keep], shares[keep]
    ladder = shares >= LADDER_SHARE
    for w in range(len(starts)):
        if ladder[w] and ladder[w:].mean() >= LADDER_PERSIST:
            t_ci = float(starts[w])
            return {"x_ci_cm": float(np.interp(t_ci, t, x)), "t_ci_s": t_ci,
                    "stall_share_before": float(shares[:w].mean()) if w else nan,
                    "stall_share_after": float(shares[w:].mean())}
    return {"x_ci_cm": nan, "t_ci_s": nan,
            "stall_share_before": float(shares.mean()) if shares.size else nan, "stall_share_after": nan}


def plot_spatiotemporal(path, time_s, x_cm, surface_cm, line_cm: float, t_ci_s: float | None = None,
                        title: str = "") -> None:
    """The paper's Fig. 9: sand (light) and air (dark) along the reading line, x across, time down.

    ``surface_cm`` is (samples, cells along x): the gap-mean surface h + m at each sample.
    The transition, when found, is marked by a line and its x_ci.
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    t = np.asarray(time_s)
    sand = np.asarray(surface_cm) >= line_cm
    fig, ax = plt.subplots(figsize=(5.0, 6.5))
    ax.imshow(sand, aspect="auto", cmap="cividis", interpolation="nearest",
              extent=(0.0, float(x_cm[-1] + (x_cm[1] - x_cm[0]) / 2), float(t[-1]), float(t[0])))
    if t_ci_s is not None and math.isfinite(t_ci_s):
        ax.axhline(t_ci_s, color="tab:red", lw=1.2)
        ax.annotate("continuous → intermittent", (0.02, t_ci_s), xycoords=("axes fraction", "data"),
                    xytext=(0, -4), textcoords="offset points", color="tab:red", fontsize=8, va="bottom")
    ax.set_xlabel("distance from the side wall x (cm)")
    ax.set_ylabel("time t (s)")
    ax.set_title(title or f"sand (light) and air along a line {line_cm:g} cm above the base", fontsize=9)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
