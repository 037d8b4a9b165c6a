"""The revolving river in small: on an imposed helicoid the river preset's outlet turns one way,
and the mirrored helicoid gives the mirrored river (no built-in handedness)."""

import importlib.util
import math
from pathlib import Path

import numpy as np
import pytest

from ca_river import river
from ca_river.observables import footprint_radius_cm
from conftest import build, steps_for

_spec = importlib.util.spec_from_file_location(
    "stage2_helicoid", Path(__file__).resolve().parent.parent / "experiments" / "stage2_helicoid.py")
stage2 = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(stage2)


def _turns(mirror: bool) -> tuple[float, float]:
    eng = build(["lattice.size_cm=12", "rules.preset=river", "run.seed=1"])
    p = eng.p
    from ca_river.scene import load_scene

    scene, _ = load_scene("bcii", ["lattice.size_cm=12", "rules.preset=river"])
    st = stage2.build_helicoid(p, scene, 3.5, 0.4, 0.0, 1.5, 0.2, mirror=mirror)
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
    return tracker.revolutions, float(np.nanmedian(shares))


@pytest.mark.parametrize("mirror,sign", [(False, 1), (True, -1)])
def test_the_river_turns_the_way_the_helicoid_says(mirror, sign):
    turns, share = _turns(mirror)
    # measured: +1.43 turns in t = 30-60 s (mirrored: -1.61); at 80 s +2.28 / -2.76
    assert sign * turns >= 0.8, turns
    assert share > 0.5, share             # one outlet carries most of the flux
