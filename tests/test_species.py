"""Two grain classes (``grains.two_sizes``, issue 18): compiled only when enabled, each species'
mass conserved exactly, every coarse count within its layer, and a coarse share of 0 gives
the single-size model's bits. (The engine against the numpy reference: tests/test_reference.py.)"""

import numpy as np
import pytest

from ca_river.model.terms import species
from conftest import build, steps_for

HELE_SHAW = ["boundary.kind=hele_shaw", "lattice.size_cm=3", "boundary.gap_cm=0.5", "source.flux_cm3_s=0.8",
             "material.saltation_cm=0", "observe.river=false"]
#: An open table with saltation: coarse and fine leave by the edge, and landing grains bounce off the stirred jet cells.
OPEN_TABLE = ["lattice.size_cm=2.4", "source.flux_cm3_s=0.8"]
TWO_SIZES = ["grains.two_sizes=true", "grains.coarse_share=0.4", "grains.sieve_cm=0.02"]   # as test_reference: shared cores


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


def test_a_two_size_run_writes_the_species_fields_and_the_segregation_profile(tmp_path):
    from ca_river.model.scene import load_scene
    from ca_river.running.io import read_npz
    from ca_river.running.rundir import RunDir
    from ca_river.running.runner import run_scene

    scene, _ = load_scene("hele_shaw", HELE_SHAW + TWO_SIZES + ["run.duration_s=1.0", "run.snapshot_every_s=0.5"])
    run_scene(scene, tmp_path, progress=False)   # the session's Taichi settings (no restart)
    snap = read_npz(RunDir(tmp_path).snapshots()[-1])
    for key in ("mobile_coarse_cm", "active_coarse_cm", "sub_coarse_cm", "active_cm"):
        assert snap[key].shape == snap["static_cm"].shape, key
    assert (snap["active_coarse_cm"] <= snap["active_cm"] + 1e-6).all() and snap["active_coarse_cm"].sum() > 0
    header = (tmp_path / "timeseries.csv").read_text().splitlines()[0].split(",")
    assert {"coarse_surface_share", "coarse_share_near", "coarse_share_far", "coarse_mobile_share"} <= set(header)
    profile = (tmp_path / "segregation_profile.csv").read_text().splitlines()
    assert profile[0] == "distance_cm,coarse_surface_share" and len(profile) == 1 + scene_cells(scene)


def scene_cells(scene):
    return round(scene["lattice"]["size_cm"] / scene["lattice"]["dx_cm"])


def test_the_cut_keeps_alternating_deposits_and_loses_eroded_ones():
    from ca_river.observe.segregation import cut_history

    times = np.arange(1.0, 5.0)
    heights = np.array([[0.25], [0.5], [0.75], [0.625]])   # three layers laid, then half the third eroded
    shares = np.array([[0.0], [1.0], [0.0], [0.5]])
    share_cut, time_cut = cut_history(times, heights, shares, 0.125)
    assert np.array_equal(share_cut[0], [0.0, 0.0, 1.0, 1.0, 0.0, np.nan, np.nan], equal_nan=True)
    assert np.array_equal(time_cut[0], [1.0, 1.0, 2.0, 2.0, 3.0, np.nan, np.nan], equal_nan=True)


def test_roughness_is_zero_on_a_plane_and_the_rms_of_a_sawtooth():
    from ca_river.experiments.segregation import roughness_mm

    x = np.arange(60) * 0.1
    assert np.nanmax(roughness_mm(5.0 - 0.7 * x, 0.1)) < 1e-9
    bumpy = 5.0 - 0.7 * x + np.where(np.arange(60) % 2 == 0, 0.01, -0.01)   # +-0.1 mm about the plane
    rough = roughness_mm(bumpy, 0.1)
    assert np.nanmin(rough) > 0.09 and np.nanmax(rough) < 0.11


def test_a_resumed_two_size_run_keeps_the_coarse_balance(tmp_path):
    from ca_river.model.scene import load_scene
    from ca_river.running.rundir import RunDir
    from ca_river.running.runner import _Run, run_scene

    scene, _ = load_scene("hele_shaw", HELE_SHAW + TWO_SIZES + ["run.duration_s=2.0", "run.snapshot_every_s=1.0"])
    whole = run_scene(scene, tmp_path / "whole", progress=False)
    part = _Run(scene, tmp_path / "part", "cpu", None, False, False)
    part.record()
    part.engine.advance(450)            # a whole number of samples, then a checkpoint as an interrupted run leaves
    part.step = part.engine.step_count
    part.record()
    part.checkpoint()
    resumed = _Run(scene, tmp_path / "part", "cpu", None, False, False)
    resumed.restore(RunDir(tmp_path / "part").checkpoint())
    done = resumed.execute()
    assert done["mass"]["quanta"] == whole["mass"]["quanta"]
    assert done["mass"]["quanta"]["coarse_residual"] == 0 and done["mass"]["quanta"]["coarse_injected"] > 0


def test_a_pile_frame_colours_the_surface_by_its_coarse_share(tmp_path):
    # the top view of a two-size pile is tinted by the static surface's coarse share (a coarse
    # ring at the foot, fine above it, nothing off the pile), and the frame draws with it
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from ca_river.running.render import _species_top, render_frame

    n, dx = 60, 0.1
    ii, jj = np.meshgrid(np.arange(n), np.arange(n), indexing="ij")
    r = np.hypot(ii - (n - 1) / 2, jj - (n - 1) / 2) * dx
    static = np.clip(2.5 - r, 0.0, None).astype(np.float32)
    active = np.where(static > 0, 0.02, 0.0).astype(np.float32)
    coarse = np.where(r > 2.0, active, 0.0).astype(np.float32)        # coarse only near the foot
    snap = dict(static_cm=static, mobile_cm=np.zeros_like(static), time_s=1.0, dx_cm=dx,
                active_cm=active, active_coarse_cm=coarse)
    fig, ax = plt.subplots()
    _species_top(ax, snap, [-3, 3, -3, 3])
    share = ax.images[-1].get_array().T                                # imshow draws the transpose
    plt.close(fig)
    assert share.mask[static == 0].all() and not share.mask[static > 0].any()
    assert np.allclose(share[(r > 2.0) & (static > 0)], 1.0) and np.allclose(share[r < 2.0], 0.0)
    render_frame(snap, tmp_path / "two.png")
    assert (tmp_path / "two.png").stat().st_size > 10_000
