"""``ca-river experiment segregation --pile`` (issue 18 on the open pile): the share profile on a
planted pile, and the experiment's tables from two tiny piles."""

import csv
import json
import math

import numpy as np

from ca_river.experiments.segregation_pile import PILE_COLUMNS, run_segregation_pile, share_profiles
from ca_river.model.params import make_params
from ca_river.model.scene import resolve_scene
from ca_river.observe.segregation import distance_cm


class _PlantedRun:
    """Stands in for a RunDir: its snapshots only."""

    def __init__(self, paths):
        self.paths = paths

    def snapshots(self):
        return self.paths


def test_a_coarse_foot_ring_reads_as_coarse_foot_and_fine_top(tmp_path):
    scene = resolve_scene({"lattice": {"size_cm": 4.0}, "grains": {"two_sizes": True}})
    p = make_params(scene)
    dist = distance_cm(scene, p)
    paths = []
    for k, (t, radius) in enumerate([(1.0, 1.5), (5.0, 1.7), (9.0, 1.8)]):
        active = np.where(dist < radius, 0.04, 0.0)
        # coarse in the outer fifth of the footprint, half coarse in the middle, fine at the top
        coarse = np.where(dist > 0.8 * radius, active, np.where(dist > 0.3 * radius, active / 2, 0.0))
        path = tmp_path / f"snap_{k}.npz"
        np.savez(path, time_s=np.array(t), active_cm=active, active_coarse_cm=coarse)
        paths.append(path)
    time_s, radius_cm = np.array([0.0, 1.0, 5.0, 9.0]), np.array([0.0, 1.5, 1.7, 1.8])
    profile, quarters = share_profiles(_PlantedRun(paths), scene, time_s, radius_cm)
    assert quarters["share_top_early"] == 0.0 and quarters["share_top_late"] == 0.0
    assert quarters["share_foot_early"] > 0.6 and quarters["share_foot_late"] > 0.6
    by_d = {round(row["d_over_radius"], 3): row for row in profile}
    assert by_d[0.125]["share_late"] == 0.0 and by_d[0.525]["share_late"] == 0.5
    assert by_d[0.925]["share_early"] == 1.0 and math.isnan(by_d[1.175]["share_late"])   # bare floor
    # the middle snapshot (t = 5 of 9) is neither early nor late: only one snapshot each
    assert by_d[0.525]["share_early"] == 0.5


def test_the_pile_experiment_writes_its_tables_and_figure(tmp_path):
    rows = run_segregation_pile(tmp_path, shares=(0.5,), duration_s=4.0, size_cm=3.0, snapshot_every_s=1.0,
                                overrides=["observe.river_window_s=2"], progress=False)
    with open(tmp_path / "segregation_pile.csv", newline="") as fh:
        table = list(csv.DictReader(fh))
    assert list(table[0]) == PILE_COLUMNS and [r["case"] for r in table] == ["single", "coarse_0.5"]
    single, two = table
    assert single["share_foot_late"] == "" and 0.0 <= float(two["share_foot_late"]) <= 1.0
    for back, row in zip(table, rows):
        river = json.loads((tmp_path / f"pile_{back['case']}_s3" / "summary.json").read_text())["river"]
        # the table's r1 is the run's own (the classifier recomputed from its time series)
        assert (back["r1_cm"] == "") == (river["r1_cm"] is None)
        shares = sum(row[f"{name}_share"] for name in ("unstable", "continuous", "intermittent"))
        assert abs(shares - 1.0) < 1e-9
    with open(tmp_path / "segregation_pile_profile.csv", newline="") as fh:
        profile = list(csv.DictReader(fh))
    assert profile and {r["case"] for r in profile} == {"coarse_0.5"}
    assert (tmp_path / "segregation_pile_by_radius.csv").stat().st_size > 0
    assert (tmp_path / "segregation_pile.png").stat().st_size > 5000
