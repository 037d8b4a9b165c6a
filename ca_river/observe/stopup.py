"""Stop-up fronts: deposition climbing from the pile's foot towards its apex in the river.

In the intermittent regime the paper (after Douady et al.) sees the downhill flow stop
at the edge of the pile and "a finger of sand escalate from bottom to top": the lower end
of the flowing layer moves *uphill* while the grains below it come to rest. On the
lattice, at each sample:

- the river's sector is the ``half_width_deg`` window around the azimuth that holds the
  most mobile volume on the flank (outside the crater, ``r > inner_frac * R``);
- the *front radius* is the lower end of the fed flowing layer in that sector: following
  radial bins one cell wide from the top of the flank (``inner_frac * R``) downwards,
  each holding at least ``min_volume_cm3`` of mobile grains, across gaps of at most two
  bins (:func:`front_radius_cm`). A stream whose feed has stopped has no fed layer, so
  its draining or freezing is not taken for a front;
- a *stop-up front* is under way at a sample when the front radius has moved uphill
  (towards the axis) by at least one cell in each sampling interval of a climb of at
  least ``n_intervals`` (2) intervals, by at least a quarter of the foot radius (and
  0.3 cm) in all, with the sector staying within ``half_width_deg`` from one sample to
  the next (:func:`front_speed_cm_s`). Its value is the climb's uphill speed so far
  (cm/s); 0 when there is none.

A steady river has its lower end at the foot (moving outwards, slowly, as the pile
grows) and gives 0; so does a river whose feed stops (it is no longer fed).

Examples
--------
>>> t = np.arange(6) * 0.5
>>> r = np.array([5.0, 5.0, 4.6, 4.2, 3.8, 3.8])      # climbing 0.8 cm/s between 0.5 s and 2 s
>>> front_speed_cm_s(t, r, np.zeros(6), dx_cm=0.1, foot_radius=np.full(6, 4.0)).round(2).tolist()
[0.0, 0.0, 0.0, 0.0, 0.8, 0.0]
"""

from __future__ import annotations

import math

import numpy as np

from ca_river.observe.observables import footprint_radius_cm
from ca_river.observe.river import _circ_dist_deg, _polar, bin_centres_deg

__all__ = ["river_sector_deg", "front_radius_cm", "front_speed_cm_s"]


def river_sector_deg(mobile_cm: np.ndarray, dx_cm: float, centre, r_min_cm: float, bins: int = 36,
                     half_width_deg: float = 30.0) -> float | None:
    """Azimuth of the busiest flowing sector on the flank (degrees), or None when nothing flows.

    The circular mean, weighted by mobile volume, of the ``bins`` sector centres within
    ``half_width_deg`` of the sector holding the most mobile volume at ``r >= r_min_cm``.

    Examples
    --------
    >>> m = np.zeros((41, 41)); m[30:36, 20] = 0.05        # a stream along +i
    >>> river_sector_deg(m, 0.1, (20, 20), r_min_cm=0.5)
    5.0
    """
    mobile = np.asarray(mobile_cm, dtype=np.float64)
    r, theta = _polar(mobile.shape, dx_cm, centre)
    mask = (r >= r_min_cm) & (mobile > 0)
    if not mask.any():
        return None
    k = (theta[mask] / (2 * np.pi) * bins).astype(np.int64) % bins
    p = np.bincount(k, weights=mobile[mask], minlength=bins)
    c = bin_centres_deg(bins)
    near = _circ_dist_deg(c, c[int(np.argmax(p))]) <= half_width_deg + 1e-9
    w = p * near
    rad = np.radians(c)
    return float(math.degrees(math.atan2((w * np.sin(rad)).sum(), (w * np.cos(rad)).sum())) % 360.0)


def front_radius_cm(mobile_cm: np.ndarray, static_cm: np.ndarray, dx_cm: float, centre, *,
                    foot_radius_cm: float | None = None, half_width_deg: float = 30.0,
                    inner_frac: float = 0.25, min_volume_cm3: float | None = None,
                    azimuth_deg: float | None = None, max_gap: int = 2) -> tuple[float, float]:
    """The lower end of the fed flowing layer in the river's sector: ``(radius_cm, azimuth_deg)``.

    The fed layer is the flowing one that reaches up to the top of the flank (``inner_frac
    * R``), followed down in radial bins one cell wide across gaps of at most ``max_gap``
    bins; a stream cut off from its feed (its upper end retreating) has none.

    Parameters
    ----------
    mobile_cm, static_cm : (ni, nj) arrays
        Mobile thickness and static height (cm).
    dx_cm : float
        Cell size (cm).
    centre : (float, float)
        The pile's axis in cell coordinates.
    foot_radius_cm : float, optional
        Footprint radius; default :func:`ca_river.observe.observables.footprint_radius_cm`.
    half_width_deg : float
        Half-width of the river's sector.
    inner_frac : float
        The flank starts at ``inner_frac * R`` (the crater is left out).
    min_volume_cm3 : float, optional
        Mobile volume a radial bin needs to count as flowing; default three cells
        carrying 0.004 cm (a fifth of a grain).
    azimuth_deg : float, optional
        The sector's azimuth; default :func:`river_sector_deg`.

    Returns
    -------
    (float, float)
        Radius of the outer edge of the fed layer's lowest bin (cm) and the sector's
        azimuth; both NaN when nothing flows on the flank, the radius NaN when nothing
        flows at the top of the flank in the sector.

    Examples
    --------
    >>> m = np.zeros((81, 81)); s = np.ones((81, 81))
    >>> m[45:66, 40] = 0.05                  # flowing from 0.5 cm to 2.5 cm along +i
    >>> r, az = front_radius_cm(m, s, 0.1, (40, 40), foot_radius_cm=2.0, min_volume_cm3=1e-4)
    >>> round(r, 2), round(az, 6)
    (2.6, 5.0)
    >>> m[45:50, 40] = 0.0                   # cut off from the top of the flank (0.5 cm)
    >>> front_radius_cm(m, s, 0.1, (40, 40), foot_radius_cm=2.0, min_volume_cm3=1e-4)[0]
    nan
    """
    mobile = np.asarray(mobile_cm, dtype=np.float64)
    if foot_radius_cm is None:
        foot_radius_cm = footprint_radius_cm(np.asarray(static_cm), dx_cm)
    if min_volume_cm3 is None:
        min_volume_cm3 = 3 * 0.004 * dx_cm * dx_cm
    nan = float("nan")
    r_min = inner_frac * foot_radius_cm
    if azimuth_deg is None:
        azimuth_deg = river_sector_deg(mobile, dx_cm, centre, r_min, half_width_deg=half_width_deg)
    if azimuth_deg is None:
        return nan, nan
    r, theta = _polar(mobile.shape, dx_cm, centre)
    inside = (_circ_dist_deg(np.degrees(theta), azimuth_deg) <= half_width_deg) & (r >= r_min) & (mobile > 0)
    if not inside.any():
        return nan, float(azimuth_deg)
    k0 = int(r_min / dx_cm)
    k = (r[inside] / dx_cm).astype(np.int64) - k0
    vol = np.bincount(k, weights=mobile[inside] * dx_cm * dx_cm)
    flowing = vol >= min_volume_cm3
    # the fed layer: flowing from the top of the flank down, gaps of at most max_gap bins bridged
    if not flowing[: max_gap + 1].any():
        return nan, float(azimuth_deg)
    outer, gap = int(np.argmax(flowing)), 0
    for b in range(outer + 1, flowing.size):
        if flowing[b]:
            outer, gap = b, 0
        else:
            gap += 1
            if gap > max_gap:
                break
    return float((k0 + outer + 1) * dx_cm), float(azimuth_deg)


def front_speed_cm_s(time_s, front_radius, front_azimuth, *, dx_cm: float, foot_radius=None,
                     n_intervals: int = 2, min_climb_cm: float | None = None, min_climb_frac: float = 0.25,
                     half_width_deg: float = 30.0) -> np.ndarray:
    """Uphill speed of a stop-up front at each sample (cm/s, 0 where there is none).

    A climb is a run of consecutive sampling intervals in each of which the front radius
    fell by at least one cell (``dx_cm``) with the sector's azimuth staying within
    ``half_width_deg``. Sample ``k`` carries a front when the climb ending at ``k`` has
    lasted at least ``n_intervals`` intervals and has risen by at least ``min_climb_cm``
    (default ``max(0.3, 3 * dx_cm)``) and by ``min_climb_frac`` of the foot radius where
    it began (``foot_radius``, one value per sample; a quarter of the flank: the paper's
    fronts climb from the foot to the top); the value is the climb so far over the time
    it took. NaN radii (nothing fed) break a climb. Each value depends only on the
    samples up to ``k``, so a run continued from a checkpoint gives the same column.

    Examples
    --------
    >>> t = np.arange(5.0)
    >>> front_speed_cm_s(t, [6.0, 6.0, 6.1, 6.0, 6.1], np.zeros(5), dx_cm=0.1).tolist()   # a steady foot
    [0.0, 0.0, 0.0, 0.0, 0.0]
    """
    t = np.asarray(time_s, dtype=np.float64)
    r = np.asarray(front_radius, dtype=np.float64)
    az = np.asarray(front_azimuth, dtype=np.float64)
    foot = np.zeros(t.size) if foot_radius is None else np.nan_to_num(np.asarray(foot_radius, dtype=np.float64))
    if min_climb_cm is None:
        min_climb_cm = max(0.3, 3.0 * dx_cm)
    out = np.zeros(t.size)
    step_ok = np.zeros(t.size, dtype=bool)
    with np.errstate(invalid="ignore"):
        step_ok[1:] = (r[:-1] - r[1:] >= dx_cm * (1 - 1e-9)) & (_circ_dist_deg(az[1:], az[:-1]) <= half_width_deg)
    start = 0
    for k in range(1, t.size):
        if not step_ok[k]:
            start = k
            continue
        climb = r[start] - r[k]
        need = max(min_climb_cm, min_climb_frac * foot[start])
        if k - start >= n_intervals and climb >= need * (1 - 1e-9) and t[k] > t[start]:
            out[k] = climb / (t[k] - t[start])
    return out
