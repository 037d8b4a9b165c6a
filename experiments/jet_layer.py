"""The rolling layer about the impact point, and the crater, for the saltation rule (session 7).

Two readings behind "The saltation rule repaired (session 7)" in ``docs/model.md``:

- ``profile``: grows the ``river`` scene on a 7 cm table for T seconds, then averages over
  the last 200 steps (every 10th) the rolling layer's thickness (mm), its mass-weighted
  speed (cm/s), flight (steps left, with the flight counter) and flying share of the mass in
  0.1 cm rings about the impact point (with the stirred jet cells, ``rules.impact_zone``,
  those thinner than their threshold count as flying).
- ``crater``: from run folders' last snapshot, the crater crest above the centre
  (:func:`ca_river.observe.river.crater_crest`, 72 azimuth bins): its median and maximum,
  and the share of bins above 0.5 and 1 mm.

Examples::

    python experiments/jet_layer.py profile 20 --set lattice.dx_cm=0.141 --set rules.impact_zone=false
    python experiments/jet_layer.py crater runs/river_s3 runs/river_s4
"""

import argparse

import numpy as np

from ca_river.model.engine import Engine, init_taichi
from ca_river.model.params import VEL_ONE, make_params
from ca_river.model.scene import load_scene
from ca_river.model.terms.source import stirred_cells
from ca_river.observe import river
from ca_river.observe.observables import impact_centre
from ca_river.running.rundir import RunDir

RINGS_CM = np.arange(0.0, 1.21, 0.1)


def layer_profile(seconds: float, sets: list[str], samples: int = 20, every: int = 10) -> dict[str, np.ndarray]:
    """Ring means of the layer about the impact point after ``seconds`` (keys: m_mm, v_cm_s, flight, flying)."""
    scene, _ = load_scene("river", ["lattice.size_cm=7"] + sets)
    init_taichi("cpu", threads=1)
    p = make_params(scene)
    eng = Engine(p)
    eng.advance(max(int(seconds / p.dt_s) - samples * every, 0))
    ii, jj = np.meshgrid(np.arange(p.nx), np.arange(p.ny), indexing="ij")
    r = np.hypot(ii - (p.nx - 1) / 2.0, jj - (p.ny - 1) / 2.0) * p.dx_cm
    rings = [(r >= a) & (r < b) for a, b in zip(RINGS_CM[:-1], RINGS_CM[1:])]
    acc = np.zeros((4, len(rings)))
    for _ in range(samples):
        eng.advance(every)
        st = eng.state()
        m = st["mobile"].astype(float) * p.q_cm
        speed = np.hypot(st["vel_x"], st["vel_y"]) / VEL_ONE * p.dx_cm / p.dt_s
        flight = st.get("flight", np.zeros_like(st["mobile"])).astype(float)
        flying = flight > 0
        if p.impact_zone:   # the stirred jet cells count as flying (they neither settle nor brake)
            flying |= stirred_cells(p) & (st["mobile"] < p.stir_quanta)
        for k, ring in enumerate(rings):
            mass = max(m[ring].sum(), 1e-12)
            acc[:, k] += [m[ring].mean() * 10 if ring.any() else np.nan, (speed[ring] * m[ring]).sum() / mass,
                          (flight[ring] * m[ring]).sum() / mass, m[ring][flying[ring]].sum() / mass]
    acc /= samples
    return dict(zip(["m_mm", "v_cm_s", "flight", "flying"], acc))


def crater(path: str) -> dict[str, float]:
    """The crater crest of a run folder's last snapshot: median and max (mm), share of bins above 0.5 and 1 mm."""
    run = RunDir(path)
    last = run.last_snapshot()
    static, dx = last["static_cm"].astype(float), float(last["dx_cm"])
    crest = river.crater_crest(static, dx, impact_centre(run.scene(), static.shape, dx))
    return {"median_mm": float(np.nanmedian(crest)) * 10, "max_mm": float(np.nanmax(crest)) * 10,
            "above_0.5mm": float(np.mean(crest > 0.05)), "above_1mm": float(np.mean(crest > 0.1))}


def main(argv=None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    sub = parser.add_subparsers(dest="what", required=True)
    prof = sub.add_parser("profile")
    prof.add_argument("seconds", type=float)
    prof.add_argument("--set", action="append", default=[], metavar="KEY=VALUE")
    cra = sub.add_parser("crater")
    cra.add_argument("runs", nargs="+")
    args = parser.parse_args(argv)
    if args.what == "profile":
        rows = layer_profile(args.seconds, args.set)
        print("r (cm)    " + " ".join(f"{0.5 * (a + b):5.2f}" for a, b in zip(RINGS_CM[:-1], RINGS_CM[1:])))
        for name, row in rows.items():
            print(f"{name:10s}" + " ".join(f"{x:5.2f}" for x in row))
    else:
        for path in args.runs:
            c = crater(path)
            print(f"{path}: crest median {c['median_mm']:.2f} mm, max {c['max_mm']:.2f} mm, "
                  f"share above 0.5 mm {c['above_0.5mm']:.2f}, above 1 mm {c['above_1mm']:.2f}")


if __name__ == "__main__":
    main()
