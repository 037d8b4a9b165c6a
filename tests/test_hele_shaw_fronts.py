"""The front finder of experiments/hele_shaw_fronts.py on planted reach signals, and one short heap."""

import importlib.util
from pathlib import Path

import numpy as np

_PATH = Path(__file__).resolve().parent.parent / "experiments" / "hele_shaw_fronts.py"
_SPEC = importlib.util.spec_from_file_location("hele_shaw_fronts", _PATH)
fronts = importlib.util.module_from_spec(_SPEC)
_SPEC.loader.exec_module(fronts)


def test_a_front_climbing_one_cell_a_sample_has_the_speed_it_was_planted_with():
    reach = np.r_[np.full(20, 80), np.arange(80, 50, -1), np.full(20, 50), np.arange(50, 80)]
    speeds = fronts.retreat_fronts(reach, dt_s=0.005, dx_cm=0.1)
    assert speeds.size == 1
    assert abs(speeds[0] - 0.1 / 0.005) < 1e-9          # one cell per sample: 20 cm/s


def test_pauses_inside_a_front_count_in_its_time_and_long_pauses_split_it():
    one_pause = [60, 58, 58, 56, 54, 52, 50]              # 10 cells in 6 samples
    assert np.allclose(fronts.retreat_fronts(one_pause, 0.01, 0.1), [10 * 0.1 / (6 * 0.01)])
    two_pauses = [60, 57, 57, 57, 54, 51, 48]             # split: 3 cells, then 9 cells in 3 samples
    assert np.allclose(fronts.retreat_fronts(two_pauses, 0.01, 0.1), [9 * 0.1 / (3 * 0.01)])
    assert fronts.retreat_fronts([60, 59, 58, 57, 60], 0.01, 0.1).size == 0   # 3 cells: too short


def test_a_short_heap_is_sampled_with_rolling_mass_moving_downhill():
    heap = fronts.sample_heap(["lattice.size_cm=3", "source.flux_cm3_s=0.125"], t0_s=2.0, duration_s=0.5,
                              every=4, reach_cm=0.002)
    assert heap["reach"].size == int(0.5 / heap["dt_s"])
    assert heap["reach"].max() > 0 and heap["downhill_cm_s"].mean() > 0
    assert heap["toe_cm"][1] >= heap["toe_cm"][0] > 0.5


def test_bad_input_is_one_sentence_and_exit_2(capsys):
    assert fronts.main(["--set", "source.flux_cm3_s=-1", "--duration", "0.1", "--t0", "0"]) == 2
    err = capsys.readouterr().err.strip()
    assert err and "\n" not in err and "Traceback" not in err
