"""Observables of a pile computed from the lattice state, returned in physical units."""

from __future__ import annotations

import numpy as np

#: A cell belongs to the pile's footprint once its static height exceeds this (cm),
#: about two grain diameters: thinner deposits are run-out debris, not pile.
FOOT_THRESHOLD_CM = 0.04


def impact_centre(scene: dict, shape: tuple[int, int], dx_cm: float) -> tuple[float, float]:
    """The funnel's impact point in (fractional) cell coordinates: the lattice centre offset by
    ``source.x_cm`` and ``source.y_cm``; the centre the pile's azimuths are counted about.

    Examples
    --------
    >>> impact_centre({"source": {"x_cm": 0.5, "y_cm": 0.0}}, (40, 40), 0.1)
    (24.5, 19.5)
    """
    src = scene["source"]
    return ((shape[0] - 1) / 2 + src["x_cm"] / dx_cm, (shape[1] - 1) / 2 + src["y_cm"] / dx_cm)


def footprint_radius_cm(static_cm: np.ndarray, dx_cm: float, threshold_cm: float = FOOT_THRESHOLD_CM) -> float:
    """Radius of the disc with the footprint's area (cm).

    Examples
    --------
    >>> h = np.zeros((21, 21)); h[5:16, 5:16] = 1.0
    >>> round(footprint_radius_cm(h, 0.1), 3)   # 121 cells of 0.01 cm^2
    0.621
    """
    area = np.count_nonzero(static_cm > threshold_cm) * dx_cm * dx_cm
    return float(np.sqrt(area / np.pi))


def radius_by_azimuth_cm(static_cm: np.ndarray, dx_cm: float, centre_cells: tuple[float, float],
                         bins: int = 36, threshold_cm: float = FOOT_THRESHOLD_CM) -> np.ndarray:
    """The footprint's outermost radius in each of ``bins`` azimuth sectors (cm).

    Azimuth is counted counter-clockwise from the +i axis, seen from above.
    """
    ii, jj = np.nonzero(static_cm > threshold_cm)
    out = np.zeros(bins)
    if ii.size == 0:
        return out
    di = ii - centre_cells[0]
    dj = jj - centre_cells[1]
    r = np.hypot(di, dj) * dx_cm
    sector = ((np.arctan2(dj, di) % (2 * np.pi)) / (2 * np.pi) * bins).astype(int) % bins
    np.maximum.at(out, sector, r)
    return out


def apex_height_cm(static_cm: np.ndarray) -> float:
    """Highest static height on the lattice (cm)."""
    return float(static_cm.max()) if static_cm.size else 0.0
