"""Issue 15, session 6: the speed-cap share and the flank of stiff scenes, sample by sample.

Each argument is a stability case by name (``ca_river.experiments.stability.CASES``) or an
ad-hoc scene ``name|pour_s|relax_s|KEY=VALUE KEY=VALUE ...``. Each runs as the stability
experiment runs it (pour, then rest; engine on the CPU), sampled 24 times; one JSON line per
run goes to OUT: the flank (median over azimuth between 0.3 and 0.8 of the footprint radius,
about the impact point and about the pile's summit), the speed-cap hits per step, vmax, the
jet's cells and, per sample, (time, hits per step, rolling cells, share of the rolling cells
held at the cap). The numbers of docs/model.md, 'The 17 wrong rows, each decided'.

    PYTHONPATH=. python experiments/stiff_scans.py OUT.jsonl "run-out 0.16 cm (shortest accepted at the default jet)" \
        "flux 2 12cm|30|3|source.flux_cm3_s=2"

``--unchecked`` (first) skips ``scene._check_resolvable``, so the scenes it now refuses (a thick jet
layer, a rest angle below 20 deg: the scans that set those bounds) run again; values outside a key's
range (stop speed below 0.3 cm/s, inertia above 30) ran on the tree before those ranges (commit 6cafb1b).
"""

import json
import math
import sys
import time

import numpy as np

from ca_river.experiments import stability as S
from ca_river.model.engine import Engine, init_taichi
from ca_river.model.params import make_params, stop_pouring_after
from ca_river.model.scene import load_scene
from ca_river.observe import river
from ca_river.observe.observables import footprint_radius_cm

SAMPLES = 24


def run(name: str, sets: list[str], pour_s: float, relax_s: float) -> dict:
    """One scene, poured then at rest as in ``stability.run_case``, with its per-sample cap share."""
    scene, _ = load_scene("bcii", sets)
    p = make_params(scene)
    init_taichi("cpu", 1)
    pour = min(math.ceil(pour_s / p.dt_s), S.MAX_STEPS)
    total = min(pour + math.ceil(relax_s / p.dt_s), S.MAX_STEPS + S.MAX_STEPS // 2)
    stop_pouring_after(p, pour)
    eng = Engine(p)
    done, hits0, series = 0, 0, []
    for k in range(1, SAMPLES + 1):
        n = total * k // SAMPLES - done
        eng.advance(n)
        done += n
        rolling = int((eng.state()["mobile"] > 0).sum())
        hits = eng.speed_cap_hits()
        per_step = (hits - hits0) / max(n, 1)
        hits0 = hits
        series.append((round(done * p.dt_s, 3), round(per_step, 2), rolling, round(per_step / max(rolling, 1), 4)))
    row: dict = {}
    S._flank(eng, scene, row)
    static = eng.state()["static"].astype(float) * p.q_cm
    R = footprint_radius_cm(static, p.dx_cm)
    top = np.unravel_index(np.argmax(static), static.shape)
    summit = (float(np.nanmedian(river.slope_by_azimuth(static, p.dx_cm, (float(top[0]), float(top[1])), 0.3 * R, 0.8 * R)))
              if R > 0 else None)
    return dict(case=name, vmax=p.vmax_cm_s, dt_ms=p.dt_s * 1e3, jet_cells=len(p.jet_cells), flank=row.get("flank_deg"),
                pile=row.get("pile"), R=R, summit_flank=summit, hits_per_step=eng.speed_cap_hits() / eng.step_count,
                series=series)


def main(argv: list[str]) -> None:
    if argv and argv[0] == "--unchecked":
        import ca_river.model.scene as scene_module

        scene_module._check_resolvable = lambda scene: None
        argv = argv[1:]
    by_name = {c[0]: c for c in S.CASES}
    with open(argv[0], "a", encoding="utf-8") as fh:
        for spec in argv[1:]:
            if spec in by_name:
                args = by_name[spec]
            else:
                name, pour, relax, sets = spec.split("|")
                args = (name, sets.split(), float(pour), float(relax))
            t0 = time.time()
            out = run(*args)
            out["wall_s"] = time.time() - t0
            fh.write(json.dumps(out) + "\n")
            fh.flush()
            print(out["case"], "flank", out["flank"], "hits/step", round(out["hits_per_step"], 2),
                  "shares", [s[3] for s in out["series"]][::2], flush=True)


if __name__ == "__main__":
    main(sys.argv[1:])
