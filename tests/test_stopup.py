"""Stop-up fronts detected on synthetic lattice fields whose answer is known."""

import numpy as np
import pytest

from ca_river.observe import regimes
from ca_river.observe.stopup import front_radius_cm, front_speed_cm_s

DX = 0.1
N = 101
C = ((N - 1) / 2, (N - 1) / 2)
R = 4.5
II, JJ = np.indices((N, N))
RAD = DX * np.hypot(II - C[0], JJ - C[1])
AZ = np.degrees(np.arctan2(JJ - C[1], II - C[0])) % 360
CONE = np.clip((R - RAD) * np.tan(np.radians(36.5)), 0, None)


def _river(azimuth_deg, r_low_cm, thickness=0.02, half_width_cm=0.15, rng=None):
    """A river from the crater down to ``r_low_cm`` along ``azimuth_deg``, plus thin speckle elsewhere."""
    a = np.radians(azimuth_deg)
    across = np.abs(-(II - C[0]) * DX * np.sin(a) + (JJ - C[1]) * DX * np.cos(a))
    along = (II - C[0]) * DX * np.cos(a) + (JJ - C[1]) * DX * np.sin(a)
    m = np.where((across <= half_width_cm) & (along > 0.3) & (RAD <= r_low_cm), thickness, 0.0)
    if rng is not None:
        m = m * rng.uniform(0.7, 1.3, m.shape)
        m += np.where((rng.random(m.shape) < 0.05) & (RAD < R), 0.001, 0.0)   # thin grains here and there
    return m


def _series(r_low, azimuths, rng):
    fr, fa = [], []
    for r_low_cm, az in zip(r_low, azimuths):
        r, a = front_radius_cm(_river(az, r_low_cm, rng=rng), CONE, DX, C, foot_radius_cm=R)
        fr.append(r)
        fa.append(a)
    return np.array(fr), np.array(fa)


def test_a_planted_front_climbing_at_a_known_rate_is_detected():
    rng = np.random.default_rng(1)
    t = np.arange(0.0, 4.0, 0.2)
    speed = 1.5                                             # cm/s uphill, from 1.2 s to 2.8 s
    r_low = np.clip(R - speed * np.clip(t - 1.2, 0, 1.6), 0, None)
    fr, fa = _series(r_low, np.full(t.size, 60.0), rng)
    assert fr[0] == pytest.approx(R, abs=2 * DX)            # the steady river reaches the foot
    assert np.nanmedian(np.abs(fa - 60.0)) < 5.0            # in its own sector
    v = front_speed_cm_s(t, fr, fa, dx_cm=DX, foot_radius=np.full(t.size, R))
    # detected once it has climbed a quarter of the flank (and two intervals), until it stops
    climbing = (t >= 1.2 + 0.25 * R / speed - 1e-9) & (t <= 2.8 + 1e-9)
    assert climbing.sum() >= 4
    assert (v[climbing] > 0).all()
    assert np.median(v[climbing]) == pytest.approx(speed, rel=0.15)
    assert (v[t <= 1.2 + 1e-9] == 0).all() and (v[t > 3.0] == 0).all()


@pytest.mark.parametrize("turning_deg_per_sample", [0.0, 8.0])
def test_a_steady_river_has_no_front(turning_deg_per_sample):
    rng = np.random.default_rng(2)
    t = np.arange(0.0, 10.0, 0.2)
    r_low = R + rng.normal(0, 0.05, t.size)                 # the foot, with jitter, growing slowly
    fr, fa = _series(r_low + 0.01 * t, 60.0 + turning_deg_per_sample * np.arange(t.size), rng)
    v = front_speed_cm_s(t, fr, fa, dx_cm=DX, foot_radius=np.full(t.size, R))
    assert (v == 0).all()


def test_a_short_climb_is_not_a_front():
    """Less than a quarter of the flank: the foot of a river jittering, not a front from the foot to the top."""
    t = np.arange(0.0, 2.0, 0.2)
    r = np.r_[np.full(4, R), R - 0.3 * np.arange(1, 4), np.full(3, R - 0.9)]
    assert (front_speed_cm_s(t, r, np.zeros(t.size), dx_cm=DX, foot_radius=np.full(t.size, R)) == 0).all()
    assert (front_speed_cm_s(t, r, np.zeros(t.size), dx_cm=DX, foot_radius=np.full(t.size, R),
                             min_climb_frac=0.15) > 0).any()


def test_a_river_cut_off_from_its_feed_is_not_a_front():
    """Its lower part freezes while its tail is already gone: the flow is no longer fed."""
    m = _river(60.0, 2.5)
    m[RAD < 1.8] = 0.0
    r, _ = front_radius_cm(m, CONE, DX, C, foot_radius_cm=R)
    assert np.isnan(r)


def test_the_front_makes_a_steady_history_intermittent():
    t = np.arange(0.0, 60.0, 0.2)
    flux = np.full(t.size, 0.02)
    az = 5.0 * t
    share = np.full(t.size, 0.8)
    fronts = np.where((t > 30) & (t < 31.5), 1.5, 0.0)
    without = regimes.classify(t, flux, az, share)
    with_fronts = regimes.classify(t, flux, az, share, stopup_cm_s=fronts)
    assert set(without[60:]) == {"continuous"}
    inter = [lab == "intermittent" for lab in with_fronts]
    window = 10.0
    assert all(inter[k] for k in range(t.size) if 30.2 < t[k] <= 31.4 + window)
    assert not any(inter[k] for k in range(60, t.size) if t[k] < 30 or t[k] > 31.6 + window)
