"""Exact mass balance on every boundary, and the boundaries' own promises."""

import numpy as np
import pytest

from conftest import SMALL, build, steps_for


@pytest.mark.parametrize("kind", ["box", "bci", "bcii", "hele_shaw"])
def test_mass_balance_is_exact_over_thousands_of_steps(kind):
    sets = SMALL + [f"boundary.kind={kind}", "boundary.radius_cm=1.2", "source.flux_cm3_s=1.0"]
    eng = build(sets)
    eng.advance(3000)
    bal = eng.mass_balance()
    assert bal["injected"] > 0
    assert bal["residual"] == 0
    st = eng.state()
    assert st["static"].min() >= 0 and st["mobile"].min() >= 0
    if kind not in ("bcii", "hele_shaw"):
        assert bal["outflow"] == 0


def test_hele_shaw_loses_mass_only_at_its_open_far_end():
    # a short cell and a long pour: the heap fills it against the side wall and spills
    # over the far end; the side wall and the plates hold everything else
    eng = build(["boundary.kind=hele_shaw", "lattice.size_cm=1.6", "boundary.gap_cm=0.4",
                 "boundary.pour_at_cm=0.3", "source.flux_cm3_s=0.5", "observe.river=false"])
    eng.advance(6000)
    bal = eng.mass_balance()
    st = eng.state()
    assert st["static"].shape == (16, 4)
    assert bal["outflow"] > 0 and bal["residual"] == 0
    # the heap leans on the side wall: tallest there, falling towards the open end
    profile = st["static"].mean(axis=1)
    assert profile[0] > profile[-1] and profile[:3].mean() > profile[-3:].mean()
    # nothing distinguishes one plate from the other: along the heap, the cells on the two plates
    # stand alike up to the quenched noise of Phi0 (a bounce across the gap once left one plate
    # 315 quanta higher). Measured: 73 quanta on a 1900-quanta heap; the sign flips with the
    # seed and with run.mirror (session 8). The middle of the gap may stand lower than both.
    heap = st["static"][:8].astype(float)
    assert abs((heap[:, 0] - heap[:, -1]).mean()) < 0.05 * heap.mean()
    assert abs((heap[:, 1] - heap[:, -2]).mean()) < 0.05 * heap.mean()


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
