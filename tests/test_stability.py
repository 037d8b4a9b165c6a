"""The stability table (issue 15): a sample of its cases, each ok (every invariant and physical check holds) or refused.

The whole table (``ca-river experiment stability``, docs/stability.csv) compiles the engine
once per case, about 25 s each on the shared 2-core machine; this runs one case of each
kind: the model, an ablation preset, a closed boundary, a Hele-Shaw cell, a stiff corner and
three refusals. (The table's wrong rows are listed in docs/model.md, not pinned here.)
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
