"""Property (issue 15): every scene the loader accepts, drawn across the key space, keeps the run's invariants.

Each example is a scene on a small lattice (16-24 cells a side) with keys drawn over their
ranges (log-uniform where a range spans decades); a scene the loader refuses is skipped
(refusing it is a right answer), an accepted one runs 240 steps on the engine and its state
is checked with :func:`ca_river.running.invariants.check_state` every 60 steps.

The stiff corner gets its share of the draws: half the run-outs are drawn below 0.05 cm
(where the top speed vmax nears material.stop_speed_cm_s), a third of the Courant numbers are
1 (another third at least 0.5), a third of the stop speeds the default 4.4 cm/s (a third the
smallest accepted, 0.3 cm/s since session 6, which refuses 0 and inertia above 30), and a third
of the fluxes zero (the others log-uniform over the range or above 0.1 cm^3/s). Drawn uniformly over the ranges (the
first version of this test), 12 examples never reached the negative rolling layer; drawn so,
with the stop-speed floor uncapped (friction.bounded) and the run-out refusal removed, the
test fails on it (docs/model.md, 'Stiff and extreme scenes (issue 15)').
"""

import math

from hypothesis import HealthCheck, Phase, given, settings
from hypothesis import strategies as st

from ca_river.errors import SceneError
from ca_river.model.engine import Engine, init_taichi
from ca_river.model.params import make_params
from ca_river.model.scene import resolve_scene
from ca_river.running.invariants import check_state


def log_uniform(lo, hi):
    return st.floats(math.log10(lo), math.log10(hi)).map(lambda e: 10.0 ** e)


@st.composite
def scenes(draw):
    dx = draw(st.sampled_from([0.05, 0.1, 0.2]))
    cells = draw(st.integers(16, 24))
    rest = draw(st.floats(20.0, 80.0))     # below 20 deg refused (issue 15, session 6)
    kind = draw(st.sampled_from(["bcii", "bci", "box"]))
    doc = {
        "lattice": {"dx_cm": dx, "size_cm": round(cells * dx, 6)},
        "source": {"flux_cm3_s": draw(st.one_of(log_uniform(1e-4, 100.0), log_uniform(1e-4, 0.05), st.just(0.0))),
                   "drop_height_cm": draw(st.floats(0.0, 100.0)), "jet_radius_cm": draw(log_uniform(1e-3, 0.4))},
        "material": {"rest_angle_deg": rest, "stop_angle_deg": draw(st.floats(1.0, rest)),
                     "runout_cm": draw(st.one_of(log_uniform(1e-3, 0.05), log_uniform(0.05, 100.0))), "saltation_cm": draw(log_uniform(1e-3, 30.0)),
                     "restitution": draw(st.floats(0.0, 1.0)), "h_stop_cm": draw(log_uniform(1e-3, 10.0)),
                     "stop_speed_cm_s": draw(st.one_of(st.just(0.3), st.just(4.4), log_uniform(0.3, 100.0)))},
        "boundary": {"kind": kind, "radius_cm": round(cells * dx / 2, 6)},
        "rules": {"random": draw(st.booleans()), "directional": draw(st.booleans()), "thin_layer": draw(st.booleans()),
                  "thin_friction": draw(st.booleans()), "rest_static": draw(st.booleans()),
                  "saltation": draw(st.booleans()), "impact_zone": draw(st.booleans()),
                  "vector_gravity": draw(st.booleans()),
                  "flow_exponent": draw(st.sampled_from([1, 2])), "erosion_per_s": draw(st.floats(0.0, 500.0)),
                  "thick_cm": draw(st.sampled_from([0.0, 0.02, 1.0])), "inertia": draw(log_uniform(1e-2, 30.0)),
                  "quenched_noise_deg": draw(st.floats(0.0, 5.0)), "relax_deg": draw(st.floats(0.0, 10.0))},
        "numerics": {"courant": draw(st.one_of(st.just(1.0), st.floats(0.05, 1.0), st.floats(0.5, 1.0))), "quanta_per_cell": draw(st.sampled_from([8, 256, 4096])),
                     "skip_frozen": draw(st.booleans())},
        "run": {"seed": draw(st.integers(0, 2**31 - 1)), "duration_s": 60.0},
    }
    return doc


@settings(max_examples=12, deadline=None, derandomize=True, database=None,
          phases=[Phase.explicit, Phase.generate],   # no shrinking: a failure prints its scene at once
          suppress_health_check=[HealthCheck.too_slow, HealthCheck.filter_too_much])
@given(scenes())
def test_accepted_scenes_keep_their_invariants(doc):
    try:
        scene = resolve_scene(doc)
    except SceneError:
        return                       # refused up front with one sentence: a right answer
    p = make_params(scene)
    init_taichi("cpu")
    eng = Engine(p)
    for _ in range(4):
        eng.advance(60)
        check_state(scene, p, eng.state(), eng.step_count * p.dt_s, eng.counters())
