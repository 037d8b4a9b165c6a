"""``ca-river experiment phase-diagram --fast``: tiny scenes, the CSV, its empty cells and the pictures."""

import csv
import math

import numpy as np
import pytest

from ca_river.experiments import phase_diagram as pd
from conftest import run_cli


@pytest.fixture(scope="module")
def fast(tmp_path_factory):
    out = tmp_path_factory.mktemp("pd") / "out"
    proc = run_cli("experiment", "phase-diagram", "--fast", "--out", str(out), "--workers", "2", timeout=600)
    return out, proc


def test_fast_run_writes_the_csv_and_the_pictures(fast):
    out, proc = fast
    assert proc.returncode == 0, proc.stderr
    with open(out / "phase_diagram.csv", newline="") as fh:
        reader = csv.DictReader(fh)
        rows = list(reader)
    assert reader.fieldnames == ["flux_cm3_s", "seed", "r1_cm", "r2_cm", "r3_cm"]
    assert sorted((float(r["flux_cm3_s"]), int(r["seed"])) for r in rows) == sorted(
        (f, s) for f in pd.FAST.fluxes for s in pd.FAST.seeds)
    for name in ("phase_diagram.png", "top_views.png"):
        data = (out / name).read_bytes()
        assert data[:8] == b"\x89PNG\r\n\x1a\n" and len(data) > 5000
    note = (out / "top_views.txt").read_text()
    assert "continuous" in note and "intermittent" in note
    assert note.strip() in proc.stdout


def test_a_line_is_empty_exactly_where_the_history_never_gets_there(fast):
    out, proc = fast
    with open(out / "phase_diagram.csv", newline="") as fh:
        rows = {(float(r["flux_cm3_s"]), int(r["seed"])): r for r in csv.DictReader(fh)}
    for run_dir in sorted((out / "runs").glob("F*/runs/*")):
        m = pd.measure_run(run_dir)
        row = rows[(m["flux_cm3_s"], m["seed"])]
        for key in ("r1_cm", "r2_cm", "r3_cm"):
            if math.isnan(m[key]):
                assert row[key] == ""
            else:
                assert float(row[key]) == pytest.approx(m[key])


def _synthetic_run(flux, seed, labels):
    t = np.arange(len(labels)) * 0.5
    return {"flux_cm3_s": flux, "seed": seed, "_labels": labels, "_time": t, "_radius": 1.0 + t / 20.0,
            "_snaps": [], "_window": 10.0, **{k: math.nan for k in pd.RUN_COLUMNS[2:]}}


def test_outputs_of_known_histories(tmp_path):
    """One history with all three lines, one that never settles: numbers and empty cells where they belong."""
    full = ["unstable"] * 40 + ["continuous"] * 60 + ["intermittent", "continuous"] * 20 + ["intermittent"] * 40
    never = ["unstable"] * 200
    runs = []
    for flux, seed, labels in ((0.5, 1, full), (2.0, 1, never)):
        run = _synthetic_run(flux, seed, labels)
        run.update({f"{k}_cm": v for k, v in pd.regimes.transition_radii(run["_time"], run["_radius"], labels).items()})
        runs.append(run)
    pd.write_outputs(tmp_path, runs)
    with open(tmp_path / "phase_diagram.csv", newline="") as fh:
        rows = list(csv.DictReader(fh))
    assert float(rows[0]["r1_cm"]) < float(rows[0]["r2_cm"]) < float(rows[0]["r3_cm"])
    assert float(rows[0]["r1_cm"]) == pytest.approx(1.0 + 40 * 0.5 / 20.0)
    assert rows[1]["r1_cm"] == rows[1]["r2_cm"] == rows[1]["r3_cm"] == ""
    assert (tmp_path / "phase_diagram.png").stat().st_size > 5000
    assert "no continuous pile" in (tmp_path / "top_views.txt").read_text()


@pytest.mark.parametrize("args", [("--workers", "0"), ("--out", "__file__")])
def test_bad_input_is_one_sentence_and_exit_2(tmp_path, args):
    if args[1] == "__file__":
        f = tmp_path / "a_file"
        f.write_text("x")
        args = ("--out", str(f))
    proc = run_cli("experiment", "phase-diagram", "--fast", *args, timeout=60)
    assert proc.returncode == 2
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("ca-river: error:")


@pytest.mark.parametrize("name", ["kinematics", "hele-shaw"])
def test_every_experiment_refuses_zero_workers(tmp_path, name):
    # one check in the CLI for every command with --workers (kinematics used to start with 0)
    proc = run_cli("experiment", name, "--workers", "0", "--out", str(tmp_path / "out"), timeout=60)
    assert proc.returncode == 2
    assert proc.stderr.strip() == "ca-river: error: --workers must be at least 1, not 0."
    assert not (tmp_path / "out").exists()
