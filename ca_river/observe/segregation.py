"""Observables of the two grain classes (``grains.two_sizes``, issue 18): the coarse share of
the static surface against the distance from the side wall (Hele-Shaw cell) or the apex
(pile), the species fields of a snapshot, and the deposit's composition in a cut.

The static surface's composition is its active layer's, active_c / min(h, La) (La one
coarse grain); a bin's share is the bin's coarse quanta over its active quanta, so a bin of
bare floor has none (NaN).

Examples
--------
>>> import numpy as np
>>> from ca_river.model.scene import resolve_scene
>>> from ca_river.model.params import make_params
>>> scene = resolve_scene({"boundary": {"kind": "hele_shaw"}, "lattice": {"size_cm": 1.0},
...                        "grains": {"two_sizes": True}})
>>> p = make_params(scene)
>>> st = {"static": np.full((p.nx, p.ny), 300), "active_c": np.zeros((p.nx, p.ny), int)}
>>> st["active_c"][5:] = p.active_quanta
>>> d, share = surface_share_profile(scene, p, st)
>>> share.tolist()
[0.0, 0.0, 0.0, 0.0, 0.0, 1.0, 1.0, 1.0, 1.0, 1.0]
"""

from __future__ import annotations

import numpy as np

from ca_river.observe.observables import impact_centre

#: Columns of timeseries.csv with two grain sizes.
COLUMNS = ["coarse_surface_share", "coarse_share_near", "coarse_share_far", "coarse_mobile_share"]
#: The final profile a run with two sizes writes.
PROFILE_FILE = "segregation_profile.csv"


def distance_cm(scene: dict, p) -> np.ndarray:
    """Each cell's distance (cm) from the side wall (Hele-Shaw cell) or the impact point (pile)."""
    ii, jj = np.meshgrid(np.arange(p.nx), np.arange(p.ny), indexing="ij")
    if scene["boundary"]["kind"] == "hele_shaw":
        return (ii + 0.5) * p.dx_cm
    ci, cj = impact_centre(scene, (p.nx, p.ny), p.dx_cm)
    return np.hypot(ii - ci, jj - cj) * p.dx_cm


def surface_share_profile(scene: dict, p, state: dict) -> tuple[np.ndarray, np.ndarray]:
    """(distance bins in cm, coarse share of the static surface in each), bins one cell wide."""
    dist = distance_cm(scene, p)
    bins = np.floor(dist / p.dx_cm).astype(np.int64)
    active = np.minimum(np.asarray(state["static"], dtype=np.int64), p.active_quanta)
    n = int(bins.max()) + 1
    coarse = np.bincount(bins.ravel(), weights=np.asarray(state["active_c"], dtype=np.float64).ravel(), minlength=n)
    total = np.bincount(bins.ravel(), weights=active.astype(np.float64).ravel(), minlength=n)
    with np.errstate(invalid="ignore", divide="ignore"):
        share = np.where(total > 0, coarse / np.where(total > 0, total, 1.0), np.nan)
    return (np.arange(n) + 0.5) * p.dx_cm, share


def share_within(state: dict, p, mask: np.ndarray) -> float:
    """The coarse share of the static surface over the cells of ``mask`` (NaN where it has none)."""
    active = np.minimum(np.asarray(state["static"], dtype=np.int64), p.active_quanta)[mask]
    total = int(active.sum())
    return float(np.asarray(state["active_c"])[mask].sum()) / total if total > 0 else float("nan")


def snapshot_fields(p, state: dict) -> dict[str, np.ndarray]:
    """The species fields a snapshot carries (cm of coarse height; {} with one size)."""
    if not p.two_sizes:
        return {}
    q = p.q_cm
    return {"mobile_coarse_cm": (state["mobile_c"] * q).astype(np.float32),
            "active_coarse_cm": (state["active_c"] * q).astype(np.float32),
            "sub_coarse_cm": (state["sub_c"] * q).astype(np.float32),
            "active_cm": (np.minimum(state["static"], p.active_quanta) * q).astype(np.float32)}


def cut_history(times: np.ndarray, heights: np.ndarray, shares: np.ndarray, dz_cm: float) -> np.ndarray:
    """The deposit's coarse share in a cut (x, z) and the time each part was laid, from snapshots.

    Parameters
    ----------
    times : (k,) array
        Snapshot times (s).
    heights : (k, n) array
        The static height along the cut at each snapshot (cm).
    shares : (k, n) array
        The static surface's coarse share there (NaN on bare floor).
    dz_cm : float
        The cut's vertical resolution (cm).

    Returns
    -------
    numpy.ndarray
        Shape (2, n, nz): the coarse share of each (x, z) bin as laid (what a later erosion
        removed is NaN) and the time it was laid (s).
    """
    nz = int(np.ceil(np.nanmax(heights) / dz_cm)) + 1
    n = heights.shape[1]
    share_cut = np.full((n, nz), np.nan)
    time_cut = np.full((n, nz), np.nan)
    level = np.zeros(n, dtype=np.int64)
    for t, h, g in zip(times, heights, shares):
        top = np.floor(h / dz_cm).astype(np.int64)
        for i in range(n):
            if top[i] > level[i]:           # laid since the last snapshot: the surface's composition now
                share_cut[i, level[i]:top[i]] = g[i]
                time_cut[i, level[i]:top[i]] = t
            elif top[i] < level[i]:         # eroded
                share_cut[i, top[i]:level[i]] = np.nan
                time_cut[i, top[i]:level[i]] = np.nan
        level = top
    return np.stack([share_cut, time_cut])
