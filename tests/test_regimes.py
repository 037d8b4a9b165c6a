"""The regime classifier on synthetic signals whose answer is known."""

import math

import numpy as np
import pytest

from ca_river.observe.regimes import classify, intermittent_share, transition_radii

T = np.arange(0.0, 300.0, 0.5)


def _signals(kind, rng):
    n = T.size
    if kind == "continuous":       # one river, steady flux, turning one way
        return np.full(n, 0.02), 5.0 * T + rng.normal(0, 1, n), np.full(n, 0.8)
    if kind == "unstable":         # steady flux, but spread out and wandering both ways
        return np.full(n, 0.02), np.cumsum(rng.normal(0, 40, n)), rng.uniform(0.15, 0.4, n)
    # intermittent: bursts of 2 s every 8 s, quiet in between
    flux = np.where((T % 8.0) < 2.0, 0.05, 0.0)
    return flux, 5.0 * T, np.where(flux > 0, 0.9, np.nan)


@pytest.mark.parametrize("kind", ["continuous", "unstable", "intermittent"])
def test_each_regime_is_recognised(kind):
    flux, az, share = _signals(kind, np.random.default_rng(1))
    labels = classify(T, flux, az, share)
    settled = labels[40:]                      # after the first window
    assert np.mean([lab == kind for lab in settled]) > 0.95


def test_a_growing_history_gives_ordered_transition_radii():
    rng = np.random.default_rng(2)
    parts = [_signals(k, rng) for k in ("unstable", "continuous", "intermittent")]
    n = T.size // 3
    flux = np.concatenate([p[0][:n] for p in parts])
    share = np.concatenate([p[2][:n] for p in parts])
    az = np.concatenate([p[1][:n] for p in parts])
    t = T[: 3 * n]
    radius = 1.0 + t / 30.0                   # the pile grows
    labels = classify(t, flux, az, share)
    radii = transition_radii(t, radius, labels)
    assert radii["r1"] == pytest.approx(radius[n], abs=0.5)
    assert radii["r1"] < radii["r2"] <= radii["r3"]
    assert radii["r3"] == pytest.approx(radius[2 * n], abs=0.5)
    share_tail = intermittent_share(t, labels, 50.0)[-1]
    assert share_tail > 0.95


def test_a_history_that_never_settles_has_no_radii():
    flux, az, share = _signals("unstable", np.random.default_rng(3))
    radii = transition_radii(T, 1 + T / 30, classify(T, flux, az, share))
    assert all(math.isnan(v) for v in radii.values())


@pytest.mark.parametrize("every, expected", [(0, "continuous"), (8, "continuous"), (3, "unstable")])
def test_switches_to_another_stream_count_against_one_river(every, expected):
    # one river drifting 5 degrees a 0.5-s sample; every `every`-th sample the largest flow is a
    # stream 170 degrees away. A switch is a step of the river in neither direction: an occasional
    # one leaves the river continuous, frequent ones make the flow unstable (consistency below
    # 0.7), whichever way the nearest-branch unwrapping happens to turn them
    t = 0.5 * np.arange(200)
    az = 5.0 * np.arange(t.size)
    if every:
        az = np.where(np.arange(t.size) % every == 1, az + 170.0, az)
    unwrapped = np.degrees(np.unwrap(np.radians(az)))
    labels = classify(t, np.full(t.size, 0.01), unwrapped, np.full(t.size, 0.8))
    assert labels[-1] == expected
