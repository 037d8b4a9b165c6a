"""experiments/hele_shaw_toe.py on planted time series and profiles (no simulation)."""

import importlib.util
from pathlib import Path

import numpy as np

from ca_river.observe.hele_shaw import flow_reach_cm, heap_length_cm, starved

_PATH = Path(__file__).resolve().parent.parent / "experiments" / "hele_shaw_toe.py"
_SPEC = importlib.util.spec_from_file_location("hele_shaw_toe", _PATH)
toe = importlib.util.module_from_spec(_SPEC)
_SPEC.loader.exec_module(toe)


def _series(reach_short_cm, stall_when_starved):
    """A heap whose foot grows 1 -> 3 cm; the reach short of the toe by ``reach_short_cm`` per sample."""
    n = len(reach_short_cm)
    step = np.where(stall_when_starved & (np.asarray(reach_short_cm) > 0.2), 0.0, 0.02)
    foot = 1.0 + np.r_[0.0, np.cumsum(step[:-1])]
    return {"foot_x_cm": foot, "radius_cm": foot + 1.0, "flow_reach_cm": foot + 1.0 - np.asarray(reach_short_cm),
            "outflow_cm3": np.zeros(n)}


def test_a_stalled_foot_after_deep_starved_runs_reads_as_a_stall():
    short = np.tile([0.0, 0.0, 1.0, 1.0, 1.0, 1.0], 10)
    s = toe.series_summary(_series(short, True), 0.1)
    assert abs(s["starved"] - 4 / 6) < 0.02           # the last sample has no interval after it
    assert s["short_median_cm"] == 1.0 and s["short_within_0.5"] == 0.0
    assert s["run_median"] == 4 and s["stall_after_starved"] > 0.7


def test_a_film_one_cell_past_the_criterion_while_the_foot_advances_reads_as_fed_growth():
    short = np.tile([0.0, 0.25], 30)
    s = toe.series_summary(_series(short, False), 0.1)
    assert abs(s["starved"] - 0.5) < 0.02 and s["short_within_0.3"] == 1.0
    assert s["run_median"] == 1 and s["stall_after_starved"] == 0.0
    assert s["advance_after_starved_um"] == s["advance_after_fed_um"]


def test_the_stepping_criterion_in_cells_is_the_observers_in_cm():
    dx = 0.1
    static = np.zeros((20, 4))
    static[:12] = 0.5                                  # toe: 12 cells
    for last in range(6, 12):
        mobile = np.zeros((20, 4))
        mobile[: last + 1] = 0.01                      # the flow's last cell
        toe_cells, reach = toe.toe_and_reach(static, mobile)
        observed = starved(flow_reach_cm(mobile.mean(1), dx), heap_length_cm(static, dx), dx)
        assert toe_cells == 12 and reach == last
        assert toe.is_starved(toe_cells, reach) == bool(observed)
