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


def _planted_heap(speed_cm_s, every_s=0.01, dx=0.1, nx=100, start_cell=80, step_cm=0.1, spread=False):
    """A reach advancing to ``start_cell``, then retreating while a static step of ``step_cm`` climbs
    behind it at ``speed_cm_s``; with ``spread`` the deposit also grows everywhere uphill at once
    (half the step, linearly over the climb), so that only its completion climbs."""
    n_up, n_climb = 10, int(round(start_cell * dx * 0.75 / speed_cm_s / every_s))
    t = np.arange(n_up + n_climb + 10) * every_s
    x = (np.arange(nx) + 0.5) * dx
    static = np.zeros((t.size, nx))
    reach = np.zeros(t.size, dtype=np.int64)
    x0 = (start_cell + 0.5) * dx
    for k, tk in enumerate(t):
        if k <= n_up:
            reach[k] = int(start_cell * k / n_up)
            continue
        s = min(tk - t[n_up], n_climb * every_s)
        xk = x0 - speed_cm_s * s
        reach[k] = max(0, int(xk / dx))
        static[k] = np.where((x >= xk) & (x <= x0), step_cm, 0.0)
        if spread:
            static[k] = np.where((x < xk), 0.5 * step_cm * s / (n_climb * every_s), static[k])
    reach[n_up + n_climb:] = reach[n_up + n_climb] + np.arange(t.size - n_up - n_climb) * 6   # the next pulse
    return {"time_s": t, "static_cm": static, "reach": reach, "foot_cm": np.full(t.size, 9.0), "dt_s": every_s,
            "dx_cm": dx}


def test_a_planted_kink_climbs_at_its_speed_whatever_the_threshold_and_the_sampling():
    for speed in (1.0, 3.0, 10.0):
        heap = _planted_heap(speed, every_s=0.005)
        for thin in (1, 2, 4):
            h = {**heap, "time_s": heap["time_s"][::thin], "static_cm": heap["static_cm"][::thin],
                 "reach": heap["reach"][::thin], "foot_cm": heap["foot_cm"][::thin], "dt_s": heap["dt_s"] * thin}
            for thr in (0.005, 0.05):
                climbs = fronts.kink_climbs(h, thr)
                assert len(climbs) == 1 and climbs[0]["reason"] is None
                c = climbs[0]
                assert abs(c["speed_cm_s"] - speed) < 0.05 * speed
                assert abs(c["step_cm"] - 0.1) < 1e-12 and c["ahead_share"] == 0.0 and not c["fed"]
                assert abs(c["climb_cm"] - 6.0) <= speed * h["dt_s"] + 0.2 + 1e-9   # the first sample after the start


def test_a_deposit_that_grows_everywhere_at_once_is_no_kink_but_its_completion_climbs():
    heap = _planted_heap(3.0, spread=True)
    (low,) = fronts.kink_climbs(heap, 0.005)
    assert low["reason"] == "a jump" or low["speed_cm_s"] > 10 * 3.0   # the threshold front runs to the top at once
    (done,) = fronts.kink_climbs(heap, 0.005, fraction=0.9)
    assert done["reason"] is None and abs(done["speed_cm_s"] - 3.0) < 0.15
    assert done["ahead_share"] > 0.2                                  # half the climb's time: a quarter of its step


def test_fit_climb_rejects_what_is_not_a_climb():
    t = np.arange(10) * 0.01
    assert fronts.fit_climb(t, np.full(10, -1), 0.1)["reason"] == "no kink"
    assert fronts.fit_climb(t, [-1] * 7 + [50, 49, 48], 0.1)["reason"] == "too few samples"
    assert fronts.fit_climb(t, [50, 50, 49, 49, 48, 48, 48, 48, 48, 48], 0.1)["reason"] == "too short"
    res = fronts.fit_climb(t, [50, 48, 46, 44, 42, 40, 40, 41, 45, 47], 0.1)     # the fit ends where it is uppermost
    assert res["reason"] is None and res["samples"] == 6 and abs(res["speed_cm_s"] - 20.0) < 1e-9


def test_the_kink_mode_refuses_a_negative_threshold(capsys):
    assert fronts.main(["--mode", "kink", "--threshold-cm", "-1", "--duration", "0.1", "--t0", "0"]) == 2
    err = capsys.readouterr().err.strip()
    assert err and "\n" not in err
