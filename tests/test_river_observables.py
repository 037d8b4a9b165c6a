"""Revolving-river observables (ca_river.observe.river) on synthetic fields with known answers."""

import json
import math

import numpy as np
import pytest

from ca_river.observe.observables import footprint_radius_cm
from ca_river.observe.river import (RiverTracker, bin_centres_deg, crater_crest, foot_flux_by_azimuth,
                            footprint_radius_by_azimuth, frame_angles_deg, height_by_azimuth,
                            height_step, helicoid_jump, river_azimuth_deg, river_frame, river_motion_deg,
                            river_share, slope_by_azimuth, theta_c_deg, turns_after_onset)

DX = 0.05                      # cm per cell
N = 161                        # 8 cm of lattice
CENTRE = (80.3, 79.6)          # off the cell grid on purpose
BINS = 72
BIN_DEG = 360.0 / BINS


def polar():
    """Distance from the axis (cm) and lab azimuth (degrees, ccw from +i) of every cell."""
    ii, jj = np.indices((N, N), dtype=float)
    di, dj = ii - CENTRE[0], jj - CENTRE[1]
    return np.hypot(di, dj) * DX, np.degrees(np.arctan2(dj, di)) % 360.0


def circ_dist(a, b):
    return abs((a - b + 180.0) % 360.0 - 180.0)


def cone(angle_deg, radius_cm):
    r, _ = polar()
    return np.clip(math.tan(math.radians(angle_deg)) * (radius_cm - r), 0.0, None)


def helicoid(angle_deg, r0, dr, theta_j, direction):
    """A cone whose foot radius is a spiral r0 + dr * (turn fraction), one jump of dr at theta_j.

    For direction +1 (a river revolving counter-clockwise) the radius grows going ccw
    from theta_j and drops by dr going ccw across it; for -1 the mirror image.
    """
    r, th = polar()
    frac = ((direction * (th - theta_j)) % 360.0) / 360.0
    return np.clip(math.tan(math.radians(angle_deg)) * (r0 + dr * frac - r), 0.0, None)


# --------------------------------------------------------------------------- slope


@pytest.mark.parametrize("angle", [36.5, 33.0])
def test_cone_slope_by_azimuth(angle):
    h = cone(angle, 3.5)
    s = slope_by_azimuth(h, DX, CENTRE, 1.0, 3.0, bins=BINS)
    assert s.shape == (BINS,)
    assert np.all(np.abs(s - angle) < 0.5), (s.min(), s.max())


def test_slope_in_a_sector_and_bad_radii():
    # a sector of the cone flattened to 33 deg: only those bins see it
    r, th = polar()
    h = np.where(circ_dist(th, 200.0) < 20.0, np.clip(math.tan(math.radians(33)) * (3.5 - r), 0, None), cone(36.5, 3.5))
    s = slope_by_azimuth(h, DX, CENTRE, 1.0, 3.0, bins=BINS)
    c = bin_centres_deg(BINS)
    assert np.all(np.abs(s[circ_dist(c, 200.0) < 15] - 33.0) < 0.5)
    assert np.all(np.abs(s[circ_dist(c, 200.0) > 25] - 36.5) < 0.5)
    with pytest.raises(ValueError):
        slope_by_azimuth(h, DX, CENTRE, 2.0, 1.0)


# --------------------------------------------------------------------------- helicoid


@pytest.mark.parametrize("theta_j,direction,check_height", [
    (100.0, +1, True), (230.0, -1, True), (212.3, +1, False), (17.0, -1, False)])
def test_helicoid_jump_and_height_step(theta_j, direction, check_height):
    phi0, r0, dr = 36.5, 2.5, 0.5
    h = helicoid(phi0, r0, dr, theta_j, direction)
    radius = footprint_radius_by_azimuth(h, DX, CENTRE, bins=BINS)
    assert np.all(radius > r0 - 0.2) and np.all(radius < r0 + dr + 0.05)
    jump = helicoid_jump(radius)
    assert abs(jump.size_cm - dr) < dr / BINS + DX, jump
    assert circ_dist(jump.azimuth_deg, theta_j) <= BIN_DEG, jump
    assert jump.direction == direction

    if check_height:   # jump on a bin boundary: the bin-centre samples see a clean step
        tan0 = math.tan(math.radians(phi0))
        prof = height_by_azimuth(h, DX, CENTRE, 2.25, bins=BINS)
        assert np.all(np.isfinite(prof))
        step = height_step(prof)
        assert abs(step.size_cm - dr * tan0) < 0.1 * dr * tan0, (step, dr * tan0)
        assert circ_dist(step.azimuth_deg, theta_j) <= BIN_DEG
        assert step.direction == direction


def test_height_by_azimuth_on_a_cone_and_off_the_lattice():
    h = cone(36.5, 3.5)
    prof = height_by_azimuth(h, DX, CENTRE, 2.0, bins=36, per_bin=3)
    assert np.allclose(prof, math.tan(math.radians(36.5)) * 1.5, atol=2e-3)
    assert np.all(np.isnan(height_by_azimuth(h, DX, CENTRE, 10.0, bins=8)))


# --------------------------------------------------------------------------- the river


def planted_river(static, azimuth_deg, r_foot, half_width_deg=5.0, thick=0.05, background=0.001):
    """Mobile layer: a thin even film on the pile and a narrow river down one sector."""
    r, th = polar()
    m = np.where(r < r_foot + 0.3, background, 0.0)
    m = np.where((circ_dist(th, azimuth_deg) < half_width_deg) & (r > 0.5) & (r < r_foot + 0.4), thick, m)
    return m


def test_foot_flux_counts_the_annulus():
    static = cone(36.5, 3.0)
    rf = footprint_radius_cm(static, DX)
    m = planted_river(static, 123.0, rf)
    prof = foot_flux_by_azimuth(m, static, DX, CENTRE, rf, bins=BINS, band_cm=0.4)
    r, _ = polar()
    inside = (r >= rf - 0.8) & (r <= rf + 0.4)
    assert prof.sum() == pytest.approx((m * inside).sum() * DX * DX)
    assert np.array_equal(prof, foot_flux_by_azimuth(m, static, DX, CENTRE, None, bins=BINS, band_cm=0.4))
    az = river_azimuth_deg(prof)
    assert circ_dist(az, 123.0) < 1.0
    assert river_share(prof, az) > 0.6
    assert river_azimuth_deg(foot_flux_by_azimuth(np.zeros_like(m), static, DX, CENTRE, rf)) is None


def test_river_azimuth_wraps_and_share_is_fractional():
    p = np.zeros(BINS)
    p[0] = p[BINS - 1] = 1.0                  # 2.5 and 357.5 degrees
    assert circ_dist(river_azimuth_deg(p), 0.0) < 1e-9
    assert river_share(p, 0.0) == pytest.approx(1.0)
    assert river_share(np.ones(BINS), 77.7) == pytest.approx(60.0 / 360.0)
    assert math.isnan(river_share(np.zeros(BINS), 10.0))
    assert math.isnan(river_share(p, None))


@pytest.mark.parametrize("direction", [+1, -1])
def test_planted_river_revolves_through_tracker(direction):
    omega = 2.0 * math.pi * 0.1              # 0.1 turns/s, the paper's K10
    az0, dt, duration = 300.0, 0.5, 25.0     # 2.5 turns, 18 degrees per sample
    static = cone(36.5, 3.0)
    rf = footprint_radius_cm(static, DX)
    tracker = RiverTracker(window_s=10.0)
    halfway = None
    for n in range(int(duration / dt) + 1):
        t = n * dt
        true_az = (az0 + direction * math.degrees(omega) * t) % 360.0
        if 12.0 <= t < 13.5:                 # the river dries up for a moment
            mobile = np.zeros_like(static)
        else:
            mobile = planted_river(static, true_az, rf)
        prof = foot_flux_by_azimuth(mobile, static, DX, CENTRE, rf, bins=BINS)
        az = river_azimuth_deg(prof)
        if az is None:
            assert 12.0 <= t < 13.5
        else:
            assert circ_dist(az, true_az) < 1.5
            assert river_share(prof, az) > 0.5
        tracker.update(t, az)
        if n == 30:                          # a checkpoint, through JSON
            halfway = RiverTracker.from_state(json.loads(json.dumps(tracker.state())))
        elif halfway is not None:
            halfway.update(t, az)
    assert tracker.direction == direction
    assert abs(tracker.omega_rad_s - direction * omega) < 0.02 * omega, tracker.omega_rad_s
    assert tracker.revolutions == pytest.approx(direction * 2.5, abs=0.01)
    assert abs(tracker.unwrapped_deg - az0) > 720.0            # unwrapped past 360 twice
    assert 0.0 <= tracker.azimuth_deg < 360.0
    assert tracker.n_samples == 51 and tracker.n_flowing == 48
    assert halfway.state() == tracker.state()


def test_tracker_edge_cases():
    tr = RiverTracker(window_s=2.0)
    assert math.isnan(tr.omega_rad_s) and tr.revolutions == 0.0 and tr.azimuth_deg is None
    assert tr.update(0.0, None) is None
    assert tr.update(1.0, 10.0) == 10.0
    assert math.isnan(tr.omega_rad_s) and tr.direction == 0
    assert tr.update(2.0, 350.0) == -10.0                      # unwrapped, not +340
    assert tr.omega_rad_s == pytest.approx(math.radians(-20.0))
    for t in (3.0, 4.0, 5.0):                                  # long dry spell: window empties
        tr.update(t, float("nan"))
    assert math.isnan(tr.omega_rad_s)
    assert tr.revolutions == pytest.approx(-20.0 / 360.0)
    with pytest.raises(ValueError):
        tr.update(4.0, 0.0)
    with pytest.raises(ValueError):
        RiverTracker(window_s=0.0)


@pytest.mark.parametrize("drift_deg, other_deg", [(4.0, 178.0), (-3.0, 183.0), (2.5, 120.0)])
def test_switches_to_a_second_stream_add_no_turns(drift_deg, other_deg):
    # a river drifting drift_deg per 0.5-s sample; every 7th sample the foot's largest flow is a
    # second stream other_deg away. Unwrapped to the nearest branch, each visit there and back can
    # add or remove a whole turn (the ratchet seen on the piles); the river's motion leaves them out
    t = 0.5 * np.arange(400)
    river_az = 30.0 + drift_deg * np.arange(t.size)
    seen = np.where(np.arange(t.size) % 7 == 3, river_az + other_deg, river_az) % 360.0
    tr = RiverTracker(window_s=10.0)
    unwrapped = np.array([tr.update(tk, a) for tk, a in zip(t, seen)])
    expected_turns = drift_deg * (t.size - 1) / 360.0
    assert tr.revolutions == pytest.approx(expected_turns, abs=1e-9)
    assert tr.switches == np.count_nonzero(np.arange(t.size) % 7 == 3)
    assert tr.omega_rad_s == pytest.approx(math.radians(drift_deg / 0.5))
    motion = river_motion_deg(t, unwrapped)
    assert (motion[-1] - motion[0]) / 360.0 == pytest.approx(expected_turns, abs=1e-9)
    read = turns_after_onset(t, np.ones(t.size), unwrapped, ["continuous"] * t.size)
    assert read["signed_turns_after_onset"] == pytest.approx(expected_turns, abs=1e-9)
    assert tr.azimuth_deg == pytest.approx(seen[-1])          # where it is: the stream seen last
    restored = RiverTracker.from_state(json.loads(json.dumps(tr.state())))
    assert restored.state() == tr.state()


# --------------------------------------------------------------------------- frame and crater


def test_river_frame_puts_the_river_at_zero_and_behind_positive():
    c = bin_centres_deg(BINS)
    for direction in (+1, -1):
        river = 133.0
        behind_lab = (river - direction * 90.0) % 360.0         # 90 degrees behind the river
        prof = np.exp(-0.5 * (circ_dist(c, river) / 4.0) ** 2) + 2.0 * np.exp(-0.5 * (circ_dist(c, behind_lab) / 4.0) ** 2)
        f = river_frame(prof, river, direction)
        ang = frame_angles_deg(BINS)
        assert circ_dist(ang[np.argmax(f)], 90.0) <= BIN_DEG
        assert f[0] > 0.8 and f[0] > f[BINS // 2]
    with pytest.raises(ValueError):
        river_frame(np.ones(8), 0.0, 0)


def crater_pile(river_deg, direction, theta_c, a0=0.15, rc=0.8, radius=3.5, h0=1.0):
    """A cone with an apex crater whose rim stands a0 above the centre only over
    theta_c < (angle behind the river) < 360, and is level with the centre elsewhere."""
    r, th = polar()
    behind = (direction * (river_deg - th)) % 360.0
    a = np.where(behind > theta_c, a0, 0.0)
    tan0 = math.tan(math.radians(36.5))
    bowl = h0 + a * (r / rc) ** 2
    flank = h0 + a - tan0 * (r - rc)
    return np.clip(np.where(r < rc, bowl, flank), 0.0, None)


@pytest.mark.parametrize("direction", [+1, -1])
def test_crater_crest_over_a_known_sector(direction):
    river, theta_c, a0 = 100.0, 150.0, 0.15
    h = crater_pile(river, direction, theta_c, a0=a0)
    crest = crater_crest(h, DX, CENTRE, bins=BINS, r_max_cm=1.5)
    assert np.all(crest >= 0)
    frame = river_frame(crest, river, direction)
    ang = frame_angles_deg(BINS)
    assert np.all(np.abs(frame[(ang > theta_c + 10) & (ang < 350)] - a0) < 0.1 * a0)
    assert np.all(frame[(ang > 10) & (ang < theta_c - 10)] < 0.01)
    found = theta_c_deg(frame, a0 / 2.0)
    assert abs(found - theta_c) <= BIN_DEG, found


def test_theta_c_edge_cases():
    assert math.isnan(theta_c_deg(np.zeros(36), 0.1))
    assert theta_c_deg(np.ones(36), 0.1) == 0.0
    # the longest run wins, and a run that wraps past 0 is one run
    v = np.zeros(36)
    v[20:] = 1.0
    v[:2] = 1.0
    v[8:10] = 1.0
    assert theta_c_deg(v, 0.5) == pytest.approx(195.0)


def test_kinematics_profile_plots_are_written(tmp_path):
    from ca_river.observe import river
    from ca_river.experiments.kinematics import plot_profiles

    angles = river.frame_angles_deg(72)
    rows = [{"flux_cm3_s": 0.5, "seed": 1, "boundary": "bcii",
             "_profiles": {"angle_deg": angles.tolist(), "slope_deg": (33 + 3.5 * (angles > 150)).tolist(),
                           "crest_angle_deg": angles.tolist(), "crest_cm": (0.2 * (angles > 150)).tolist()}},
            {"flux_cm3_s": 1.0, "seed": 2, "boundary": "bcii"}]       # a run without a river: no profile
    plot_profiles(rows, tmp_path, 36.5, 33.0)
    for name in ("slope_vs_azimuth.png", "crater.png"):
        assert (tmp_path / name).stat().st_size > 1000
