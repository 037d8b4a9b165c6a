"""The fast cases of the stability table: each ends ok (finite, exact mass, no slope above Phi0) or refused."""

import pytest

from ca_river.experiments.stability import CASES, run_case

FAST = [c for c in CASES if "8192" not in c[0] and "10^7" not in c[0]]


@pytest.mark.parametrize("name,sets,pour,relax", FAST, ids=[c[0] for c in FAST])
def test_extreme_case_is_ok_or_refused(name, sets, pour, relax):
    row = run_case(name, sets, pour, relax)
    if row["outcome"] == "refused":
        assert row["message"].endswith(".") and "\n" not in row["message"]
        assert any(word in name for word in ("range", "Phi1 > Phi0", "negative", "too big", "refused"))
    else:
        assert row["finite"]
        assert row["mass_residual_cm3"] == 0
        assert row["above_rest_cells"] == 0
