"""Read finished pile runs again with this checkout's river reading: turns, omega ~ r^a, t^b, switches.

The regime labels stored in a run's time series are those of the code that ran it; the
kinematics' reading (:func:`ca_river.experiments.kinematics.measure_run`) and this script
derive them again (:func:`ca_river.observe.regimes.label_history`), so runs made before a
change of the reading (session 12: the switches to another stream, docs/model.md "Stream
switches") are read as a new run would be. Per run it prints the turns after onset (signed), the exponents, the
mass-balance ratio with delta_r = the run-out, the share of samples after the onset that are
switches, and the helicoid's jump at the foot (delta_r, median) with its growth over 1-cm bins.

    python experiments/river_reread.py RUN [RUN ...]
"""

from __future__ import annotations

import argparse
import math
from pathlib import Path

import numpy as np

from ca_river.experiments import kinematics
from ca_river.observe import river
from ca_river.running.rundir import RunDir


def switch_share(ts: dict, onset: int) -> float:
    """Share of the steps between flowing samples after ``onset`` that are switches to another
    stream: the river's motion holds while the azimuth moved (:func:`ca_river.observe.river.river_motion_deg`)."""
    t, az = ts["time_s"][onset:], ts["river_azimuth_deg"][onset:]
    ok = np.isfinite(az)
    if ok.sum() < 2:
        return math.nan
    held = np.diff(river.river_motion_deg(t, az)[ok]) == 0
    return float(np.mean(held & (np.diff(az[ok]) != 0)))


def jump_growth(ts: dict, onset: int) -> float:
    """Exponent of the helicoid jump's median against r over the 1-cm bins after ``onset``."""
    r, jump = ts["radius_cm"][onset:], ts["helicoid_jump_cm"][onset:]
    centres, medians = [], []
    for lo in np.arange(math.floor(r.min()), math.ceil(r.max())):
        sel = (r >= lo) & (r < lo + 1) & np.isfinite(jump)
        if sel.sum() >= 20:
            centres.append(float(r[sel].mean()))
            medians.append(float(np.median(jump[sel])))
    if len(centres) < 3:
        return math.nan
    return float(np.polyfit(np.log(centres), np.log(medians), 1)[0])


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("runs", nargs="+", help="finished pile run folders")
    args = ap.parse_args(argv)
    print("run  F  seed  onset_r_cm  turns  omega_r_exp  omega_t_exp  law_ratio_runout  switch_share  "
          "delta_r_cm  delta_r_growth")
    for path in args.runs:
        row = kinematics.measure_run(Path(path))   # which labels the run again
        if "_onset_index" not in row:
            print(f"{path}  {row['flux_cm3_s']}  {row['seed']}  no continuous stretch")
            continue
        ts, onset = RunDir(Path(path)).timeseries(), row["_onset_index"]
        print(f"{path}  {row['flux_cm3_s']}  {row['seed']}  {row['onset_radius_cm']:.2f}  "
              f"{row['direction'] * row['turns_after_onset']:+.2f}  {row['omega_r_exponent']:+.2f}  "
              f"{row['omega_t_exponent']:+.2f}  {row['omega_law_ratio_runout']:.2f}  "
              f"{switch_share(ts, onset):.3f}  {row['delta_r_cm']:.3f}  {jump_growth(ts, onset):+.2f}")


if __name__ == "__main__":
    main()
