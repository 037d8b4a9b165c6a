"""The revolving river in small: on an imposed helicoid the model's outlet turns one way,
and the helicoid reflected with the run's random fields gives the mirrored river, bit for bit
(no built-in handedness)."""

import numpy as np
import pytest

from ca_river.model.initial import helicoid_state
from ca_river.observe import river
from ca_river.observe.observables import footprint_radius_cm
from conftest import build, steps_for



def _turns(seed: int, mirror: bool) -> tuple[float, float, dict]:
    """Turns of the river on an imposed helicoid in t = 30-60 s, its median share, and the final state.

    ``mirror``: the helicoid reflected about x = 0 and the run's random fields with it (run.mirror).
    """
    sets = ["lattice.size_cm=12", f"run.seed={seed}", f"run.mirror={str(mirror).lower()}"]
    eng = build(sets)
    p = eng.p
    from ca_river.model.scene import load_scene

    scene, _ = load_scene("bcii", sets)
    st = helicoid_state(p, scene, 3.5, 0.4, 0.0, 1.5, 0.2)
    if mirror:
        st = {key: np.ascontiguousarray(value[::-1, :]) for key, value in st.items()}
    eng.load_state(st)
    eng.set_counters(int(st["static"].sum(dtype=np.int64)), 0)
    centre = ((p.nx - 1) / 2, (p.ny - 1) / 2)
    tracker = river.RiverTracker(window_s=10.0)
    shares = []
    for k in range(int(60 / 0.5)):
        eng.advance(steps_for(eng, 0.5))
        state = eng.state()
        static, mobile = state["static"] * p.q_cm, state["mobile"] * p.q_cm
        profile = river.foot_flux_by_azimuth(mobile, static, p.dx_cm, centre, footprint_radius_cm(static, p.dx_cm))
        az = river.river_azimuth_deg(profile)
        if k * 0.5 >= 30.0:         # the crater fills and the imposed step relaxes first
            tracker.update(k * 0.5, az)
            shares.append(river.river_share(profile, az))
    assert eng.mass_balance()["residual"] == 0
    return tracker.revolutions, float(np.nanmedian(shares)), eng.state()


def test_the_river_turns_the_way_the_helicoid_says_and_its_mirror_the_other_way():
    turns, share, state = _turns(3, mirror=False)
    # measured with the at-rest settling rule (t = 30-60 s): seed 3 +1.59 turns (share 0.99),
    # seed 1 +1.30 (0.79), seed 2 -0.53 (0.52: its outlet wanders against the helicoid);
    # before the rule seed 2 turned +1.52 and seed 1 +0.48 (docs/model.md, stage 2)
    assert turns >= 1.0, turns
    assert share > 0.5, share             # one outlet carries most of the flux
    turns_m, share_m, state_m = _turns(3, mirror=True)
    for key in state:                      # the mirrored run is the exact mirror image ...
        expected = -state[key][::-1, :] if key == "vel_x" else state[key][::-1, :]
        assert np.array_equal(state_m[key], expected), key
    # ... so its river turns the other way (the azimuth is read from azimuth bins that are not
    # themselves mirror images, so the reading agrees to a fraction of a bin: 0.001 turns measured)
    assert turns_m == pytest.approx(-turns, abs=0.01)
    assert share_m == pytest.approx(share, abs=0.02)
