"""Revolving-river observables: pure numpy functions on lattice arrays, in physical units.

Conventions shared by every function here:

- arrays are indexed ``[i, j]``; a cell is ``dx_cm`` wide, and cell ``(i, j)`` sits at
  ``(i * dx_cm, j * dx_cm)``;
- the pile's centre (its axis) is given in cell coordinates ``(ci, cj)``, floats allowed;
- azimuth is in degrees, counter-clockwise from the ``+i`` axis (the first array index)
  seen from above, in ``[0, 360)``;
- a profile "by azimuth" has ``bins`` entries; entry ``k`` covers
  ``[k, k + 1) * 360 / bins`` and stands for its centre, ``(k + 0.5) * 360 / bins``
  (see :func:`bin_centres_deg`);
- a profile "in the river's frame" (:func:`river_frame`) has entry ``m`` at the angle
  ``m * 360 / bins`` *behind* the river (see :func:`frame_angles_deg`): 0 is the river,
  positive angles are the side it has just covered.

Heights and thicknesses are in cm, volumes in cm^3, times in s, angular velocities in
rad/s (counter-clockwise positive), slopes in degrees.

The kinematic picture these measure (``shared/reference/model-notes.md``): the footprint
radius is a spiral with a single jump of about ``delta_r`` at the river, the surface at a
fixed distance from the axis steps down by about ``delta_r * tan(Phi0)`` across it, and
the crater's crest stands above the centre only over ``theta_c < theta < 360`` behind it.
For a river revolving counter-clockwise the radius and the height both *drop* going
counter-clockwise across the river (from the freshly covered side to the side covered a
turn ago); :func:`helicoid_jump` and :func:`height_step` report that as ``direction=+1``.
"""

from __future__ import annotations

import math
from collections import namedtuple

import numpy as np

from ca_river.observe.observables import FOOT_THRESHOLD_CM, footprint_radius_cm, radius_by_azimuth_cm

__all__ = [
    "Step", "RiverTracker", "bin_centres_deg", "frame_angles_deg", "foot_flux_by_azimuth",
    "river_azimuth_deg", "river_share", "footprint_radius_by_azimuth", "helicoid_jump",
    "height_by_azimuth", "height_step", "slope_by_azimuth", "river_frame", "crater_crest",
    "theta_c_deg", "crest_screw_fit", "SCREW_MIN_POINTS", "SWITCH_DEG", "SWITCH_RAD_S", "is_switch", "river_step_deg", "river_motion_deg",
]

#: A step of the river's azimuth between two flowing samples larger than SWITCH_DEG and
#: faster than SWITCH_RAD_S is a *switch*: the foot's largest flow has moved to another
#: stream, not the river turning. Why: on the piles measured (docs/model.md, "Stream
#: switches", session 12) the river moves at most about 20 degrees per 0.5-s sample, and
#: the steps above 60 degrees (10-15 % of the samples where two streams share the foot)
#: spread up to 180 degrees; unwrapped to the nearest branch, a pair of such switches
#: between two streams half a turn apart adds or removes a whole turn.
SWITCH_DEG = 60.0
#: Faster than any river's turning (the mass balance gives about 1.5 rad/s at r = 1.5 cm);
#: with samples further apart a large step may be the river's own motion, so it is kept. So
#: a stay on another stream longer than about 1.6 s (180 degrees at this rate) reads as the
#: river having moved there, by the nearest way.
SWITCH_RAD_S = 2.0

#: A single step of a profile by azimuth: ``size_cm`` (> 0, the largest difference between
#: adjacent bins), ``azimuth_deg`` (the boundary between the two bins) and ``direction``,
#: the sense of revolution the step implies in the kinematic picture: +1 (counter-clockwise)
#: when the profile drops going counter-clockwise across it, -1 when it rises.
Step = namedtuple("Step", ["size_cm", "azimuth_deg", "direction"])


# --------------------------------------------------------------------------- helpers

def is_switch(step_deg, dt_s):
    """Whether an azimuth step of ``step_deg`` (degrees, nearest branch) over ``dt_s`` seconds
    is a switch to another stream (see :data:`SWITCH_DEG`), element-wise.

    Examples
    --------
    >>> is_switch(np.array([10.0, -170.0, 70.0]), 0.5)
    array([False,  True,  True])
    >>> bool(is_switch(70.0, 1.0))   # 70 degrees in 1 s may be the river turning at 1.2 rad/s
    False
    """
    return np.abs(step_deg) > np.maximum(SWITCH_DEG, math.degrees(SWITCH_RAD_S) * np.asarray(dt_s, float))


def river_step_deg(anchor_deg: float, anchor_s: float, azimuth_deg: float, time_s: float) -> float | None:
    """The river's step from its last sample (``anchor_deg`` at ``anchor_s``) to a flowing
    sample at ``azimuth_deg``, ``time_s`` (degrees, nearest branch), or None where the sample
    is a switch to another stream (:func:`is_switch`): the river is then still at the anchor,
    and the next sample's step is taken from it, so a visit to another stream loses none of
    the river's own motion.

    Examples
    --------
    >>> river_step_deg(350.0, 0.0, 5.0, 0.5), river_step_deg(5.0, 0.0, 180.0, 0.5)
    (15.0, None)
    """
    step = (azimuth_deg - anchor_deg + 180.0) % 360.0 - 180.0
    return None if is_switch(step, time_s - anchor_s) else float(step)


def river_motion_deg(time_s, azimuth_deg) -> np.ndarray:
    """The river's own motion: the azimuth with the samples on another stream left out.

    ``azimuth_deg`` is a time series of azimuths (``river_azimuth_deg``, unwrapped or not, NaN
    where nothing flows); the result starts at its first finite value and adds each step of
    :func:`river_step_deg`; a switch's sample keeps the value before it; NaN where the input is.
    This is how :class:`RiverTracker` counts :attr:`~RiverTracker.revolutions`.

    Examples
    --------
    >>> t = np.arange(6) * 0.5
    >>> az = np.array([0.0, 5.0, 175.0, 10.0, np.nan, 20.0])   # to another stream and back
    >>> river_motion_deg(t, az)
    array([ 0.,  5.,  5., 10., nan, 20.])
    """
    t = np.asarray(time_s, float)
    az = np.asarray(azimuth_deg, float)
    out = np.full(az.shape, np.nan)
    anchor = None
    for k in np.flatnonzero(np.isfinite(az)):
        if anchor is None:
            turned, anchor = az[k], (az[k], t[k])
        else:
            step = river_step_deg(anchor[0], anchor[1], az[k], t[k])
            if step is not None:
                turned, anchor = turned + step, (az[k], t[k])
        out[k] = turned
    return out


def bin_centres_deg(bins: int) -> np.ndarray:
    """Azimuth of the centre of each of ``bins`` equal sectors (degrees).

    Examples
    --------
    >>> bin_centres_deg(4)
    array([ 45., 135., 225., 315.])
    """
    return (np.arange(bins) + 0.5) * (360.0 / bins)


def frame_angles_deg(bins: int) -> np.ndarray:
    """Angle behind the river of each entry of a profile in the river's frame (degrees).

    Examples
    --------
    >>> frame_angles_deg(4)
    array([  0.,  90., 180., 270.])
    """
    return np.arange(bins) * (360.0 / bins)


def _polar(shape, dx_cm: float, centre):
    """Distance from the axis (cm) and azimuth (radians, [0, 2 pi)) of every cell."""
    ii, jj = np.indices(shape, dtype=np.float64)
    di = ii - centre[0]
    dj = jj - centre[1]
    return np.hypot(di, dj) * dx_cm, np.arctan2(dj, di) % (2.0 * np.pi)


def _sector(theta_rad: np.ndarray, bins: int) -> np.ndarray:
    return (theta_rad / (2.0 * np.pi) * bins).astype(np.int64) % bins


def bilinear(field: np.ndarray, pi: np.ndarray, pj: np.ndarray, clip: bool = False) -> np.ndarray:
    """Bilinear interpolation of ``field`` at cell coordinates.

    Outside the lattice: NaN, or with ``clip`` the value at the nearest edge point.

    Examples
    --------
    >>> bilinear(np.array([[0.0, 1.0], [2.0, 3.0]]), np.array([0.5, 9.0]), np.array([0.5, 0.0]), clip=True)
    array([1.5, 2. ])
    """
    field = np.asarray(field, dtype=np.float64)
    ni, nj = field.shape
    pi = np.asarray(pi, dtype=np.float64)
    pj = np.asarray(pj, dtype=np.float64)
    if clip:
        pi, pj = np.clip(pi, 0, ni - 1), np.clip(pj, 0, nj - 1)
    inside = (pi >= 0) & (pi <= ni - 1) & (pj >= 0) & (pj <= nj - 1)
    i0 = np.clip(np.floor(np.where(inside, pi, 0)), 0, max(ni - 2, 0)).astype(np.int64)
    j0 = np.clip(np.floor(np.where(inside, pj, 0)), 0, max(nj - 2, 0)).astype(np.int64)
    i1 = np.minimum(i0 + 1, ni - 1)
    j1 = np.minimum(j0 + 1, nj - 1)
    fi = np.where(inside, pi, 0) - i0
    fj = np.where(inside, pj, 0) - j0
    out = ((1 - fi) * (1 - fj) * field[i0, j0] + fi * (1 - fj) * field[i1, j0]
           + (1 - fi) * fj * field[i0, j1] + fi * fj * field[i1, j1])
    return np.where(inside, out, np.nan)


def _ray_angles(bins: int, per_bin: int) -> np.ndarray:
    """``(bins, per_bin)`` azimuths (radians) spread evenly inside each sector."""
    w = 2.0 * np.pi / bins
    return (np.arange(bins)[:, None] + (np.arange(per_bin)[None, :] + 0.5) / per_bin) * w


def _sample(field, dx_cm, centre, theta_rad, r_cm):
    """Heights at azimuths ``theta_rad`` and distances ``r_cm`` from the axis (broadcast)."""
    r = np.asarray(r_cm, dtype=np.float64) / dx_cm
    return bilinear(field, centre[0] + r * np.cos(theta_rad), centre[1] + r * np.sin(theta_rad))


def _largest_adjacent_step(values) -> Step:
    v = np.asarray(values, dtype=np.float64)
    bins = v.size
    diff = np.roll(v, -1) - v                 # value[k+1] - value[k], going counter-clockwise
    mag = np.where(np.isfinite(diff), np.abs(diff), -np.inf)
    if bins < 2 or not np.isfinite(mag).any():
        return Step(float("nan"), float("nan"), 0)
    k = int(np.argmax(mag))
    az = ((k + 1) * 360.0 / bins) % 360.0
    return Step(float(mag[k]), float(az), 1 if diff[k] < 0 else (-1 if diff[k] > 0 else 0))


def _row_nanmean(a: np.ndarray) -> np.ndarray:
    """Mean of each row over its finite entries; NaN for a row with none (no warning)."""
    ok = np.isfinite(a)
    n = ok.sum(axis=1)
    total = np.where(ok, a, 0.0).sum(axis=1)
    return np.where(n > 0, total / np.maximum(n, 1), np.nan)


def _circ_dist_deg(a, b):
    return np.abs((np.asarray(a, dtype=np.float64) - b + 180.0) % 360.0 - 180.0)


# --------------------------------------------------------------------------- the river

def foot_flux_by_azimuth(mobile_cm: np.ndarray, static_cm: np.ndarray, dx_cm: float, centre,
                         foot_radius_cm: float | None = None, bins: int = 72,
                         band_cm: float | None = None) -> np.ndarray:
    """Mobile (flowing) volume near the pile's foot in each azimuth sector (cm^3).

    Counts the mobile thickness times the cell area of every cell whose centre lies in
    the annulus ``foot_radius - 2 * band <= r <= foot_radius + band`` (the lower flank
    plus the run-out on the floor), sector by sector.

    Parameters
    ----------
    mobile_cm : (ni, nj) array
        Mobile layer thickness (cm).
    static_cm : (ni, nj) array
        Static height (cm); used only to find the foot radius when it is not given.
    dx_cm : float
        Cell size (cm).
    centre : (float, float)
        The pile's axis in cell coordinates.
    foot_radius_cm : float, optional
        Foot radius (cm); default :func:`ca_river.observe.observables.footprint_radius_cm`.
    bins : int
        Number of azimuth sectors.
    band_cm : float, optional
        Width scale of the annulus (cm); default ``max(0.5, 3 * dx_cm)``, about the
        run-out ``delta_r``.

    Returns
    -------
    (bins,) array
        Mobile volume per sector (cm^3).

    Examples
    --------
    >>> m = np.zeros((41, 41)); m[35, 20] = 0.1          # 1.5 cm along +i from the centre
    >>> p = foot_flux_by_azimuth(m, m, 0.1, (20, 20), foot_radius_cm=1.5, bins=4, band_cm=0.3)
    >>> p.round(6).tolist()
    [0.001, 0.0, 0.0, 0.0]
    """
    mobile = np.asarray(mobile_cm, dtype=np.float64)
    if foot_radius_cm is None:
        foot_radius_cm = footprint_radius_cm(np.asarray(static_cm), dx_cm)
    if band_cm is None:
        band_cm = max(0.5, 3.0 * dx_cm)
    r, theta = _polar(mobile.shape, dx_cm, centre)
    mask = (r >= foot_radius_cm - 2.0 * band_cm) & (r <= foot_radius_cm + band_cm) & (mobile > 0)
    return np.bincount(_sector(theta[mask], bins), weights=mobile[mask] * dx_cm * dx_cm,
                       minlength=bins).astype(np.float64)


def river_azimuth_deg(profile, half_width_deg: float = 30.0) -> float | None:
    """Azimuth of the river from a foot-flux profile (degrees), or None when nothing flows.

    The weighted circular mean of the bin centres within ``half_width_deg`` of the
    busiest bin, weighted by their flux.

    Examples
    --------
    >>> p = np.zeros(36); p[9] = 2.0; p[10] = 2.0       # bins centred on 95 and 105 degrees
    >>> round(river_azimuth_deg(p), 6)
    100.0
    >>> river_azimuth_deg(np.zeros(36)) is None
    True
    """
    p = np.nan_to_num(np.asarray(profile, dtype=np.float64), nan=0.0)
    p = np.clip(p, 0.0, None)
    if p.size == 0 or p.max() <= 0:
        return None
    c = bin_centres_deg(p.size)
    near = _circ_dist_deg(c, c[int(np.argmax(p))]) <= half_width_deg + 1e-9
    w = p * near
    rad = np.radians(c)
    return float(math.degrees(math.atan2((w * np.sin(rad)).sum(), (w * np.cos(rad)).sum())) % 360.0)


def river_share(profile, azimuth_deg: float | None, half_width_deg: float = 30.0) -> float:
    """Share of the foot flux within ``half_width_deg`` of ``azimuth_deg`` (0..1).

    Each bin counts with the fraction of its width inside the window, so an even
    profile gives ``2 * half_width_deg / 360``. NaN when nothing flows or the azimuth
    is None.

    Examples
    --------
    >>> round(river_share(np.ones(72), 123.0), 6)
    0.166667
    >>> p = np.zeros(36); p[9] = 3.0; p[27] = 1.0
    >>> river_share(p, 95.0)
    0.75
    """
    p = np.clip(np.nan_to_num(np.asarray(profile, dtype=np.float64), nan=0.0), 0.0, None)
    total = p.sum()
    if azimuth_deg is None or not np.isfinite(azimuth_deg) or total <= 0:
        return float("nan")
    w = 360.0 / p.size
    d = _circ_dist_deg(bin_centres_deg(p.size), azimuth_deg)
    overlap = np.clip((half_width_deg + w / 2.0 - d) / w, 0.0, 1.0)
    if 2.0 * half_width_deg < w:      # a window narrower than a bin
        overlap = np.clip((np.minimum(d + w / 2.0, half_width_deg)
                           - np.maximum(d - w / 2.0, -half_width_deg)) / w, 0.0, 1.0)
    return float((p * overlap).sum() / total)


class RiverTracker:
    """Follows the river's azimuth over time: unwrapped angle, angular velocity, turns.

    Feed it samples ``(time_s, azimuth_deg)`` in order with :meth:`update`, with
    ``azimuth_deg=None`` (or NaN) when nothing flows. Each azimuth is unwrapped to within
    +-180 degrees of the previous one, so the unwrapped azimuth keeps counting past 360:
    it says where the river is. How far the river has turned (:attr:`turned_deg`,
    :attr:`revolutions`) and :attr:`omega_rad_s` leave out the switches to another stream
    (:func:`is_switch`, counted in :attr:`switches`): :attr:`omega_rad_s` is the
    least-squares slope of the turned angle against time over the samples of the last
    ``window_s`` seconds (counter-clockwise positive).

    Parameters
    ----------
    window_s : float
        Length of the trailing fit window (s).

    Examples
    --------
    >>> tr = RiverTracker(window_s=10.0)
    >>> for t in range(11):
    ...     _ = tr.update(t, (350.0 + 20.0 * t) % 360.0)
    >>> tr.unwrapped_deg, round(tr.revolutions, 4), round(tr.omega_rad_s, 6)
    (550.0, 0.5556, 0.349066)
    >>> _ = tr.update(11, 0.0); _ = tr.update(12, 210.0)   # to another stream, and back 20 degrees on
    >>> tr.switches, round(tr.revolutions, 4), tr.unwrapped_deg % 360.0
    (1, 0.6111, 210.0)
    >>> RiverTracker.from_state(tr.state()).state() == tr.state()
    True
    """

    def __init__(self, window_s: float = 10.0):
        if not window_s > 0:
            raise ValueError(f"window_s must be positive, got {window_s!r}.")
        self.window_s = float(window_s)
        self._times: list[float] = []
        self._unwrapped: list[float] = []
        self.last_time_s: float | None = None
        self.first_deg: float | None = None
        self.unwrapped_deg: float | None = None
        self.turned_deg: float | None = None   # how far the river has turned (river_motion_deg)
        self.river_at: tuple[float, float] | None = None   # the river's last azimuth and time
        self.switches = 0   # samples on another stream, left out of the turns
        self.n_samples = 0
        self.n_flowing = 0

    def update(self, time_s: float, azimuth_deg: float | None) -> float | None:
        """Add one sample; return its unwrapped azimuth (degrees), or None when no flow."""
        time_s = float(time_s)
        if self.last_time_s is not None and time_s < self.last_time_s:
            raise ValueError(f"samples must come in time order: {time_s} s after {self.last_time_s} s.")
        self.last_time_s = time_s
        self.n_samples += 1
        u = None
        if azimuth_deg is not None and np.isfinite(azimuth_deg):
            a = float(azimuth_deg) % 360.0
            on_river = True
            if self.unwrapped_deg is None:
                u = a
                self.first_deg = self.turned_deg = a
            else:
                u = self.unwrapped_deg + ((a - self.unwrapped_deg + 180.0) % 360.0 - 180.0)
                step = river_step_deg(*self.river_at, a, time_s)
                on_river = step is not None
                if on_river:
                    self.turned_deg += step
                else:
                    self.switches += 1
            if on_river:
                self.river_at = (a, time_s)
            self.unwrapped_deg = u
            self.n_flowing += 1
            if on_river:   # omega's fit takes the river's own samples only
                self._times.append(time_s)
                self._unwrapped.append(self.turned_deg)
        start = time_s - self.window_s
        k = 0
        while k < len(self._times) and self._times[k] < start:
            k += 1
        if k:
            del self._times[:k], self._unwrapped[:k]
        return u

    @property
    def azimuth_deg(self) -> float | None:
        """The latest azimuth in [0, 360) (degrees), None before any flow."""
        return None if self.unwrapped_deg is None else self.unwrapped_deg % 360.0

    @property
    def omega_rad_s(self) -> float:
        """Angular velocity over the trailing window (rad/s, ccw positive); NaN with < 2 samples."""
        if len(self._times) < 2:
            return float("nan")
        t = np.asarray(self._times)
        u = np.asarray(self._unwrapped)
        tc = t - t.mean()
        var = (tc * tc).sum()
        if var <= 0:
            return float("nan")
        return float(math.radians((tc * (u - u.mean())).sum() / var))

    @property
    def direction(self) -> int:
        """Sense of revolution over the window: +1 ccw, -1 cw, 0 unknown."""
        w = self.omega_rad_s
        return 0 if not np.isfinite(w) or w == 0 else (1 if w > 0 else -1)

    @property
    def revolutions(self) -> float:
        """Signed turns since the first flowing sample (ccw positive), switches left out."""
        if self.unwrapped_deg is None:
            return 0.0
        return (self.turned_deg - self.first_deg) / 360.0

    def state(self) -> dict:
        """The running state as a plain, JSON-serialisable dict (for a checkpoint)."""
        return {
            "window_s": self.window_s,
            "last_time_s": self.last_time_s,
            "first_deg": self.first_deg,
            "unwrapped_deg": self.unwrapped_deg,
            "turned_deg": self.turned_deg,
            "river_at": None if self.river_at is None else list(self.river_at),
            "switches": self.switches,
            "n_samples": self.n_samples,
            "n_flowing": self.n_flowing,
            "window": [[t, u] for t, u in zip(self._times, self._unwrapped)],
        }

    @classmethod
    def from_state(cls, state: dict) -> "RiverTracker":
        """A tracker that carries on from :meth:`state`'s dict."""
        tr = cls(window_s=state["window_s"])
        tr.last_time_s = None if state["last_time_s"] is None else float(state["last_time_s"])
        tr.first_deg = None if state["first_deg"] is None else float(state["first_deg"])
        tr.unwrapped_deg = None if state["unwrapped_deg"] is None else float(state["unwrapped_deg"])
        # a checkpoint written before the switches were left out: the turned angle starts as the unwrapped one
        turned = state.get("turned_deg", tr.unwrapped_deg)
        tr.turned_deg = None if turned is None else float(turned)
        at = state.get("river_at")
        if at is None and tr.unwrapped_deg is not None:
            at = (tr.unwrapped_deg % 360.0, tr.last_time_s)
        tr.river_at = None if at is None else (float(at[0]), float(at[1]))
        tr.switches = int(state.get("switches", 0))
        tr.n_samples = int(state["n_samples"])
        tr.n_flowing = int(state["n_flowing"])
        tr._times = [float(t) for t, _ in state["window"]]
        tr._unwrapped = [float(u) for _, u in state["window"]]
        return tr

    def __repr__(self) -> str:
        return (f"RiverTracker(window_s={self.window_s}, unwrapped_deg={self.unwrapped_deg}, "
                f"omega_rad_s={self.omega_rad_s:.4g}, revolutions={self.revolutions:.3f}, switches={self.switches})")


# --------------------------------------------------------------------------- the helicoid

def turns_after_onset(time_s, radius_cm, azimuth_deg, regime) -> dict:
    """The river as a user reads it, from a pile's time series: when and where it settled,
    and how far it turned one way since.

    The onset is the first ``continuous`` sample of ``regime`` (the start of the first
    continuous stretch); the turns after it are the unwrapped azimuth's change from the
    first to the last flowing sample from the onset on, in turns, and ``direction`` their
    sense (+1 counter-clockwise, -1 clockwise, 0 none). Before any continuous sample the
    onset is NaN and there are no turns. The switches to another stream are left out
    (:func:`river_motion_deg`). (``ca-river experiment kinematics`` and ``summary.json``
    both read the river this way.)

    Examples
    --------
    >>> t = 2.0 * np.arange(6)
    >>> az = [np.nan, 10.0, 130.0, 250.0, 370.0, 490.0]
    >>> labels = ["none", "unstable", "continuous", "continuous", "continuous", "intermittent"]
    >>> d = turns_after_onset(t, t / 4, az, labels)
    >>> d["onset_time_s"], d["onset_radius_cm"], d["turns_after_onset"], d["direction"]
    (4.0, 1.0, 1.0, 1)
    """
    t = np.asarray(time_s, float)
    r = np.asarray(radius_cm, float)
    az = np.asarray(azimuth_deg, float)
    continuous = np.asarray(regime) == "continuous"
    if not continuous.any():
        return {"onset_index": None, "onset_time_s": math.nan, "onset_radius_cm": math.nan,
                "turns_after_onset": 0.0, "direction": 0, "signed_turns_after_onset": 0.0}
    onset = int(np.argmax(continuous))
    after = river_motion_deg(t[onset:], az[onset:])
    after = after[np.isfinite(after)]
    turned = float(after[-1] - after[0]) / 360.0 if after.size > 1 else 0.0
    return {"onset_index": onset, "onset_time_s": float(t[onset]), "onset_radius_cm": float(r[onset]),
            "turns_after_onset": abs(turned), "direction": int(np.sign(turned)),
            "signed_turns_after_onset": turned}


def footprint_radius_by_azimuth(static_cm: np.ndarray, dx_cm: float, centre, bins: int = 72,
                                threshold_cm: float = FOOT_THRESHOLD_CM) -> np.ndarray:
    """Outermost footprint radius in each azimuth sector (cm).

    The footprint is the cells with static height above ``threshold_cm``; the radius is
    that of the farthest cell centre in the sector (0 for an empty sector). A helicoidal
    pile gives a spiral with one jump (:func:`helicoid_jump`).

    Examples
    --------
    >>> h = np.zeros((41, 41)); h[10:31, 20] = 1.0; h[20, 10:31] = 1.0   # a cross, arms of 1 cm
    >>> footprint_radius_by_azimuth(h, 0.1, (20, 20), bins=8).round(3).tolist()
    [1.0, 0.0, 1.0, 0.0, 1.0, 0.0, 1.0, 0.0]
    """
    return radius_by_azimuth_cm(np.asarray(static_cm), dx_cm, centre, bins=bins, threshold_cm=threshold_cm)


def helicoid_jump(radius_by_azimuth) -> Step:
    """The largest jump of a radius profile between adjacent bins: the spiral's step.

    Returns
    -------
    Step
        ``size_cm`` (about ``delta_r`` for a helicoidal pile, less one bin's share of the
        spiral's growth), ``azimuth_deg`` (the boundary between the two bins, degrees) and
        ``direction`` (+1: the radius drops going counter-clockwise, as for a river
        revolving counter-clockwise; -1 the other way).

    Examples
    --------
    >>> r = 3.0 + 0.4 * ((bin_centres_deg(8) - 90.0) % 360.0) / 360.0
    >>> s = helicoid_jump(r)
    >>> round(s.size_cm, 3), s.azimuth_deg, s.direction
    (0.35, 90.0, 1)
    """
    return _largest_adjacent_step(radius_by_azimuth)


def height_by_azimuth(static_cm: np.ndarray, dx_cm: float, centre, radius_cm: float, bins: int = 72,
                      per_bin: int = 1) -> np.ndarray:
    """Surface height on a circle of ``radius_cm`` around the axis, per azimuth bin (cm).

    Bilinear interpolation of the static height at ``per_bin`` points evenly spread in
    each sector (just its centre by default), averaged; NaN off the lattice.

    Examples
    --------
    >>> ii, jj = np.indices((41, 41))
    >>> cone = np.clip(2.0 - 0.1 * np.hypot(ii - 20, jj - 20), 0, None)   # dx = 0.1 cm, slope 1
    >>> height_by_azimuth(cone, 0.1, (20, 20), 1.0, bins=4).round(3).tolist()
    [1.0, 1.0, 1.0, 1.0]
    """
    h = _sample(static_cm, dx_cm, centre, _ray_angles(bins, per_bin), radius_cm)
    return _row_nanmean(h)


def height_step(height_by_azimuth_cm) -> Step:
    """The largest height difference between adjacent bins of a height profile (cm).

    For a helicoid it is about ``delta_r * tan(Phi0)``, at the river; ``direction`` is +1
    when the height drops going counter-clockwise (a river revolving counter-clockwise).

    Examples
    --------
    >>> s = height_step(np.array([1.0, 1.1, 1.2, 0.8, 0.9]))
    >>> round(s.size_cm, 3), s.azimuth_deg, s.direction
    (0.4, 216.0, 1)
    """
    return _largest_adjacent_step(height_by_azimuth_cm)


def slope_by_azimuth(static_cm: np.ndarray, dx_cm: float, centre, r_inner_cm: float, r_outer_cm: float,
                     bins: int = 72, per_bin: int = 5) -> np.ndarray:
    """Mean radial slope between two radii in each azimuth bin (degrees, > 0 going down outwards).

    Along ``per_bin`` rays in each sector the mean tangent is
    ``(h(r_inner) - h(r_outer)) / (r_outer - r_inner)`` (bilinear heights); the sector's
    tangents are averaged and turned into an angle.

    Examples
    --------
    >>> ii, jj = np.indices((61, 61))
    >>> t = np.tan(np.radians(36.5))
    >>> cone = np.clip(t * (2.5 - 0.1 * np.hypot(ii - 30, jj - 30)), 0, None)
    >>> slope_by_azimuth(cone, 0.1, (30, 30), 0.5, 2.0, bins=4).round(1).tolist()
    [36.5, 36.5, 36.5, 36.5]
    """
    if not r_outer_cm > r_inner_cm:
        raise ValueError(f"r_outer_cm ({r_outer_cm}) must exceed r_inner_cm ({r_inner_cm}).")
    theta = _ray_angles(bins, per_bin)
    h_in = _sample(static_cm, dx_cm, centre, theta, r_inner_cm)
    h_out = _sample(static_cm, dx_cm, centre, theta, r_outer_cm)
    return np.degrees(np.arctan(_row_nanmean((h_in - h_out) / (r_outer_cm - r_inner_cm))))


def river_frame(values_by_azimuth, river_azimuth_deg: float, direction: int) -> np.ndarray:
    """A profile by azimuth turned into the river's frame.

    Entry ``m`` of the result is the profile (linearly interpolated between bin centres,
    periodically) at ``m * 360 / bins`` degrees *behind* the river: for a river revolving
    counter-clockwise (``direction=+1``) behind means smaller lab azimuth, for one revolving
    clockwise (``-1``) larger. Entry 0 is the river itself.

    Examples
    --------
    >>> p = np.arange(8.0)                        # bin centres 22.5, 67.5, ... degrees
    >>> river_frame(p, 157.5, +1).tolist()
    [3.0, 2.0, 1.0, 0.0, 7.0, 6.0, 5.0, 4.0]
    >>> river_frame(p, 157.5, -1).tolist()
    [3.0, 4.0, 5.0, 6.0, 7.0, 0.0, 1.0, 2.0]
    """
    v = np.asarray(values_by_azimuth, dtype=np.float64)
    if direction == 0 or not np.isfinite(direction):
        raise ValueError("direction must be +1 (counter-clockwise) or -1 (clockwise).")
    s = 1.0 if direction > 0 else -1.0
    bins = v.size
    lab = (river_azimuth_deg - s * frame_angles_deg(bins)) % 360.0
    return np.interp(lab, bin_centres_deg(bins), v, period=360.0)


# --------------------------------------------------------------------------- the crater

def crater_crest(static_cm: np.ndarray, dx_cm: float, centre, bins: int = 72, r_max_cm: float | None = None,
                 per_bin: int = 3) -> np.ndarray:
    """Height of the crater's crest above the centre, per azimuth bin (cm, >= 0).

    Along ``per_bin`` rays in each sector, the highest (bilinear) height between the axis
    and ``r_max_cm`` (sampled every half cell) minus the height at the centre, clipped at
    0; the rays of a sector are averaged. Where the crater opens (its outlet) the crest is
    0.

    Parameters
    ----------
    r_max_cm : float, optional
        How far out to look for the crest (cm); default a third of the footprint radius.

    Examples
    --------
    >>> ii, jj = np.indices((41, 41))
    >>> r = 0.1 * np.hypot(ii - 20, jj - 20)
    >>> h = np.where(r < 0.5, 1.0 + 0.4 * r, 1.2 - 0.5 * (r - 0.5))   # a rim 0.2 cm up at 0.5 cm
    >>> crater_crest(h, 0.1, (20, 20), bins=4, r_max_cm=1.0).round(1).tolist()
    [0.2, 0.2, 0.2, 0.2]
    """
    static_cm = np.asarray(static_cm, dtype=np.float64)
    if r_max_cm is None:
        r_max_cm = footprint_radius_cm(static_cm, dx_cm) / 3.0
    theta = _ray_angles(bins, per_bin)[:, :, None]
    r = np.arange(0.0, r_max_cm + 1e-9, dx_cm / 2.0)[None, None, :]
    h = _sample(static_cm, dx_cm, centre, theta, r)
    h0 = float(bilinear(static_cm, np.array(centre[0]), np.array(centre[1])))
    top = np.where(np.isfinite(h), h, -np.inf).max(axis=2)
    crest = np.where(np.isfinite(top), np.clip(top - h0, 0.0, None), np.nan)
    return _row_nanmean(crest)


def theta_c_deg(crest_by_azimuth_in_river_frame, threshold_cm: float) -> float:
    """Angle behind the river where the crater's crest begins (degrees).

    Takes a crest profile in the river's frame (:func:`river_frame` of
    :func:`crater_crest`) and finds the longest run (periodic) of entries above
    ``threshold_cm``; returns the angle where it starts, interpolated linearly between the
    last entry below and the first above. The kinematic picture expects the crest over
    ``theta_c < theta < 360``. NaN when no entry is above the threshold, 0 when all are.

    Examples
    --------
    >>> c = np.where(frame_angles_deg(36) >= 150.0, 0.3, 0.0)   # crest from 150 degrees on
    >>> theta_c_deg(c, 0.15)
    145.0
    """
    v = np.asarray(crest_by_azimuth_in_river_frame, dtype=np.float64)
    bins = v.size
    above = np.where(np.isfinite(v), v > threshold_cm, False)
    if not above.any():
        return float("nan")
    if above.all():
        return 0.0
    best_start, best_len = -1, -1
    for m in range(bins):
        if above[m] and not above[m - 1]:
            n = 0
            while above[(m + n) % bins]:
                n += 1
            if n > best_len:
                best_start, best_len = m, n
    m = best_start
    lo, hi = v[m - 1], v[m]
    frac = (threshold_cm - lo) / (hi - lo) if np.isfinite(lo) and hi > lo else 1.0
    frac = min(max(frac, 0.0), 1.0)
    return float(((m - 1 + frac) * 360.0 / bins) % 360.0)


#: The fewest entries of the crest's sector (theta_c, 360) a screw fit is made over (30 degrees of
#: a 72-bin profile): fewer give a slope from a couple of bins, which says nothing about a screw.
SCREW_MIN_POINTS = 6


def crest_screw_fit(angle_deg, crest_cm, theta_c_deg: float, min_points: int = SCREW_MIN_POINTS) -> dict:
    """Least-squares line of the crest's height above the centre against the angle behind the river
    (radians) over the sector ``theta_c_deg < theta < 360``: the screw's azimuthal slope.

    The entries within one entry's width (360 / len(angle_deg) degrees) past ``theta_c_deg`` are
    left out of the line: a profile by azimuth averages each bin and :func:`river_frame`
    interpolates between bins, so the crest's rise at theta_c is smeared over that width, and the
    entry on it is part rise, part crest (on a planted 5-deg profile it pulled the slope 10 % off).
    They count in ``share_above_centre`` and ``mean_cm``, which are over the whole sector.

    The kinematic picture (the paper's model section) has the crest frozen in the lab frame while
    the pile's top rises at h' and the river turns at omega, so over the sector
    ``d(delta h)/d(theta) = -h'/omega`` (theta in radians, growing behind the river).

    Parameters
    ----------
    angle_deg, crest_cm : array_like
        A crest profile in the river's frame (:func:`frame_angles_deg`, :func:`crater_crest` through
        :func:`river_frame`).
    theta_c_deg : float
        Where the crest begins (:func:`theta_c_deg`); NaN: no crest, no sector.
    min_points : int
        The fewest finite entries in the sector a line is fitted through.

    Returns
    -------
    dict
        ``slope_cm_rad`` (cm per radian), its standard error ``slope_err_cm_rad``,
        ``intercept_cm`` (the line at theta = 0), ``r2`` (its coefficient of determination; NaN for
        a flat sector), ``points`` (entries the line went through), ``share_above_centre`` (share
        of the sector's entries with the crest above the centre, > 0) and ``mean_cm`` (their mean
        height); ``reason`` says why a slope is NaN (no sector, too few entries), else ``""``.

    Examples
    --------
    A planted screw, 0.3 cm at 150 degrees falling 0.02 cm per radian to 360, none before:

    >>> ang = frame_angles_deg(72)
    >>> crest = np.where(ang > 150, 0.3 - 0.02 * np.radians(ang - 150), 0.0)
    >>> fit = crest_screw_fit(ang, crest, 150.0)
    >>> round(fit["slope_cm_rad"], 6), round(fit["r2"], 6), fit["points"], fit["share_above_centre"]
    (-0.02, 1.0, 41, 1.0)
    >>> crest_screw_fit(ang, crest, float("nan"))["reason"]
    'no crest (theta_c undefined): no sector to fit'
    >>> crest_screw_fit(ang, crest, 330.0)["reason"]
    'only 5 entries of the crest profile in 335 <= theta < 360 deg (a line needs 6)'
    """
    ang = np.asarray(angle_deg, dtype=np.float64)
    v = np.asarray(crest_cm, dtype=np.float64)
    nan = float("nan")
    out = {"slope_cm_rad": nan, "slope_err_cm_rad": nan, "intercept_cm": nan, "r2": nan, "points": 0,
           "share_above_centre": nan, "mean_cm": nan, "reason": ""}
    if not np.isfinite(theta_c_deg):
        out["reason"] = "no crest (theta_c undefined): no sector to fit"
        return out
    sector = (ang > theta_c_deg) & (ang < 360.0) & np.isfinite(v)
    if sector.any():
        out["share_above_centre"] = float(np.mean(v[sector] > 0.0))
        out["mean_cm"] = float(np.mean(v[sector]))
    sel = sector & (ang >= theta_c_deg + 360.0 / max(ang.size, 1))
    x, y = np.radians(ang[sel]), v[sel]
    out["points"] = int(sel.sum())
    if out["points"] < max(3, min_points):
        out["reason"] = (f"only {out['points']} entries of the crest profile in "
                         f"{theta_c_deg + 360.0 / max(ang.size, 1):.3g} <= theta < 360 deg (a line needs "
                         f"{max(3, min_points)})")
        return out
    slope, intercept = np.polyfit(x, y, 1)
    residual = y - (slope * x + intercept)
    sxx = float(np.sum((x - x.mean()) ** 2))
    out.update(slope_cm_rad=float(slope), intercept_cm=float(intercept),
               slope_err_cm_rad=float(np.sqrt(np.sum(residual ** 2) / (len(x) - 2) / sxx)),
               r2=float(1.0 - np.sum(residual ** 2) / np.sum((y - y.mean()) ** 2)) if np.ptp(y) > 0 else nan)
    return out
