"""Exact mass balance on every boundary, and the boundaries' own promises."""

import numpy as np
import pytest

from conftest import SMALL, build, steps_for


@pytest.mark.parametrize("kind", ["box", "bci", "bcii"])
def test_mass_balance_is_exact_over_thousands_of_steps(kind):
    sets = SMALL + [f"boundary.kind={kind}", "boundary.radius_cm=1.2", "source.flux_cm3_s=1.0"]
    eng = build(sets)
    eng.advance(3000)
    bal = eng.mass_balance()
    assert bal["injected"] > 0
    assert bal["residual"] == 0
    st = eng.state()
    assert st["static"].min() >= 0 and st["mobile"].min() >= 0
    if kind != "bcii":
        assert bal["outflow"] == 0


def test_open_table_counts_what_falls_off():
    # a small table and a long pour: the pile reaches the edge and mass leaves
    eng = build(["lattice.size_cm=1.6", "source.flux_cm3_s=2.0"])
    eng.advance(6000)
    bal = eng.mass_balance()
    assert bal["outflow"] > 0
    assert bal["residual"] == 0


def test_cylinder_wall_keeps_all_mass_and_nothing_enters_it():
    eng = build(SMALL + ["boundary.kind=bci", "boundary.radius_cm=0.8", "source.flux_cm3_s=2.0"])
    eng.advance(6000)
    bal = eng.mass_balance()
    st = eng.state()
    wall = eng.p.wall.astype(bool)
    assert bal["outflow"] == 0 and bal["residual"] == 0
    assert st["static"][wall].sum() == 0 and st["mobile"][wall].sum() == 0
    # the cylinder is full to its wall: mass lies against it
    inside_ring = (~wall) & np.roll(wall, 1, axis=0)
    assert st["static"][inside_ring].min() > 0
