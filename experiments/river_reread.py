"""Read finished pile runs again with this checkout's river reading: turns, omega ~ r^a, t^b, switches.

The regime labels stored in a run's time series are those of the code that ran it; the
kinematics' reading (:func:`ca_river.experiments.kinematics.measure_run`) and this script
derive them again (:func:`ca_river.observe.regimes.label_history`), so runs made before a
change of the reading (session 12: the switches to another stream, docs/model.md "Stream
switches") are read as a new run would be. Per run it prints the turns after onset (signed), the exponents, the
mass-balance ratio with delta_r = the run-out, the share of samples after the onset that are
switches, and the helicoid's jump at the foot (delta_r, median) with its growth over 1-cm bins.
With ``--by-radius`` it prints, per 1-cm bin of the pile's radius (the whole run, onset or not),
the switch share and the median share of the foot's flux in the river's sector (``river_share``):
where the foot is shared by a second stream (session 13: on small piles, the paper's unstable
regime P1, not near r2).

    python experiments/river_reread.py RUN [RUN ...] [--by-radius]
"""

from __future__ import annotations

import argparse
import math
from pathlib import Path

import numpy as np

from ca_river.experiments import kinematics
from ca_river.observe import river
from ca_river.running.rundir import RunDir


def switched_steps(t, az) -> tuple[np.ndarray, np.ndarray]:
    """The flowing samples (finite azimuth), and for each step between consecutive ones whether it
    is a switch to another stream: the river's motion held while the azimuth moved
    (:func:`ca_river.observe.river.river_motion_deg`, which skips the samples where nothing flows)."""
    az = np.asarray(az, float)
    ok = np.isfinite(az)
    held = np.diff(river.river_motion_deg(t, az)[ok]) == 0
    return ok, held & (np.diff(az[ok]) != 0)


def switch_share(ts: dict, onset: int) -> float:
    """Share of the steps between flowing samples after ``onset`` that are switches to another stream."""
    ok, switched = switched_steps(ts["time_s"][onset:], ts["river_azimuth_deg"][onset:])
    return float(np.mean(switched)) if ok.sum() >= 2 else math.nan


def by_radius(ts: dict, edges_cm) -> list[tuple[float, float]]:
    """(switch share, median river share) of the samples in each bin [edges[k], edges[k+1]) of the
    pile's radius; NaN where a bin has fewer than 7 flowing samples.

    >>> t = np.arange(8) * 0.5
    >>> ts = {"time_s": t, "river_azimuth_deg": np.array([0, 2, 4, 184, 6, 8, 10, 12.0]),
    ...       "radius_cm": np.linspace(1, 2.9, 8), "river_share": np.full(8, 0.5)}
    >>> by_radius(ts, [0, 1, 3])   # the step to 184 deg is a switch; the next steps from 4 deg, the river's
    [(nan, nan), (0.14285714285714285, 0.5)]
    """
    ok, switched = switched_steps(ts["time_s"], ts["river_azimuth_deg"])
    r, share = np.asarray(ts["radius_cm"])[ok], np.asarray(ts["river_share"])[ok]
    out = []
    for lo, hi in zip(edges_cm[:-1], edges_cm[1:]):
        step = (r[1:] >= lo) & (r[1:] < hi)
        sample = (r >= lo) & (r < hi)
        out.append((float(switched[step].mean()), float(np.nanmedian(share[sample])))
                   if step.sum() >= 7 and sample.sum() >= 7 else (math.nan, math.nan))
    return out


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
    ap.add_argument("--by-radius", action="store_true",
                    help="per 1-cm bin of radius: the switch share and the river's share of the foot flux")
    args = ap.parse_args(argv)
    if args.by_radius:
        edges = list(range(1, 10))
        print("run  F  seed  " + "  ".join(f"{a}-{b}cm:switch/share" for a, b in zip(edges[:-1], edges[1:])))
        for path in args.runs:
            scene = RunDir(Path(path)).scene()
            cells = by_radius(RunDir(Path(path)).timeseries(), edges)
            print(f"{path}  {scene['source']['flux_cm3_s']}  {scene['run']['seed']}  " + "  ".join(
                "   -      " if math.isnan(sw) else f"{sw:.2f}/{sh:.2f}" for sw, sh in cells))
        return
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
