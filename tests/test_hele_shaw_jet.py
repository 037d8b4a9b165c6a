"""experiments/hele_shaw_jet.py's binning on a planted state (no simulation)."""

import importlib.util
from pathlib import Path

import numpy as np

_PATH = Path(__file__).resolve().parent.parent / "experiments" / "hele_shaw_jet.py"
_SPEC = importlib.util.spec_from_file_location("hele_shaw_jet", _PATH)
jet = importlib.util.module_from_spec(_SPEC)
_SPEC.loader.exec_module(jet)


def test_a_fast_layer_near_the_jet_and_a_slow_one_downhill_are_told_apart():
    x = np.arange(-0.45, 3.0, 0.1)                        # rows 0.1 cm apart, the pour line at 0
    mobile = np.where(x[:, None] < 0.5, 2.0, 1.0) * np.ones((len(x), 4))
    speed = np.where(x[:, None] < 0.25, 40.0, 5.0) * np.ones((len(x), 4))
    speed[x > 2.0] = 0.0                                  # the toe's film at rest
    p = jet.speed_profile(x, mobile, speed, 22.6)
    edges = np.asarray(jet.EDGES_CM)
    near = np.searchsorted(edges, 0.0)                    # the bin [0, 0.25)
    assert p["speed"][near] == 40.0 and p["fast"][near] == 1.0
    assert p["speed"][near + 2] == 5.0 and p["fast"][near + 2] == 0.0   # [0.5, 1.0): slow, lighter
    assert p["mass"][near + 2] == 5 * 4 * 1.0
    assert p["speed"][-1] < 5.0                           # [2, 3): part of it at rest
    assert abs(p["mass"].sum() - mobile.sum()) < 1e-9      # every row in some bin
