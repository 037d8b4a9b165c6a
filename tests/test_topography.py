"""Intermittent-topography observables on synthetic height fields with known answers."""

import math

import numpy as np
import pytest

from ca_river.observe import topography as topo

DX = 0.1
N = 201
C = ((N - 1) / 2, (N - 1) / 2)
II, JJ = np.indices((N, N))
RAD = DX * np.hypot(II - C[0], JJ - C[1])
TH = np.arctan2(JJ - C[1], II - C[0])
T0, T1 = math.tan(math.radians(36.5)), math.tan(math.radians(33.0))


def _ringed_pile(R=8.5, ring=3.0, valley=37.1, crest=36.1, lobes=10):
    """A smooth cone inside ``R - ring``; outside, the slope swings between crest and valley with azimuth."""
    r_in = R - ring
    mean, half = (valley + crest) / 2, (valley - crest) / 2
    t = np.tan(np.radians(mean + half * np.cos(lobes * TH)))
    # the outer ring starts at the height of the inner cone's edge, so the pile's foot undulates
    h_in = T0 * (R - r_in) + T0 * (r_in - RAD)
    return np.clip(np.where(RAD < r_in, h_in, T0 * (R - r_in) - t * (RAD - r_in)), 0, None)


def test_ring_width_and_valley_crest_slopes_are_recovered():
    h = _ringed_pile()
    out = topo.measure(h, DX, C)
    assert out["ring_width_cm"] == pytest.approx(3.0, abs=0.35)
    assert out["valley_slope_deg"] == pytest.approx(37.1, abs=0.15)
    assert out["crest_slope_deg"] == pytest.approx(36.1, abs=0.15)


def test_a_smooth_cone_has_no_ring_and_no_delta():
    h = np.clip((8.0 - RAD) * T0, 0, None)
    out = topo.measure(h, DX, C)
    assert out["ring_width_cm"] == 0.0
    assert math.isnan(out["valley_slope_deg"])
    assert out["deltas"] == 0


@pytest.mark.parametrize("base_cm", [0.4, 0.6])
def test_a_delta_at_the_foot_is_measured_against_the_geometric_rule(base_cm):
    R = 7.0
    h = np.clip((R - RAD) * T0, 0, None)
    th = np.degrees(TH) % 360
    lobe = np.abs(th - 200.0) < 10.0
    h = np.where(lobe, np.maximum(h, np.clip((R + base_cm - RAD) * T1, 0, None)), h)
    (d,) = topo.find_deltas(h, DX, C)
    predicted = topo.predicted_delta_extent_cm(base_cm, 36.5, 33.0)   # (l + dr) tan Phi1 = l tan Phi0
    assert d["azimuth_deg"] == pytest.approx(200.0, abs=3.0)
    assert d["base_cm"] == pytest.approx(base_cm, abs=0.06)
    assert d["slope_deg"] == pytest.approx(33.0, abs=0.3)
    assert d["cone_slope_deg"] == pytest.approx(36.5, abs=0.3)
    assert d["l_cm"] == pytest.approx(predicted, rel=0.08)
    assert d["l_predicted_cm"] == pytest.approx(predicted, rel=0.15)
    out = topo.measure(h, DX, C)
    assert out["deltas"] == 1 and out["delta_l_cm"] == pytest.approx(d["l_cm"])


def test_the_rule_itself():
    # (l + dr) tan Phi1 = l tan Phi0
    l = topo.predicted_delta_extent_cm(0.4, 36.0, 33.0)
    assert (l + 0.4) * math.tan(math.radians(33.0)) == pytest.approx(l * math.tan(math.radians(36.0)))
    assert math.isnan(topo.predicted_delta_extent_cm(0.4, 33.0, 33.0))


def test_a_pile_rough_all_over_has_no_outer_ring():
    """The ring must be rougher than the inner disc, as in the paper's smooth disc and undulating ring."""
    h = _ringed_pile(ring=7.5)
    out = topo.measure(h, DX, C)
    assert out["inner_roughness_deg"] > 0.25
    assert out["ring_width_cm"] == 0.0
    assert out["outer_valley_slope_deg"] == pytest.approx(37.1, abs=0.15)
