"""The docstring examples of the analysis scripts in experiments/ (not a package, so pytest's
--doctest-modules does not collect them), and the onset-against-delta reading on a planted sweep."""

import doctest
import importlib.util
from pathlib import Path

import pytest

from ca_river.running.io import write_json
from ca_river.running.rundir import RunDir
from ca_river.model.scene import dumps_scene, load_scene

_EXPERIMENTS = Path(__file__).resolve().parent.parent / "experiments"


def _load(name: str):
    spec = importlib.util.spec_from_file_location(name, _EXPERIMENTS / f"{name}.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


@pytest.mark.parametrize("name", ["hele_shaw_delta", "hele_shaw_screen", "hele_shaw_fronts", "hele_shaw_jet",
                                  "hele_shaw_toe", "pile_by_radius", "pile_rolling", "pile_speed", "river_reread"])
def test_the_scripts_examples_run(name):
    result = doctest.testmod(_load(name))
    assert result.attempted > 0 and result.failed == 0


def test_the_onset_against_delta_reads_the_sweeps_run_folders(tmp_path):
    delta = _load("hele_shaw_delta")
    for k, (stop, x_on) in enumerate(((31.0, 3.0), (33.0, 4.5))):
        scene, _ = load_scene("hele_shaw", [f"material.stop_angle_deg={stop}"])
        run = RunDir(tmp_path / "runs" / f"{k:04d}")
        run.path.mkdir(parents=True)
        (run.path / "scene.toml").write_text(dumps_scene(scene))
        write_json(run.summary_path, {"status": "complete", "hele_shaw": {"x_on_cm": x_on, "x_ci_cm": None}})
    rows = delta.read_sweep(tmp_path)
    assert [r["stop_deg"] for r in rows] == [31.0, 33.0]
    assert rows[1]["x_ci"] != rows[1]["x_ci"]           # no x_ci: NaN
    assert delta.exponent(rows, "x_on") == pytest.approx(-0.95, abs=0.01)   # log(4.5/3) / log(0.0906/0.1391)
