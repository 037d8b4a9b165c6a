"""The numpy reference steps bit for bit as the Taichi kernel does: on the model (the
defaults), on every rule preset (its ablations), on every boundary, and with each optional
term switched off, from grown piles and from random states.

Each test copies an engine's state and counters into a :class:`ReferenceStepper`, then
steps both one step at a time and asserts that every field and both counters agree
after every step. On a mismatch the message names the first pass whose scratch differs.
"""

import numpy as np
import pytest

from ca_river import data
from ca_river.model.reference import ReferenceStepper, isqrt
from conftest import build

BASE = ["lattice.size_cm=2.4", "source.flux_cm3_s=0.8"]
HELE_SHAW = ["boundary.kind=hele_shaw", "lattice.size_cm=3", "boundary.gap_cm=0.5", "source.flux_cm3_s=0.8",
             "material.saltation_cm=0",   # as the built-in scene: the grains land on the heap's top
             "observe.river=false"]

#: grains.two_sizes (issue 18), with a coarse share that leaves both species plenty to move.
TWO_SIZES = ["grains.two_sizes=true", "grains.coarse_share=0.4"]

#: The scenes both tests step, each compiled once: an engine freed by one test leaves its
#: compiled core to the next engine of the same scene (ca_river.model.pool).
SCENES = {
    "bcii_model": ["lattice.size_cm=3", "source.flux_cm3_s=1.0"],
    "bcii_mirrored": ["lattice.size_cm=3", "source.flux_cm3_s=1.0", "run.mirror=true"],
    # a step shorter than rules.heading_time_s: the heading keeps part of itself (terms/transport.py)
    "bcii_courant_quarter": ["lattice.size_cm=3", "source.flux_cm3_s=1.0", "numerics.courant=0.25"],
    "bci_floor_rounding": BASE + ["boundary.kind=bci", "boundary.radius_cm=1", "rules.random=false"],
    "box_bare": BASE + ["boundary.kind=box", "rules.directional=false", "rules.thin_friction=false",
                        "rules.rest_static=false", "rules.deposition_per_s=0"],
    **{f"preset_{name}": BASE + [f"rules.preset={name}"] for name in data.names("rules")},
    "no_river_terms": BASE + ["rules.vector_gravity=false", "rules.flow_exponent=1", "rules.thick_cm=0",
                              "rules.erosion_per_s=0"],
    "erosion_without_thick": BASE + ["rules.thick_cm=0"],
    # terms/source.py: the stirred jet cells instead of the flight counter (the candidate default, session 7)
    "bcii_impact_zone": ["lattice.size_cm=3", "source.flux_cm3_s=1.0", "rules.impact_zone=true"],
    "no_saltation_no_noise": BASE + ["rules.saltation=false", "rules.quenched_noise_deg=0"],
    "hele_shaw": HELE_SHAW,
    "hele_shaw_wall_friction": HELE_SHAW + ["boundary.wall_friction=0.5"],
    "hele_shaw_deposition": HELE_SHAW + ["rules.deposition_per_s=45.155"],   # terms/deposition.py (research)
    "hele_shaw_deposition_constant": HELE_SHAW + ["rules.deposition_per_s=13.545", "rules.deposition_deficit=false"],
    "hele_shaw_deposition_confined": HELE_SHAW + ["rules.deposition_per_s=45.155", "rules.deposition_confined=true",
                                                  "rules.deposition_side_cm=0.004"],
    "bcii_deposition_confined": ["lattice.size_cm=3", "source.flux_cm3_s=1.0", "rules.deposition_per_s=45.155",
                                 "rules.deposition_confined=true"],
    # random states only: flying layers pass vmax (on a grown heap no grain is in flight at step 400)
    "hele_shaw_wall_friction_saltation": HELE_SHAW + ["boundary.wall_friction=0.5", "material.saltation_cm=0.6",
                                                      "rules.impact_zone=false"],
    "hele_shaw_two_sizes": HELE_SHAW + TWO_SIZES + ["grains.sieve_cm=0.02"],
    # random states only: flying layers pass vmax; walls, saltation, a layer always sorted
    "hele_shaw_two_sizes_saltation": HELE_SHAW + TWO_SIZES + ["grains.sieve_cm=0.02", "material.saltation_cm=0.6",
                                                             "rules.impact_zone=false"],
    # the funnel stops at step 420 of the window 400-450 (dt 2.21 ms), and with it the jet's stirring
    "bcii_pour_stops": ["lattice.size_cm=3", "source.flux_cm3_s=1.0", "source.pour_s=0.93", "rules.impact_zone=true"],
    # the stirred jet cells in the Hele-Shaw cell (its line source across the gap)
    "hele_shaw_impact_zone": HELE_SHAW + ["material.saltation_cm=0.6", "rules.impact_zone=true"],
    "bci_two_sizes_sorted": BASE + TWO_SIZES + ["boundary.kind=bci", "boundary.radius_cm=1",
                                                "grains.sieve_cm=0", "grains.coarse_share=0.7"],
}
GROWN_PILE_SCENES = [name for name in SCENES if name not in ("hele_shaw_wall_friction_saltation",
                                                              "hele_shaw_two_sizes_saltation", "bci_two_sizes_sorted")]
#: The scenes stepped from random states too.
RANDOM_STATE_SCENES = ["bcii_model", "bcii_courant_quarter", "bci_floor_rounding", "box_bare", "hele_shaw_wall_friction_saltation",
                       "no_river_terms", "preset_wide_saltation", "hele_shaw_two_sizes_saltation",
                       "bci_two_sizes_sorted", "hele_shaw_deposition_confined",
                       "bcii_deposition_confined", "bcii_impact_zone"]

#: The engine's scratch fields, in the order the passes write them.
_PASSES = [("static2", "1 exchange"), ("mobile2", "1 exchange"), ("surf", "1 exchange"),
           ("vel2_x", "2 motion"), ("vel2_y", "2 motion"), ("send", "2 motion")]


def _attach(eng):
    """A reference holding a copy of the engine's state, counters and step count."""
    ref = ReferenceStepper(eng.p)
    ref.load_state(eng.state())
    ref.set_counters(*eng.counters())
    ref.set_speed_cap_hits(eng.speed_cap_hits())
    ref.step_count = eng.step_count
    if eng.use_species:
        ref.set_coarse_counters(*eng.coarse_counters())
    return ref


def _first_difference(eng, ref):
    for name, where in _PASSES:
        if not np.array_equal(getattr(eng, name).to_numpy(), ref.scratch[name]):
            return f"pass {where} ({name})"
    return "pass 3 gather or 4 source"


def _step_both_and_compare(eng, ref, steps):
    """Step both ``steps`` times; assert equality after each; return (static fell, static rose)."""
    fell = rose = False
    for n in range(steps):
        before = ref.static.copy()
        eng.advance(1)
        ref.advance(1)
        a, b = eng.state(), ref.state()
        assert a.keys() == b.keys()
        bad = [k for k in a if a[k].dtype != b[k].dtype or not np.array_equal(a[k], b[k])]
        assert not bad, f"step {eng.step_count - 1} (+{n}): {bad} differ; first in {_first_difference(eng, ref)}"
        assert eng.counters() == ref.counters(), f"step {eng.step_count - 1}: counters differ"
        if eng.use_species:
            assert eng.coarse_counters() == ref.coarse_counters(), f"step {eng.step_count - 1}: coarse counters differ"
        assert eng.speed_cap_hits() == ref.speed_cap_hits(), f"step {eng.step_count - 1}: speed-cap hits differ"
        assert eng.step_count == ref.step_count
        fell |= bool((ref.static < before).any())
        rose |= bool((ref.static > before).any())
    return fell, rose


#: Scenes in which nothing can settle in the window: every grain is still in flight (30 cm).
ALL_IN_FLIGHT = {"preset_wide_saltation"}


@pytest.mark.parametrize("name", GROWN_PILE_SCENES)
def test_reference_matches_engine_on_a_grown_pile(name):
    eng = build(SCENES[name])
    eng.advance(400)
    st = eng.state()
    assert st["mobile"].sum() > 0 and (st["vel_x"] != 0).any()
    if eng.use_flight:
        assert st["flight"].max() > 0
    ref = _attach(eng)
    assert ref.mass_balance() == eng.mass_balance()
    _, rose = _step_both_and_compare(eng, ref, 50)
    if name in ALL_IN_FLIGHT:
        assert st["static"].sum() == 0 and not rose    # the random states test its settling
    else:
        assert st["static"].sum() > 0
        assert rose, "the window should see mass settle (a growing pile's ground does not fail: the random states test that)"


def _random_state(p, rng):
    """A busy state: a rough cone near Phi0 with spikes, mobile mass everywhere, fast and slow, flying."""
    n, shape = p.nx, (p.nx, p.ny)
    ii, jj = np.meshgrid(np.arange(p.nx), np.arange(p.ny), indexing="ij")
    r = np.hypot(ii - (p.nx - 1) / 2, jj - (p.ny - 1) / 2)
    if p.boundary == "hele_shaw":   # a heap against the side wall whose toe reaches the open end
        r = ii - 0.5 * n
    per_cell = p.rest_slope // 65536                        # quanta of drop per cell at Phi0
    static = np.maximum(per_cell * (n / 2 - r), 0) + rng.integers(-per_cell // 2, per_cell // 2, shape)
    spikes = rng.random(shape) < 0.05
    static = np.where(spikes, static + rng.integers(2 * per_cell, 8 * per_cell, shape), static)
    static = np.maximum(static, 0).astype(np.int64)
    mobile = np.where(rng.random(shape) < 0.6, rng.integers(1, 2 * per_cell, shape), 0)
    slow = rng.random(shape) < 0.35
    speed = np.where(slow, rng.integers(0, max(p.stop_speed, 1), shape), rng.integers(0, p.vmax, shape))
    angle = rng.uniform(0, 2 * np.pi, shape)
    state = {"static": static, "mobile": mobile,
             "vel_x": np.rint(speed * np.cos(angle)).astype(np.int64),
             "vel_y": np.rint(speed * np.sin(angle)).astype(np.int64)}
    if p.saltation:
        state["flight"] = np.where(rng.random(shape) < 0.3, rng.integers(1, p.flight_steps + 1, shape), 0)
    if p.two_sizes:   # any coarse content the bounds allow (0 <= coarse <= layer, active layer, substrate)
        active = np.minimum(static, p.active_quanta)
        state["mobile_c"] = rng.integers(0, mobile + 1)
        state["active_c"] = rng.integers(0, active + 1)
        state["sub_c"] = rng.integers(0, static - active + 1)
    if p.wall is not None:
        for key in state:
            state[key] = np.where(p.wall != 0, 0, state[key])
    return {k: v.astype(np.int32) for k, v in state.items()}


@pytest.mark.parametrize("name", RANDOM_STATE_SCENES)
def test_reference_matches_engine_from_a_random_state(name):
    eng = build(SCENES[name])
    p = eng.p
    state = _random_state(p, np.random.default_rng(20261212))
    eng.load_state(state)
    eng.set_counters(10**6, 0)
    eng.step_count = 123
    ref = _attach(eng)
    out_before = ref.counters()[1]
    fell, rose = _step_both_and_compare(eng, ref, 30)
    assert fell and rose, "the window should see both release and settling"
    assert ref.speed_cap_hits() > 0, "the window should see the speed cap bind (fast layers on steep spikes)"
    if p.boundary in ("bcii", "hele_shaw"):
        assert ref.counters()[1] > out_before, "mass should have left by the open edge"


def test_isqrt_is_exact():
    x = np.array([0, 1, 2, 3, 4, 15, 16, 17, 10**12, 10**18 - 1, 10**18, 2**62, -5], dtype=np.int64)
    r = isqrt(x)
    assert r[-1] == 0
    for xi, ri in zip(x[:-1].tolist(), r[:-1].tolist()):
        assert ri * ri <= xi < (ri + 1) * (ri + 1)
