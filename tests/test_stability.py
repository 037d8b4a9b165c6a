"""The stability table (issue 15): a sample of its cases, each ok (every invariant and physical check holds) or refused.

The whole table (``ca-river experiment stability``, docs/stability.csv) compiles the engine
once per case, about 25 s each on the shared 2-core machine; this runs one case of each
kind: the model, an ablation preset, a closed boundary, a Hele-Shaw cell, a stiff corner and
three refusals; and the speed-cap failure and where no cone is expected.
"""

import pytest

from ca_river.experiments.stability import CASES, run_case

SAMPLE = ["the model (defaults)", "preset no_hysteresis", "boundary box", "boundary hele_shaw",
          "erosion 1e4 /s + relax 10 + noise 5", "run-out 0.001 cm (refused: issue 15)",
          "quanta per cell 65536 (refused: range; it overflowed)", "jet radius 100 cm (refused: wider than the table)"]
BY_NAME = {c[0]: c for c in CASES}


@pytest.mark.parametrize("name", SAMPLE)
def test_case_is_ok_or_refused(name):
    row = run_case(*BY_NAME[name])
    if "refused" in name:
        assert row["outcome"] == "refused"
        assert row["message"].endswith(".") and "\n" not in row["message"]
        return
    assert row["outcome"] == "ok", row["message"]
    assert row["no_negative_layer"] and row["finite"] and row["in_courant"] and row["static_slope_ok"]
    assert row["outflow_ok"] and row["mass_residual_cm3"] == 0
    if row["boundary"] != "hele_shaw":
        assert row["pile"] and row["flank_ok"]


def test_wrong_row_names_its_failed_check():
    """A case whose flank falls outside its band is ``wrong`` and says so (the verdict can fail)."""
    from ca_river.experiments.stability import _verdict

    row = {"no_negative_layer": True, "finite": True, "in_courant": True, "static_slope_ok": True,
           "flank_ok": False, "flank_deg": 12.0, "outflow_ok": True, "mass_residual_cm3": 0.0}
    _verdict(row)
    assert row["outcome"] == "wrong" and "flank at 12.0 deg" in row["message"]


def test_a_case_whose_speed_cap_binds_fails_with_its_sentence():
    """The shortest run-out (0.016 cm, flux 0.01) with the flight counter (rules.impact_zone = false): the
    run-time speed-cap check stops it (as the runner would, exit 3). On the model, whose stirred jet
    cells launch no flying film, the same case holds every check (docs/model.md, session 7)."""
    name, sets, pour_s, relax_s = BY_NAME["run-out 0.016 cm, flux 0.01 (shortest accepted)"]
    row = run_case(name, sets + ["rules.impact_zone=false"], pour_s, relax_s)
    assert row["outcome"] == "failed" and row["max_cap_share"] > 0.05
    assert row["message"].startswith("the speed cap held") and "material.runout_cm = 0.016" in row["message"]


def test_no_cone_is_expected_under_a_wide_jet_or_on_the_edge():
    """The flank window (0.3-0.8 of the footprint radius about the impact point) must lie off the jet and on the table."""
    from ca_river.experiments.stability import no_cone_because
    from ca_river.model.params import make_params
    from ca_river.model.scene import load_scene

    def why(*sets, radius=1.2, height=0.75):
        scene = load_scene("bcii", ["lattice.size_cm=3.2", *sets])[0]
        p = make_params(scene)
        return no_cone_because(scene, radius, height, p.stir_quanta * p.q_cm)

    assert why() == ""
    # the stirred jet cells' threshold (0.77 cm at saltation 2.4) as thick as the pile is high
    assert "as thick as the pile is high" in why("material.saltation_cm=2.4")
    assert why("material.saltation_cm=2.4", height=1.5) == ""
    assert why("material.saltation_cm=2.4", "rules.impact_zone=false") == ""   # the flight counter stirs nothing
    assert why("material.restitution=0") == ""    # no bounce, no stirred cells: the flank is checked
    assert "covers the flank window" in why("source.jet_radius_cm=1.5")
    assert "from the table's edge" in why("source.x_cm=1.6")
    assert why("source.x_cm=1.6", "boundary.kind=box") == ""     # a closed wall holds the pile: a cone against it


def test_stopping_the_pour_stops_the_jets_stirring_too():
    """The table pours, then lets the pile rest: the stirred jet cells (rules.impact_zone) must stop with the
    funnel. Until session 9 the harness cut only the injection, so the apex stayed stirred while the pile
    rested (run-out 0.1 cm at dx 0.05: a flank of 24.4 deg, 32.6 deg with the stirring stopped)."""
    from ca_river.model.params import make_params, stop_pouring_after
    from ca_river.model.scene import load_scene

    stirred = make_params(load_scene("bcii", ["lattice.size_cm=3.2"])[0])
    assert stirred.stir_until > 10**15                    # the funnel pours the whole run
    stop_pouring_after(stirred, 1234)
    assert stirred.pour_steps == 1234 and stirred.stir_until == 1234
    counter = make_params(load_scene("bcii", ["lattice.size_cm=3.2", "rules.impact_zone=false"])[0])
    stop_pouring_after(counter, 1234)
    assert counter.pour_steps == 1234 and counter.stir_until == 0   # no stirred cells: nothing to stop
