"""Where a pile rolls: the rolling share of its flank near and away from the river, and its outlets.

For each run folder, over the snapshots from ``--t0`` to ``--t1``: the share of the pile's cells
(inside the footprint radius) carrying a rolling layer thicker than ``--min-cm``, split
into the river's sector (within ``--half-width`` degrees of the river azimuth of the
nearest time-series sample) and the rest of the flank; the share of the rolling volume
in layers thicker than ``rules.thick_cm`` (the layers the pond clause and
``rules.deposition`` act on); the mean rolling thickness; and the number of outlets: runs
of adjacent 5-degree sectors of the foot flux above ``--outlet-share`` of the busiest
sector. From the time series in the same window: the median river share and the direction
consistency of the azimuth's steps (the two criteria of ``observe.regimes.classify``
between continuous and unstable).

Example::

    python experiments/pile_rolling.py runs/river_default runs/river_dep003 --t0 100
"""

from __future__ import annotations

import argparse
import tomllib
from pathlib import Path

import numpy as np

from ca_river.observe.observables import footprint_radius_cm
from ca_river.observe.river import foot_flux_by_azimuth
from ca_river.running.rundir import RunDir


def count_outlets(profile: np.ndarray, share: float) -> int:
    """Runs of adjacent sectors (circular) whose flux is above ``share`` of the busiest one.

    Examples
    --------
    >>> count_outlets(np.array([0, 5, 5, 0, 0, 3, 0, 4.0]), 0.5)
    3
    >>> count_outlets(np.zeros(8), 0.5)
    0
    """
    if profile.max() <= 0:
        return 0
    on = profile > share * profile.max()
    if on.all():
        return 1
    return int(np.sum(on & ~np.roll(on, 1)))


def snapshot_row(path: Path, azimuth_deg: float, thick_cm: float, args) -> dict:
    """The rolling shares, thickness and outlets of one snapshot."""
    snap = np.load(path)
    h, m, dx = snap["static_cm"].astype(float), snap["mobile_cm"].astype(float), float(snap["dx_cm"])
    centre = ((h.shape[0] - 1) / 2, (h.shape[1] - 1) / 2)
    foot = footprint_radius_cm(h, dx)
    ii, jj = np.indices(h.shape)
    x, y = (ii - centre[0]) * dx, (jj - centre[1]) * dx
    r, theta = np.hypot(x, y), np.degrees(np.arctan2(y, x)) % 360
    pile = (r <= foot) & (r >= args.inner_cm)
    rolling = pile & (m > args.min_cm)
    dist = np.abs((theta - azimuth_deg + 180) % 360 - 180) if np.isfinite(azimuth_deg) else np.full(h.shape, 180.0)
    near = dist <= args.half_width
    profile = foot_flux_by_azimuth(m, h, dx, centre, foot_radius_cm=foot)
    vol = m[rolling].sum()
    return {"t": float(snap["time_s"]), "foot": foot,
            "roll_all": rolling.sum() / max(pile.sum(), 1),
            "roll_river": (rolling & near).sum() / max((pile & near).sum(), 1),
            "roll_away": (rolling & ~near).sum() / max((pile & ~near).sum(), 1),
            "thick_vol": m[rolling & (m > thick_cm)].sum() / vol if vol > 0 else np.nan,
            "mean_cm": m[rolling].mean() if rolling.any() else np.nan,
            "outlets": count_outlets(profile, args.outlet_share)}


def direction_consistency(azimuth_deg: np.ndarray) -> float:
    """|sum of the signs of the azimuth's nonzero steps| / their number (unwrapped)."""
    a = azimuth_deg[np.isfinite(azimuth_deg)]
    steps = np.diff(np.degrees(np.unwrap(np.radians(a))))
    steps = steps[steps != 0]
    return abs(np.sign(steps).sum()) / steps.size if steps.size else 0.0


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("runs", nargs="+", help="run folders with snapshots/")
    ap.add_argument("--t0", type=float, default=100.0, help="first time (s)")
    ap.add_argument("--t1", type=float, default=float("inf"), help="end time (s), exclusive")
    ap.add_argument("--min-cm", type=float, default=0.002, help="a rolling layer is thicker than this (cm)")
    ap.add_argument("--half-width", type=float, default=45.0, help="river sector half-width (deg)")
    ap.add_argument("--inner-cm", type=float, default=1.0, help="leave out the apex inside this radius (cm)")
    ap.add_argument("--outlet-share", type=float, default=0.2, help="an outlet sector carries this share of the busiest")
    args = ap.parse_args(argv)
    print("run  roll_all  roll_river  roll_away  thick_vol_share  mean_cm  outlets(median, max)  "
          "river_share_median  consistency")
    for run in args.runs:
        rd = RunDir(run)
        ts = rd.timeseries()
        # the raw scene.toml: runs of older or newer code may hold keys this checkout does not know
        thick_cm = tomllib.loads(Path(run, "scene.toml").read_text()).get("rules", {}).get("thick_cm", 0.02)
        t, az = np.asarray(ts["time_s"], float), np.asarray(ts["river_azimuth_deg"], float)
        rows = []
        for path in sorted(Path(run, "snapshots").glob("snap_*.npz")):
            t_snap = float(np.load(path)["time_s"])
            if args.t0 <= t_snap < args.t1:
                rows.append(snapshot_row(path, az[np.argmin(np.abs(t - t_snap))], thick_cm, args))
        late = (t >= args.t0) & (t < args.t1)
        share = np.asarray(ts["river_share"], float)[late]
        cols = {k: np.nanmean([row[k] for row in rows]) for k in ("roll_all", "roll_river", "roll_away",
                                                                  "thick_vol", "mean_cm")}
        outlets = [row["outlets"] for row in rows]
        print(f"{run}  {cols['roll_all']:.2f}  {cols['roll_river']:.2f}  {cols['roll_away']:.2f}  "
              f"{cols['thick_vol']:.2f}  {cols['mean_cm']:.4f}  {np.median(outlets):.0f}, {max(outlets)}  "
              f"{np.nanmedian(share):.2f}  {direction_consistency(az[late]):.2f}   ({len(rows)} snapshots)")


if __name__ == "__main__":
    main()
