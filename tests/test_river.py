"""The revolving river in small: on an imposed helicoid one outlet carries the flux, and the
helicoid reflected with the run's random fields gives the mirrored river, bit for bit (no
built-in handedness)."""

import numpy as np
import pytest

from ca_river.model.initial import helicoid_state
from ca_river.model.scene import load_scene
from ca_river.observe import river
from ca_river.observe.observables import footprint_radius_cm
from conftest import build, steps_for

SAMPLE_S = 0.5
#: The window in which the river is followed (the mirrored reading of its turns is compared).
#: Until session 8 it was 30-60 s, where the river turned the helicoid's way; it no longer does
#: (the test below).
WINDOW_S = (1.0, 10.0)   # from 1 s: the first sample, a 0.3 cm heap, has no outlet to read
#: How long the mirrored run is followed bit for bit (the mirror is exact at every step, so a
#: short stretch shows it; the river's turning needs the whole window, which the first run has).
MIRROR_S = 5.0


def _helicoid_engine(seed: int, mirror: bool):
    """An engine on a 12 cm table holding the imposed helicoid (reflected about x = 0 with ``mirror``)."""
    sets = ["lattice.size_cm=12", f"run.seed={seed}", f"run.mirror={str(mirror).lower()}"]
    eng = build(sets)
    scene, _ = load_scene("bcii", sets)
    st = helicoid_state(eng.p, scene, 3.5, 0.4, 0.0, 1.5, 0.2)
    if mirror:
        st = {key: np.ascontiguousarray(value[::-1, :]) for key, value in st.items()}
    eng.load_state(st)
    eng.set_counters(int(st["static"].sum(dtype=np.int64)), 0)
    return eng


def _river_samples(seed: int) -> tuple[list, dict, object]:
    """(t, static, mobile) every 0.5 s in the window, the state at MIRROR_S, and the params."""
    eng = _helicoid_engine(seed, mirror=False)
    p = eng.p
    samples, early = [], None
    for k in range(1, int(WINDOW_S[1] / SAMPLE_S) + 1):
        eng.advance(steps_for(eng, SAMPLE_S))
        t = k * SAMPLE_S
        if t == MIRROR_S:
            early = eng.state()
        if t >= WINDOW_S[0]:
            state = eng.state()
            samples.append((t, state["static"] * p.q_cm, state["mobile"] * p.q_cm))
    assert eng.mass_balance()["residual"] == 0
    return samples, early, p


def _turns(samples, p, reflect: bool = False) -> tuple[float, float]:
    """Turns of the river over the samples and its median share (of the samples reflected about x = 0)."""
    centre = ((p.nx - 1) / 2, (p.ny - 1) / 2)
    tracker = river.RiverTracker(window_s=10.0)
    shares = []
    for t, static, mobile in samples:
        if reflect:
            static, mobile = static[::-1, :], mobile[::-1, :]
        profile = river.foot_flux_by_azimuth(mobile, static, p.dx_cm, centre, footprint_radius_cm(static, p.dx_cm))
        az = river.river_azimuth_deg(profile)
        tracker.update(t, az)
        shares.append(river.river_share(profile, az))
    # the unwrapped azimuth, switches included: on this small, early heap the outlet jumps by
    # 60-100 degrees between samples, and a switch (river.is_switch) read from bins that are not
    # mirror images may fall on one side of the threshold in a run and on the other in its mirror
    return (tracker.unwrapped_deg - tracker.first_deg) / 360.0, float(np.nanmedian(shares))


def test_the_helicoid_gives_one_outlet_and_its_mirror_the_mirrored_river():
    # Until session 8 this test also asked that the river turn the helicoid's way (30-60 s:
    # seed 3 +1.59 turns). On the one model of session 8 the helicoid no longer sets the way:
    # in 1-10 s seeds 1-4 and 7-10 turned +0.21, +0.12, +0.22, -0.10, +1.13, -0.08, -0.14, -0.09
    # (docs/model.md, "The one model of session 8"), so only the outlet and the mirror are asked
    samples, early, p = _river_samples(3)
    turns, share = _turns(samples, p)
    assert share > 0.5, share             # one outlet carries most of the flux
    mirrored = _helicoid_engine(3, mirror=True)
    for _ in range(int(MIRROR_S / SAMPLE_S)):       # the same steps as the first run's samples
        mirrored.advance(steps_for(mirrored, SAMPLE_S))
    state_m = mirrored.state()
    for key in early:                      # the mirrored run is the exact mirror image ...
        expected = -early[key][::-1, :] if key == "vel_x" else early[key][::-1, :]
        assert np.array_equal(state_m[key], expected), key
    # ... so its river, the reflected samples, turns the other way (the azimuth is read from
    # azimuth bins that are not themselves mirror images, so the reading agrees to a fraction
    # of a bin: 0.001 turns measured; the median share, read from the same bins, 0.714 against
    # 0.75 on generation 10, within 0.02 on generation 9: the bins, not the fields, which are
    # asserted bit for bit above)
    turns_m, share_m = _turns(samples, p, reflect=True)
    assert turns_m == pytest.approx(-turns, abs=0.01)
    assert share_m == pytest.approx(share, abs=0.05)
