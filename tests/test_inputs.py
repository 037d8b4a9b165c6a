"""Bad input: one sentence naming the key, exit status 2, no traceback, nothing lost."""

import json

import pytest

from ca_river.errors import SceneError
from ca_river.model.scene import load_scene, parse_set, resolve_scene
from conftest import run_cli


BAD_SETS = [
    (["material.stop_angle_deg=40"], "stop_angle_deg"),
    (["source.flux_cm3_s=-0.1"], "source.flux_cm3_s"),
    (["source.colour=1"], "source.colour"),
    (["nonsense.key=1"], "nonsense"),
    (["lattice.dx_cm=abc"], "lattice.dx_cm"),
    (["run.seed=1.5"], "run.seed"),
    (["rules.random=1"], "rules.random"),
    (["material.rest_angle_deg=nan"], "material.rest_angle_deg"),
    (["lattice.size_cm=inf"], "lattice.size_cm"),
    (["boundary.kind=moon"], "boundary.kind"),
    (["rules.preset=nothing_here"], "rules.preset"),
    (["lattice.size_cm=4000", "lattice.dx_cm=0.01"], "lattice"),   # 400000^2 cells
    (["noequals"], "KEY=VALUE"),
    # generation 10: the pond deposition rate without the thin layer's friction flattened a pile to 27 deg
    (["rules.thin_friction=false"], "rules.deposition_per_s"),
    (["material.h_stop_cm=0"], "rules.deposition_per_s"),
]


@pytest.mark.parametrize("sets,named", BAD_SETS)
def test_bad_values_are_refused_with_one_sentence(sets, named):
    with pytest.raises(SceneError) as err:
        load_scene("bcii", sets)
    msg = str(err.value)
    assert named in msg and msg.endswith(".") and "\n" not in msg


def test_the_thin_layer_friction_ablation_runs_without_the_pond_deposition():
    scene, _ = load_scene("bcii", ["rules.thin_friction=false", "rules.deposition_per_s=0"])
    assert not scene["rules"]["thin_friction"]


def test_equal_angles_are_the_no_hysteresis_limit_and_allowed():
    scene = resolve_scene({"material": {"rest_angle_deg": 34.0, "stop_angle_deg": 34.0}})
    assert scene["material"]["stop_angle_deg"] == 34.0


def test_set_values_are_read_as_toml():
    assert parse_set("rules.random=false") == ("rules.random", False)
    assert parse_set("run.seed=7") == ("run.seed", 7)


@pytest.mark.parametrize("text,named", [
    ("[source\nflux_cm3_s = 1", "not valid TOML"),
    ("[source]\nflux = 1\n", "source.flux"),
    ("[source]\nflux_cm3_s = 'lots'\n", "source.flux_cm3_s"),
    ("source = 3\n", "source"),
])
def test_malformed_scene_files_exit_2_and_keep_the_folder(tmp_path, text, named):
    scene = tmp_path / "bad.toml"
    scene.write_text(text)
    out = tmp_path / "out"
    out.mkdir()
    keep = out / "keep.txt"
    keep.write_text("precious")
    res = run_cli("run", str(scene), "--out", str(out), "--quiet")
    assert res.returncode == 2
    assert "Traceback" not in res.stderr
    lines = [ln for ln in res.stderr.splitlines() if ln.startswith("ca-river: error:")]
    assert len(lines) == 1 and named in lines[0]
    assert keep.read_text() == "precious" and sorted(p.name for p in out.iterdir()) == ["keep.txt"]


def test_cli_refuses_a_bad_set_and_a_missing_scene(tmp_path):
    res = run_cli("run", "--set", "material.stop_angle_deg=37", "--out", str(tmp_path / "o"), "--quiet")
    assert res.returncode == 2 and "Traceback" not in res.stderr and "stop angle" in res.stderr
    res = run_cli("run", "no_such_scene", "--quiet")
    assert res.returncode == 2 and "built-in scenes" in res.stderr


def test_cli_run_writes_every_output_and_refuses_to_overwrite(tmp_path):
    out = tmp_path / "run"
    args = ["run", "--out", str(out), "--set", "run.duration_s=1", "--set", "lattice.size_cm=2",
            "--set", "run.snapshot_every_s=0.5", "--gif", "--quiet"]
    res = run_cli(*args)
    assert res.returncode == 0, res.stderr
    for name in ("scene.toml", "summary.json", "timeseries.csv", "pile.gif"):
        assert (out / name).is_file(), name
    assert len(list((out / "snapshots").glob("*.npz"))) == 3
    assert len(list((out / "frames").glob("*.png"))) == 3
    summary = json.loads((out / "summary.json").read_text())
    for key in ("version", "arch", "threads", "seed", "steps", "sim_time_s", "wall_s"):
        assert key in summary
    assert summary["mass"]["residual_cm3"] == 0
    assert summary["mass"]["injected_cm3"] == pytest.approx(0.5, rel=0.01)
    header = (out / "timeseries.csv").read_text().splitlines()[0].split(",")
    assert header[:5] == ["time_s", "mass_cm3", "mobile_cm3", "radius_cm", "apex_height_cm"]
    # the resolved scene is a valid scene that gives the same resolved scene
    again, _ = load_scene(str(out / "scene.toml"))
    assert again == load_scene("bcii", ["run.duration_s=1", "lattice.size_cm=2", "run.snapshot_every_s=0.5"])[0]
    res = run_cli(*args)
    assert res.returncode == 2 and "--force" in res.stderr
    res = run_cli("render", str(out))
    assert res.returncode == 0


def test_readme_documents_every_scene_key():
    from pathlib import Path

    from ca_river.model.scene import describe_keys

    readme = (Path(__file__).resolve().parent.parent / "README.md").read_text()
    missing = [name for name, *_ in describe_keys() if f"`{name}`" not in readme]
    assert not missing


def test_an_unwritable_output_folder_is_refused_before_the_run(tmp_path):
    blocker = tmp_path / "a_file"
    blocker.write_text("not a folder")
    res = run_cli("run", "--out", str(blocker / "run"), "--set", "run.duration_s=0.1", "--quiet")
    assert res.returncode == 2 and "Traceback" not in res.stderr and "cannot be written" in res.stderr
    res = run_cli("run", "--out", str(blocker), "--set", "run.duration_s=0.1", "--quiet")
    assert res.returncode == 2 and "not a folder" in res.stderr


def test_a_disk_too_small_for_the_run_is_refused_before_it_starts(tmp_path, monkeypatch):
    import shutil
    from collections import namedtuple

    from ca_river.running.runner import check_disk_space

    usage = namedtuple("usage", "total used free")
    monkeypatch.setattr(shutil, "disk_usage", lambda path: usage(10**6, 10**6 - 1000, 1000))
    with pytest.raises(SceneError, match="MiB free"):
        check_disk_space(tmp_path, 10**7)


def test_a_folder_named_like_a_built_in_scene_does_not_hide_it(tmp_path, monkeypatch):
    # the segregation experiment, run where a hele_shaw/ experiment folder lay, read the folder
    # as its scene file and stopped (session 8)
    monkeypatch.chdir(tmp_path)
    (tmp_path / "hele_shaw").mkdir()
    scene, name = load_scene("hele_shaw")
    assert name == "hele_shaw" and scene["boundary"]["kind"] == "hele_shaw"


@pytest.mark.parametrize("sets, says", [
    (["source.jet_radius_cm=0"], "lays in one flight time"),
    (["source.jet_radius_cm=0.05"], "use source.jet_radius_cm >= 0.074"),
    (["material.saltation_cm=2.6"], "a shorter material.saltation_cm"),
    (["numerics.courant=0.05"], "below 0.1"),
])
def test_scenes_measured_to_flatten_are_refused_with_a_way_out(sets, says):
    # the stirred jet cells' threshold beyond the thickest a pile was measured to grow under (0.8 cm;
    # a point jet's is unbounded), and piles that flatten below courant 0.1 (17 deg at 0.05)
    with pytest.raises(SceneError, match=says):
        load_scene("bcii", sets)
    if "numerics" not in sets[0]:          # the flight counter still takes them
        load_scene("bcii", sets + ["rules.impact_zone=false"])
