"""Sweeps: every point its own run folder, results.csv whole after each point, --resume."""

import csv

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from ca_river.errors import SceneError
from ca_river.model.scene import SCHEMA
from ca_river.running.sweep import load_sweep, run_sweep
from conftest import run_cli, to_toml

SWEEP = '''scene = "bcii"
[set]
"run.duration_s" = 0.4
"lattice.size_cm" = 2.0
[values]
"source.flux_cm3_s" = [0.3, 0.6]
"run.seed" = [1, 2]
'''


def _rows(out):
    with open(out / "results.csv", newline="") as fh:
        return list(csv.DictReader(fh))


@pytest.fixture(scope="module")
def swept(tmp_path_factory):
    base = tmp_path_factory.mktemp("sweep")
    (base / "s.toml").write_text(SWEEP)
    res = run_cli("sweep", str(base / "s.toml"), "--out", str(base / "out"), "--workers", "2", "--quiet")
    assert res.returncode == 0, res.stderr
    return base


def test_every_point_runs_in_its_own_folder_with_one_row(swept):
    rows = _rows(swept / "out")
    assert [(r["source.flux_cm3_s"], r["run.seed"]) for r in rows] == [("0.3", "1"), ("0.3", "2"), ("0.6", "1"), ("0.6", "2")]
    assert all(r["status"] == "complete" and float(r["mass_residual_cm3"]) == 0 for r in rows)
    assert len({r["run_dir"] for r in rows}) == 4
    # the flux reaches each run
    scene = (swept / "out" / "runs" / "0002" / "scene.toml").read_text()
    assert "flux_cm3_s = 0.6" in scene


def test_an_existing_sweep_is_refused_and_resume_reruns_only_what_is_missing(swept):
    out = swept / "out"
    res = run_cli("sweep", str(swept / "s.toml"), "--out", str(out), "--quiet")
    assert res.returncode == 2 and "--resume" in res.stderr
    before = _rows(out)
    (out / "runs" / "0001" / "summary.json").unlink()
    res = run_cli("sweep", str(swept / "s.toml"), "--out", str(out), "--resume", "--workers", "1", "--quiet")
    assert res.returncode == 0, res.stderr
    after = _rows(out)
    assert [r["run_dir"] for r in after] == [r["run_dir"] for r in before]
    assert after[0]["wall_s"] == before[0]["wall_s"]          # finished points were skipped
    assert after[1]["sim_time_s"] == before[1]["sim_time_s"]  # the rerun point gives the same numbers


def test_resume_refuses_a_sweep_file_that_changed(swept, tmp_path):
    changed = tmp_path / "changed.toml"
    changed.write_text(SWEEP.replace("[0.3, 0.6]", "[0.3, 0.7]"))
    before = (swept / "out" / "results.csv").read_text()
    res = run_cli("sweep", str(changed), "--out", str(swept / "out"), "--resume", "--quiet")
    assert res.returncode == 2 and "source.flux_cm3_s" in res.stderr and "changed" in res.stderr, res.stderr
    assert (swept / "out" / "results.csv").read_text() == before      # nothing already written is touched


def test_resume_refuses_a_run_of_another_generation_of_the_rules(swept, tmp_path):
    import json
    import shutil
    out = tmp_path / "old"
    shutil.copytree(swept / "out", out)
    summary = out / "runs" / "0002" / "summary.json"
    ran = json.loads(summary.read_text())
    ran.pop("model_generation")           # as a run of generation 7 or older wrote it
    summary.write_text(json.dumps(ran))
    before = (out / "results.csv").read_text()
    res = run_cli("sweep", str(swept / "s.toml"), "--out", str(out), "--resume", "--quiet")
    assert res.returncode == 2 and "generation 7 or older" in res.stderr and "0002" in res.stderr, res.stderr
    assert (out / "results.csv").read_text() == before


def test_dask_executor_gives_the_same_numbers(swept, tmp_path):
    pytest.importorskip("dask.distributed")
    res = run_cli("sweep", str(swept / "s.toml"), "--out", str(tmp_path / "dask"), "--executor", "dask",
                  "--workers", "2", "--quiet", timeout=600)
    assert res.returncode == 0, res.stderr
    local, dask = _rows(swept / "out"), _rows(tmp_path / "dask")
    for a, b in zip(local, dask):
        for key in ("status", "steps", "sim_time_s", "radius_cm", "mass_residual_cm3"):
            assert a[key] == b[key]


@pytest.mark.parametrize("text,named", [
    ('scene = "bcii"\n[values]\n"source.flux_cm3_s" = []\n', "non-empty list"),
    ('scene = "bcii"\n[values]\n"source.flux_cm3_s" = [-1]\n', "source.flux_cm3_s"),
    ('scene = "bcii"\n[set]\n"material.stop_angle_deg" = 50\n', "stop angle"),
    ('scene = "nowhere"\n', "built-in scenes"),
    ('scene = "bcii"\nbogus = 1\n', "bogus"),
    ('scene = "bcii"\n[values]\n"run.seed" = 3\n', "non-empty list"),
])
def test_bad_sweep_files_are_refused_in_one_sentence(tmp_path, text, named):
    path = tmp_path / "bad.toml"
    path.write_text(text)
    res = run_cli("sweep", str(path), "--out", str(tmp_path / "o"), "--quiet")
    assert res.returncode == 2 and "Traceback" not in res.stderr and named in res.stderr


KEYS = [f"{s}.{k}" for s, keys in SCHEMA.items() for k in keys]
leaf = st.one_of(st.booleans(), st.integers(-10, 10**6), st.floats(allow_nan=True), st.text(max_size=6))


@settings(max_examples=800, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(st.dictionaries(st.one_of(st.sampled_from(["scene", "set", "values", "description"]), st.text(max_size=5)),
                       st.one_of(leaf, st.dictionaries(st.one_of(st.sampled_from(KEYS), st.text(max_size=8)),
                                                       st.one_of(leaf, st.lists(leaf, max_size=3)), max_size=3)),
                       max_size=4))
def test_any_sweep_document_is_accepted_or_refused_in_one_sentence(tmp_path_factory, doc):
    path = tmp_path_factory.mktemp("sw") / "sweep.toml"
    path.write_text(to_toml(doc), encoding="utf-8")
    try:
        sweep = load_sweep(path)
    except SceneError as err:
        assert "\n" not in str(err)
    else:
        assert all(isinstance(v, list) and v for v in sweep.values.values())
