"""The rolling shares and outlets of experiments/pile_rolling.py on planted snapshots."""

import importlib.util
from pathlib import Path
from types import SimpleNamespace

import numpy as np

_PATH = Path(__file__).resolve().parent.parent / "experiments" / "pile_rolling.py"
_SPEC = importlib.util.spec_from_file_location("pile_rolling", _PATH)
rolling = importlib.util.module_from_spec(_SPEC)
_SPEC.loader.exec_module(rolling)

ARGS = SimpleNamespace(min_cm=0.002, half_width=45.0, inner_cm=1.0, outlet_share=0.2)


def _cone_snapshot(tmp_path, mobile_where):
    """A 3 cm cone on a 101-cell lattice (dx 0.1 cm), a 0.01 cm layer where ``mobile_where(x, y)``."""
    ii, jj = np.indices((101, 101))
    x, y = (ii - 50) * 0.1, (jj - 50) * 0.1
    static = np.clip(0.6 * (3.0 - np.hypot(x, y)), 0, None)
    mobile = np.where(mobile_where(x, y) & (static > 0), 0.01, 0.0)
    path = tmp_path / "snap_000000001.npz"
    np.savez(path, static_cm=static.astype(np.float32), mobile_cm=mobile.astype(np.float32),
             time_s=np.float64(1.0), dx_cm=np.float64(0.1))
    return path


def test_one_river_along_plus_x_rolls_only_in_its_sector_and_makes_one_outlet(tmp_path):
    path = _cone_snapshot(tmp_path, lambda x, y: (x > 0) & (np.abs(y) < 0.3))
    row = rolling.snapshot_row(path, azimuth_deg=0.0, thick_cm=0.02, args=ARGS)
    assert row["roll_away"] == 0.0 and row["roll_river"] > 0.1
    assert row["outlets"] == 1
    assert row["thick_vol"] == 0.0                      # 0.01 cm is thinner than thick_cm


def test_a_flank_rolling_all_round_rolls_away_from_the_river_too(tmp_path):
    path = _cone_snapshot(tmp_path, lambda x, y: np.ones_like(x, dtype=bool))
    row = rolling.snapshot_row(path, azimuth_deg=0.0, thick_cm=0.02, args=ARGS)
    assert row["roll_away"] == 1.0 and row["roll_river"] == 1.0 and row["outlets"] == 1


def test_outlets_are_separate_runs_of_busy_sectors_around_the_circle():
    assert rolling.count_outlets(np.array([3.0, 0, 3, 0, 3, 0]), 0.5) == 3
    assert rolling.count_outlets(np.array([3.0, 0, 0, 0, 0, 3]), 0.5) == 1       # wraps round
    assert rolling.direction_consistency(np.array([0.0, 10, 20, 30])) == 1.0
    assert rolling.direction_consistency(np.array([0.0, 10, 0, 10])) == 1 / 3
