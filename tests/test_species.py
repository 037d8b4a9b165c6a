"""Two grain classes (``grains.two_sizes``, issue 18): compiled only when enabled, each species'
mass conserved exactly, every coarse count within its layer, and a coarse share of 0 gives
the single-size model's bits. (The engine against the numpy reference: tests/test_reference.py.)"""

import numpy as np
import pytest

from ca_river.model.terms import species
from conftest import build, steps_for

HELE_SHAW = ["boundary.kind=hele_shaw", "lattice.size_cm=3", "boundary.gap_cm=0.5", "source.flux_cm3_s=0.8",
             "material.saltation_cm=0", "observe.river=false"]
#: An open table with saltation: coarse and fine leave by the edge, and landing grains fly.
OPEN_TABLE = ["lattice.size_cm=2.4", "source.flux_cm3_s=0.8"]
TWO_SIZES = ["grains.two_sizes=true", "grains.coarse_share=0.4"]


def _assert_within_bounds(p, st):
    """0 <= coarse <= its layer: the rolling layer, the active layer min(h, La), the substrate below it."""
    active = np.minimum(st["static"], p.active_quanta)
    assert (st["mobile_c"] >= 0).all() and (st["mobile_c"] <= st["mobile"]).all()
    assert (st["active_c"] >= 0).all() and (st["active_c"] <= active).all()
    assert (st["sub_c"] >= 0).all() and (st["sub_c"] <= st["static"] - active).all()


def test_two_sizes_compile_only_when_enabled():
    single = build(HELE_SHAW)
    assert not single.use_species and not any(hasattr(single, f) for f in species.FIELDS + ("send_c",))
    assert "mobile_c" not in single.state() and "coarse_residual" not in single.mass_balance()
    assert build(HELE_SHAW + TWO_SIZES).use_species


@pytest.mark.parametrize("sets", [HELE_SHAW, OPEN_TABLE], ids=["hele_shaw", "open_table"])
def test_each_species_is_conserved_exactly_and_every_count_stays_in_its_layer(sets):
    eng = build(sets + TWO_SIZES)
    for _ in range(4):
        eng.advance(steps_for(eng, 1.5))
        balance = eng.mass_balance()
        assert balance["residual"] == 0 and balance["coarse_residual"] == 0, balance
        _assert_within_bounds(eng.p, eng.state())
    st = eng.state()
    coarse = sum(int(st[f].sum()) for f in species.FIELDS)
    total = int(st["static"].sum() + st["mobile"].sum())
    assert 0 < coarse < total, "both species on the lattice"
    assert balance["coarse_outflow"] > 0 and balance["outflow"] > balance["coarse_outflow"], \
        "both species leave by the open end"
    # the funnel pours the scene's coarse share (to within one quantum per jet cell and step)
    assert abs(balance["coarse_injected"] / balance["injected"] - 0.4) < 0.01


def test_a_coarse_share_of_zero_gives_the_single_size_bits():
    single = build(HELE_SHAW)
    two = build(HELE_SHAW + ["grains.two_sizes=true", "grains.coarse_share=0"])
    for _ in range(3):
        single.advance(steps_for(single, 1.0))
        two.advance(steps_for(two, 1.0))
        a, b = single.state(), two.state()
        for key in a:
            assert np.array_equal(a[key], b[key]), key
        for key in species.FIELDS:
            assert not b[key].any(), key
    assert single.counters() == two.counters() and single.counters()[1] > 0
