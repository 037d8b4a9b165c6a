"""How far the jet's speed reaches down the small Hele-Shaw heap (issue 14, M3 with the lead).

docs/model.md, "Stage 1, session 6 (continued)". With M3's ``rules.impact_momentum`` (measured
negative and removed; commit bb79320 holds it) the grains land at restitution sqrt(2 g H)
(H = ``source.drop_height_cm``); M3 needs that speed to carry the flow down the heap. This
runs the ``hele_shaw`` scene (12 cm, F = 0.125 cm^3/s, the given
``--set`` keys) with the engine to ``--t0`` and then, every 0.1 s to ``--t1``, bins the rolling
layer by its distance from the pour line down the cell: the mass-weighted mean speed (cm/s), the share of
the rolling mass faster than vmax, and the rolling volume per cm of heap.

Example::

    python experiments/hele_shaw_jet.py --t0 8 --t1 14 --set rules.deposition_per_s=13.545
    (on commit bb79320, M3: add --set rules.impact_momentum=true --set source.drop_height_cm=4)
"""

from __future__ import annotations

import argparse

import numpy as np

#: Bin edges, distance from the pour line down the cell (cm; negative: between it and the side wall).
EDGES_CM = (-0.5, 0.0, 0.25, 0.5, 1.0, 1.5, 2.0, 3.0)


def speed_profile(x_cm: np.ndarray, mobile: np.ndarray, speed: np.ndarray, vmax: float,
                  edges_cm=EDGES_CM) -> dict:
    """Per distance bin: the rolling mass, its mass-weighted mean speed, and its share faster than ``vmax``.

    ``x_cm`` is each lattice row's signed distance from the pour line (length nx), ``mobile`` and
    ``speed`` are (nx, ny) arrays (speed in any unit, ``vmax`` in the same one).

    Examples
    --------
    >>> x = np.array([0.05, 0.15, 0.35]); m = np.array([[2.0], [2.0], [1.0]])
    >>> v = np.array([[30.0], [10.0], [5.0]])
    >>> p = speed_profile(x, m, v, 22.6, edges_cm=(0.0, 0.25, 0.5))
    >>> p["mass"].tolist(), p["speed"].tolist(), p["fast"].tolist()
    ([4.0, 1.0], [20.0, 5.0], [0.5, 0.0])
    """
    edges = np.asarray(edges_cm)
    row = np.digitize(np.asarray(x_cm), edges) - 1
    mass, moment, fast = (np.zeros(len(edges) - 1) for _ in range(3))
    for b in range(len(edges) - 1):
        sel = row == b
        mass[b] = mobile[sel].sum()
        moment[b] = (mobile[sel] * speed[sel]).sum()
        fast[b] = mobile[sel][speed[sel] > vmax].sum()
    safe = np.where(mass > 0, mass, 1.0)
    return {"mass": mass, "speed": moment / safe, "fast": fast / safe}


def measure(t0_s: float, t1_s: float, seed: int, sets: list[str]) -> dict:
    """The mean :func:`speed_profile` of the F = 0.125 heap over ``t0_s``..``t1_s`` (rolling volume per cm)."""
    from ca_river.model.params import VEL_ONE
    from hele_shaw_toe import small_heap   # its neighbour in experiments/ (the script's folder is on sys.path)

    scene, p, eng = small_heap(t0_s, seed, sets)
    cm_per_vel = p.dx_cm / p.dt_s / VEL_ONE
    x_cm = (np.arange(p.nx) + 0.5) * p.dx_cm - scene["boundary"]["pour_at_cm"]
    profiles = []
    while eng.step_count * p.dt_s < t1_s:
        st = eng.state()
        speed = np.hypot(st["vel_x"], st["vel_y"]) * cm_per_vel
        profiles.append(speed_profile(x_cm, st["mobile"] * p.quanta_volume_cm3, speed, p.vmax_cm_s))
        eng.advance(int(round(0.1 / p.dt_s)))
    widths = np.diff(EDGES_CM)
    mean = {k: np.mean([q[k] for q in profiles], axis=0) for k in ("mass", "speed", "fast")}
    return {"samples": len(profiles), "volume_per_cm": mean["mass"] / widths, "speed_cm_s": mean["speed"],
            "fast_share": mean["fast"], "landing_cm_s": p.salt_speed_cm_s if _lands_moving(p) else 0.0}


def _lands_moving(p) -> bool:
    """Whether the jet's grains land with a speed (saltation's flight counter or its stirred jet
    cells, ``rules.impact_zone``, or M3's ``rules.impact_momentum`` where the code has it: commit
    bb79320 holds it)."""
    return bool(p.saltation or p.impact_zone or getattr(p, "impact", False))


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--t0", type=float, default=8.0, help="start (s)")
    parser.add_argument("--t1", type=float, default=14.0, help="end (s)")
    parser.add_argument("--seed", type=int, default=1)
    parser.add_argument("--set", action="append", default=[], metavar="KEY=VALUE")
    args = parser.parse_args(argv)
    res = measure(args.t0, args.t1, args.seed, args.set)
    bins = [f"{a:g}-{b:g}" for a, b in zip(EDGES_CM[:-1], EDGES_CM[1:])]
    print(f"landing speed {res['landing_cm_s']:.1f} cm/s, {res['samples']} samples; by distance from the pour line (cm):")
    for name, key, fmt in (("speed (cm/s)", "speed_cm_s", "{:.1f}"), ("share > vmax", "fast_share", "{:.2f}"),
                           ("rolling cm^3/cm", "volume_per_cm", "{:.4f}")):
        print(f"  {name:16s} " + "  ".join(f"{b}: {fmt.format(v)}" for b, v in zip(bins, res[key])))


if __name__ == "__main__":
    main()
