"""The topography of an intermittent pile: its undulating outer ring, valleys and crests, and deltas at the foot.

The paper (its Fig. 2, lower panel, and the section on the intermittent regime) sees an
intermittent pile with a smooth inner disc and an undulating outer ring about 6 cm wide;
the valleys of the ring stand at 37.1 +- 0.16 deg and its crests at 36.1 +- 0.20 deg; and
deltas at the foot, laid by avalanches at the stop angle Phi1 over a base delta_r beyond
the cone, whose radial extent l from the bottom of the pile obeys
(l + delta_r) tan Phi1 = l tan Phi0. Pure numpy functions on a static height field
(``[i, j]`` cells of ``dx_cm``, the axis at cell coordinates ``centre``, azimuth
counter-clockwise from ``+i`` as in :mod:`ca_river.observe.river`):

- :func:`roughness_by_radius`: at each radius, the spread over azimuth of the radial
  slope, after removing the slowly varying part (the helicoid's single step and any
  lobe wider than ``smooth_deg``), in degrees;
- :func:`ring_width_cm`: the radial width of the outermost band, ending at the foot,
  where that roughness exceeds a threshold;
- :func:`valley_crest_slopes`: in the ring, the radial slope at the azimuths where the
  surface (at the ring's middle radius) is lowest (valleys) and highest (crests);
- :func:`find_deltas`: lobes of the footprint that stand out beyond the foot around them,
  with their base delta_r, their slope, the cone's slope beside them, their radial extent
  l (from the cone's foot up to where the lobe stops standing above the cone) and the
  l predicted from the measured slopes and base: ``delta_r tan Phi1 / (tan Phi0 - tan Phi1)``.

Examples
--------
>>> round(predicted_delta_extent_cm(0.4, 36.5, 33.0), 2)
2.87
"""

from __future__ import annotations

import math

import numpy as np

from ca_river.observe.observables import FOOT_THRESHOLD_CM, footprint_radius_cm
from ca_river.observe.river import _ray_angles, _row_nanmean, _sample, bin_centres_deg

__all__ = ["predicted_delta_extent_cm", "foot_radius_by_azimuth", "roughness_by_radius", "ring_width_cm",
           "valley_crest_slopes", "find_deltas", "measure"]


def predicted_delta_extent_cm(delta_r_cm: float, rest_deg: float, stop_deg: float) -> float:
    """l from (l + delta_r) tan Phi1 = l tan Phi0, i.e. delta_r tan Phi1 / (tan Phi0 - tan Phi1) (cm); NaN if Phi0 <= Phi1."""
    t0, t1 = math.tan(math.radians(rest_deg)), math.tan(math.radians(stop_deg))
    return delta_r_cm * t1 / (t0 - t1) if t0 > t1 else math.nan


def foot_radius_by_azimuth(static_cm: np.ndarray, dx_cm: float, centre, bins: int = 180, per_bin: int = 3,
                           threshold_cm: float = FOOT_THRESHOLD_CM, r_max_cm: float | None = None) -> np.ndarray:
    """Where each ray leaves the pile: the first radius beyond which the height stays below the threshold (cm).

    Along ``per_bin`` rays per sector, sampled every fifth of a cell, the outermost radius
    with a (bilinear) height above ``threshold_cm``, interpolated to the crossing; the
    sector's rays are averaged.

    Examples
    --------
    >>> ii, jj = np.indices((61, 61))
    >>> cone = np.clip(0.7 * (2.0 - 0.1 * np.hypot(ii - 30, jj - 30)), 0, None)
    >>> foot_radius_by_azimuth(cone, 0.1, (30, 30), bins=4, threshold_cm=0.07).round(2).tolist()
    [1.9, 1.9, 1.9, 1.9]
    """
    static_cm = np.asarray(static_cm, dtype=np.float64)
    if r_max_cm is None:
        r_max_cm = 0.5 * min(static_cm.shape) * dx_cm * math.sqrt(2.0)
    step = dx_cm / 5.0
    r = np.arange(0.0, r_max_cm + step / 2, step)
    theta = _ray_angles(bins, per_bin)[:, :, None]
    h = _sample(static_cm, dx_cm, centre, theta, r[None, None, :])
    above = np.where(np.isfinite(h), h > threshold_cm, False)
    last = above.shape[2] - 1 - np.argmax(above[:, :, ::-1], axis=2)
    has = above.any(axis=2)
    k = np.clip(last, 0, r.size - 2)
    h0 = np.take_along_axis(h, k[:, :, None], axis=2)[:, :, 0]
    h1 = np.take_along_axis(h, (k + 1)[:, :, None], axis=2)[:, :, 0]
    with np.errstate(invalid="ignore", divide="ignore"):
        frac = np.clip(np.where(np.isfinite(h1) & (h0 > h1), (h0 - threshold_cm) / (h0 - h1), 0.0), 0.0, 1.0)
    rr = np.where(has, r[k] + frac * step, 0.0)
    return _row_nanmean(rr)


def _smooth_periodic(values: np.ndarray, half_bins: int) -> np.ndarray:
    """Running mean over ``2 half_bins + 1`` bins, periodic."""
    if half_bins <= 0:
        return values.copy()
    v = np.asarray(values, dtype=np.float64)
    kernel = np.ones(2 * half_bins + 1) / (2 * half_bins + 1)
    padded = np.concatenate([v[-half_bins:], v, v[:half_bins]])
    return np.convolve(padded, kernel, mode="valid")


def _heights(static_cm, dx_cm, centre, radii_cm, bins):
    theta = bin_centres_deg(bins)[:, None] * math.pi / 180.0
    return _sample(static_cm, dx_cm, centre, theta, np.asarray(radii_cm, dtype=np.float64)[None, :])  # (bins, nr)


def roughness_by_radius(static_cm: np.ndarray, dx_cm: float, centre, radii_cm, bins: int = 180,
                        smooth_deg: float = 60.0, baseline_cm: float = 0.5) -> np.ndarray:
    """Rms over azimuth of the radial slope at each radius, minus its running mean over ``smooth_deg`` (degrees).

    The slope at radius r along each azimuth bin's centre is the mean tangent over
    ``[r - baseline/2, r + baseline/2]``; the running mean over azimuth keeps what varies
    slowly (the helicoid's one step, a pile off centre), so only undulations narrower
    than about ``smooth_deg`` count. NaN at radii where some ray leaves the lattice.

    Examples
    --------
    >>> ii, jj = np.indices((81, 81))
    >>> r = 0.1 * np.hypot(ii - 40, jj - 40); th = np.arctan2(jj - 40, ii - 40)
    >>> t = np.where(r > 2.0, np.tan(np.radians(36.5 + np.sin(12 * th))), np.tan(np.radians(36.5)))
    >>> h = 3.0 - np.where(r > 2.0, 2.0 * np.tan(np.radians(36.5)) + t * (r - 2.0), t * r)
    >>> roughness_by_radius(h, 0.1, (40, 40), [1.0, 3.0]).round(2).tolist()
    [0.03, 0.68]
    """
    radii = np.asarray(radii_cm, dtype=np.float64)
    half_b = baseline_cm / 2.0
    h_in = _heights(static_cm, dx_cm, centre, radii - half_b, bins)
    h_out = _heights(static_cm, dx_cm, centre, radii + half_b, bins)
    slope = np.degrees(np.arctan((h_in - h_out) / baseline_cm))          # (bins, nr)
    half = int(round(smooth_deg / 2.0 / (360.0 / bins)))
    out = []
    for col in slope.T:
        if not np.isfinite(col).all():
            out.append(math.nan)
            continue
        dev = col - _smooth_periodic(col, half)
        out.append(float(np.sqrt(np.mean(dev * dev))))
    return np.asarray(out)


def ring_width_cm(radii_cm, roughness, foot_radius_cm: float, threshold: float) -> tuple[float, float]:
    """``(width, inner_radius)`` of the outermost band of radii, reaching the foot, rougher than the threshold (cm).

    The band is the contiguous run of radii (inside the foot) whose roughness exceeds
    ``threshold`` and that contains the outermost radius inside the foot; its width is
    ``foot_radius - inner_radius``. ``(0.0, foot_radius)`` when the surface by the foot
    is smooth.

    Examples
    --------
    >>> ring_width_cm([1, 2, 3, 4, 5], [0.0, 0.0, 0.02, 0.03, 0.02], 5.5, 0.01)
    (3.0, 2.5)
    """
    r = np.asarray(radii_cm, dtype=np.float64)
    s = np.asarray(roughness, dtype=np.float64)
    inside = np.nonzero((r < foot_radius_cm) & np.isfinite(s))[0]
    if inside.size == 0 or not s[inside[-1]] > threshold:
        return 0.0, float(foot_radius_cm)
    k = inside[-1]
    while k - 1 >= 0 and np.isfinite(s[k - 1]) and s[k - 1] > threshold:
        k -= 1
    inner = 0.5 * (r[k - 1] + r[k]) if k > 0 else float(r[0])
    return float(foot_radius_cm - inner), float(inner)


def valley_crest_slopes(static_cm: np.ndarray, dx_cm: float, centre, r_inner_cm: float, r_outer_cm: float,
                        bins: int = 180, smooth_deg: float = 60.0, share: float = 0.25) -> dict:
    """Radial slopes of the ring's valleys and crests (degrees).

    At the ring's middle radius the height's deviation from its running mean over
    ``smooth_deg`` sorts the azimuth bins; the lowest ``share`` of them are valleys, the
    highest crests. Each bin's slope is the mean tangent between ``r_inner_cm`` and
    ``r_outer_cm`` (:func:`ca_river.observe.river.slope_by_azimuth`).

    Returns
    -------
    dict
        ``valley_deg``, ``valley_sd_deg``, ``crest_deg``, ``crest_sd_deg`` (NaN when the
        band is empty or leaves the lattice).

    Examples
    --------
    >>> ii, jj = np.indices((121, 121))
    >>> r = 0.1 * np.hypot(ii - 60, jj - 60); th = np.arctan2(jj - 60, ii - 60)
    >>> t = np.tan(np.radians(36.6 + 0.5 * np.cos(8 * th)))       # valleys 37.1, crests 36.1
    >>> h = np.where(r < 2.0, 4.0 - 0.73 * r, 4.0 - 0.73 * 2.0 - t * (r - 2.0))
    >>> d = valley_crest_slopes(h, 0.1, (60, 60), 2.2, 5.0)
    >>> round(d["valley_deg"], 1), round(d["crest_deg"], 1)
    (37.0, 36.1)
    """
    from ca_river.observe.river import slope_by_azimuth

    nan = math.nan
    if not r_outer_cm > r_inner_cm:
        return {"valley_deg": nan, "valley_sd_deg": nan, "crest_deg": nan, "crest_sd_deg": nan}
    mid = 0.5 * (r_inner_cm + r_outer_cm)
    h = _heights(static_cm, dx_cm, centre, [mid], bins)[:, 0]
    slopes = slope_by_azimuth(static_cm, dx_cm, centre, r_inner_cm, r_outer_cm, bins=bins, per_bin=1)
    if not (np.isfinite(h).all() and np.isfinite(slopes).all()):
        return {"valley_deg": nan, "valley_sd_deg": nan, "crest_deg": nan, "crest_sd_deg": nan}
    dev = h - _smooth_periodic(h, int(round(smooth_deg / 2.0 / (360.0 / bins))))
    order = np.argsort(dev)
    n = max(1, int(round(share * bins)))
    valleys, crests = slopes[order[:n]], slopes[order[-n:]]
    return {"valley_deg": float(valleys.mean()), "valley_sd_deg": float(valleys.std()),
            "crest_deg": float(crests.mean()), "crest_sd_deg": float(crests.std())}


def find_deltas(static_cm: np.ndarray, dx_cm: float, centre, *, bins: int = 180, baseline_deg: float = 90.0,
                min_base_cm: float | None = None, max_width_deg: float = 60.0) -> list[dict]:
    """Deltas at the foot: lobes of the footprint that stand out beyond the foot around them.

    The baseline foot is the running median of the foot radius (:func:`foot_radius_by_azimuth`)
    over ``baseline_deg``; a delta is a run of bins (at most ``max_width_deg`` wide) whose
    foot lies at least ``min_base_cm`` (default ``max(0.15, 1.5 dx)``) beyond it. For each:

    - ``base_cm``: the largest excess of its foot over the baseline (its delta_r);
    - ``cone_slope_deg``: the cone's slope beside it, from the height profiles of the
      baseline bins within ``baseline_deg / 2`` on either side (median profile), over the
      lowest 40 % of the cone's radius;
    - ``l_cm``: from the cone's foot inwards, how far the lobe's median profile stands
      above the cone's: the stretch where it stands more than a tenth of
      ``base_cm * tan(cone slope)`` above it, with the excess extrapolated linearly to
      zero;
    - ``slope_deg``: the lobe's mean slope from its own foot up to ``R - l``;
    - ``l_predicted_cm``: :func:`predicted_delta_extent_cm` of the measured base, the
      measured cone slope (Phi0) and the measured lobe slope (Phi1); NaN unless the
      lobe is the gentler.

    Examples
    --------
    >>> ii, jj = np.indices((161, 161))
    >>> r = 0.1 * np.hypot(ii - 80, jj - 80); th = np.degrees(np.arctan2(jj - 80, ii - 80)) % 360
    >>> t0, t1 = np.tan(np.radians(36.5)), np.tan(np.radians(33.0))
    >>> h = np.clip((6.0 - r) * t0, 0, None)
    >>> lobe = np.abs(th - 90.0) < 12.0
    >>> h = np.where(lobe, np.maximum(h, np.clip((6.4 - r) * t1, 0, None)), h)
    >>> d = find_deltas(h, 0.1, (80, 80))
    >>> len(d), round(d[0]["azimuth_deg"]), round(d[0]["base_cm"], 1), round(d[0]["l_cm"], 1)
    (1, 90, 0.4, 2.8)
    >>> round(d[0]["slope_deg"], 1), round(d[0]["cone_slope_deg"], 1), round(d[0]["l_predicted_cm"], 1)
    (33.0, 36.5, 2.8)
    """
    static_cm = np.asarray(static_cm, dtype=np.float64)
    if min_base_cm is None:
        min_base_cm = max(0.15, 1.5 * dx_cm)
    foot = foot_radius_by_azimuth(static_cm, dx_cm, centre, bins=bins)
    w = 360.0 / bins
    half = max(1, int(round(baseline_deg / 2.0 / w)))
    padded = np.concatenate([foot[-half:], foot, foot[:half]])
    base = np.array([np.median(padded[k:k + 2 * half + 1]) for k in range(bins)])
    excess = foot - base
    lobe = excess >= min_base_cm
    if lobe.all() or not lobe.any():
        return []
    deltas = []
    start = int(np.argmin(lobe))                   # begin the scan at a bin outside any lobe
    k = 0
    while k < bins:
        idx = (start + k) % bins
        if not lobe[idx]:
            k += 1
            continue
        run = []
        while k < bins and lobe[(start + k) % bins]:
            run.append((start + k) % bins)
            k += 1
        if len(run) * w > max_width_deg:
            continue
        deltas.append(_measure_delta(static_cm, dx_cm, centre, run, foot, base, lobe, bins, half))
    return [d for d in deltas if d is not None]


def _measure_delta(static_cm, dx_cm, centre, run, foot, base, lobe, bins, half):
    w = 360.0 / bins
    centres = bin_centres_deg(bins)
    r_cone = float(np.median(base[run]))
    step = dx_cm / 2.0
    rr = np.arange(0.0, r_cone + 1.5 * float(np.max(foot[run] - base[run])) + dx_cm, step)
    h = _heights(static_cm, dx_cm, centre, rr, bins)
    side = [(run[0] - d) % bins for d in range(1, half + 1)] + [(run[-1] + d) % bins for d in range(1, half + 1)]
    side = [b for b in side if not lobe[b]]
    if not side:
        return None
    cone = np.nanmedian(h[side], axis=0)
    mine = np.nanmedian(h[run], axis=0)
    lo = rr >= 0.6 * r_cone
    inside = lo & (rr <= r_cone - dx_cm)
    if inside.sum() < 3:
        return None
    tan_cone = -np.polyfit(rr[inside], cone[inside], 1)[0]
    base_cm = float(np.max(foot[run] - base[run]))
    tol = 0.1 * base_cm * max(tan_cone, 0.1)
    above = (mine - cone > tol) & (rr <= r_cone)
    # from the cone's foot inwards, the contiguous stretch where the lobe stands above the cone
    k = int(np.searchsorted(rr, r_cone, side="right")) - 1
    top = k
    while top - 1 >= 0 and above[top - 1]:
        top -= 1
    l_cm = 0.0
    if above[max(k - 1, 0)]:
        # the lobe's excess over the cone falls linearly uphill: extrapolate it to zero
        sel = np.arange(top, k)
        l_cm = float(r_cone - rr[top])
        if sel.size >= 3:
            slope_d, icpt = np.polyfit(rr[sel], (mine - cone)[sel], 1)
            if slope_d > 0:
                l_cm = float(min(r_cone, max(0.0, r_cone + icpt / slope_d)))
    r_lo, r_hi = r_cone - l_cm, r_cone + base_cm
    sel = (rr >= r_lo) & (rr <= r_hi) & (mine > FOOT_THRESHOLD_CM)
    slope = float(math.degrees(math.atan(-np.polyfit(rr[sel], mine[sel], 1)[0]))) if sel.sum() >= 3 else math.nan
    cone_deg = float(math.degrees(math.atan(tan_cone)))
    az = math.degrees(math.atan2(np.sin(np.radians(centres[run])).sum(), np.cos(np.radians(centres[run])).sum())) % 360
    return {"azimuth_deg": float(az), "width_deg": len(run) * w, "base_cm": base_cm, "cone_radius_cm": r_cone,
            "cone_slope_deg": cone_deg, "slope_deg": slope, "l_cm": l_cm,
            "l_predicted_cm": predicted_delta_extent_cm(base_cm, cone_deg, slope) if np.isfinite(slope) else math.nan}


def measure(static_cm: np.ndarray, dx_cm: float, centre, *, ring_threshold_deg: float = 0.25,
            ring_contrast: float = 1.5) -> dict:
    """The topography numbers of one pile (see the module's docstring): ring, valleys and crests, deltas.

    The ring is the outer band where the slope's rms undulation (:func:`roughness_by_radius`)
    exceeds both ``ring_threshold_deg`` (a quarter of the paper's 1 degree between valleys
    and crests, whose rms would be 0.35 degree for a sinusoidal swing) and ``ring_contrast``
    times the median undulation of the inner disc (0.2 R to 0.5 R): an outer ring rougher
    than the inner disc, as in the paper. Valley and crest slopes are measured in the ring
    (NaN without one) and, for comparison whatever the ring, in the outer half of the
    flank (``outer_valley_slope_deg``, ``outer_crest_slope_deg``: 0.5 R to R - 0.2 cm).
    ``inner_roughness_deg`` and ``outer_roughness_deg`` are the median undulations of the
    inner disc and of the outer half. The delta numbers are medians over the deltas found
    (``deltas`` counts them).
    """
    static_cm = np.asarray(static_cm, dtype=np.float64)
    R = footprint_radius_cm(static_cm, dx_cm)
    nan = math.nan
    out = {"radius_cm": R}
    if R < 5 * dx_cm:
        return {**out, "ring_width_cm": nan, "valley_slope_deg": nan, "crest_slope_deg": nan, "deltas": 0,
                "outer_valley_slope_deg": nan, "outer_crest_slope_deg": nan, "inner_roughness_deg": nan,
                "outer_roughness_deg": nan,
                "delta_base_cm": nan, "delta_l_cm": nan, "delta_l_predicted_cm": nan, "delta_slope_deg": nan,
                "cone_slope_deg": nan}
    radii = np.arange(0.2 * R, R - 0.25, dx_cm)
    rough = roughness_by_radius(static_cm, dx_cm, centre, radii)
    disc = rough[(radii <= 0.5 * R) & np.isfinite(rough)]
    outer_band = rough[(radii >= 0.5 * R) & np.isfinite(rough)]
    out["inner_roughness_deg"] = float(np.median(disc)) if disc.size else nan
    out["outer_roughness_deg"] = float(np.median(outer_band)) if outer_band.size else nan
    threshold = max(ring_threshold_deg, ring_contrast * out["inner_roughness_deg"]) if disc.size else ring_threshold_deg
    width, inner = ring_width_cm(radii, rough, R, threshold)
    out["ring_width_cm"] = width
    out["ring_inner_cm"] = inner
    if width >= 3 * dx_cm:
        vc = valley_crest_slopes(static_cm, dx_cm, centre, inner, R - 2 * dx_cm)
    else:
        vc = {"valley_deg": nan, "crest_deg": nan}
    out["valley_slope_deg"], out["crest_slope_deg"] = vc["valley_deg"], vc["crest_deg"]
    vc = valley_crest_slopes(static_cm, dx_cm, centre, 0.5 * R, R - 0.2)
    out["outer_valley_slope_deg"], out["outer_crest_slope_deg"] = vc["valley_deg"], vc["crest_deg"]
    deltas = find_deltas(static_cm, dx_cm, centre)
    out["deltas"] = len(deltas)
    for key, name in (("base_cm", "delta_base_cm"), ("l_cm", "delta_l_cm"), ("l_predicted_cm", "delta_l_predicted_cm"),
                      ("slope_deg", "delta_slope_deg"), ("cone_slope_deg", "cone_slope_deg")):
        vals = [d[key] for d in deltas if np.isfinite(d[key])]
        out[name] = float(np.median(vals)) if vals else nan
    return out
