"""Turns of a pile's river after its onset, from run folders' ``timeseries.csv``.

For each run: the onset (first ``continuous`` sample), the net turns after it, and the
longest one-way stretch after it: the largest change of a 5-s running median of the
unwrapped river azimuth over an interval in which that median never goes back by more
than 90 degrees (the tracker flips between two outlets for a few seconds now and then).

Example::

    python experiments/river_turns.py runs/default_s4 runs/default_s8
"""

from __future__ import annotations

import argparse
import numpy as np

from ca_river.observe.river import river_motion_deg, turns_after_onset
from ca_river.running.rundir import RunDir


def longest_one_way(time_s: np.ndarray, azimuth_deg: np.ndarray, window_s: float = 5.0,
                    slack_deg: float = 90.0) -> float:
    """Signed turns of the longest stretch that goes one way (back-steps up to ``slack_deg``)."""
    ok = np.isfinite(azimuth_deg)
    t, a = time_s[ok], azimuth_deg[ok]
    if a.size < 2:
        return 0.0
    half = window_s / 2
    med = np.array([np.median(a[(t >= x - half) & (t <= x + half)]) for x in t])
    best = 0.0
    for sense in (1.0, -1.0):
        s = sense * med
        for i in range(s.size):               # a stretch from each start, until it goes back too far
            run_max = s[i]
            for value in s[i + 1:]:
                if value < run_max - slack_deg:
                    break
                run_max = max(run_max, value)
            if (run_max - s[i]) / 360.0 > abs(best):
                best = sense * (run_max - s[i]) / 360.0
    return best


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("runs", nargs="+", help="run folders")
    args = ap.parse_args(argv)
    print("run  onset_s  onset_r_cm  net_turns_after_onset  longest_one_way_turns  final_r_cm")
    for path in args.runs:
        ts = RunDir(path).timeseries()
        river = turns_after_onset(ts["time_s"], ts["radius_cm"], ts["river_azimuth_deg"], ts["regime"])
        if river["onset_index"] is None:
            print(f"{path}  no continuous stretch")
            continue
        k = river["onset_index"]
        t = np.asarray(ts["time_s"], float)
        one_way = longest_one_way(t[k:], river_motion_deg(t, ts["river_azimuth_deg"])[k:])
        net = river["signed_turns_after_onset"]
        print(f"{path}  {river['onset_time_s']:.1f}  {river['onset_radius_cm']:.2f}  {net:+.2f}  {one_way:+.2f}  "
              f"{float(ts['radius_cm'][-1]):.2f}")


if __name__ == "__main__":
    main()
