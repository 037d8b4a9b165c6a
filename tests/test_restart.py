"""Checkpoints: a run killed at any point and resumed ends bit-identical to an uninterrupted one."""

import json
import os
import signal
import subprocess
import sys
import time

import numpy as np
import pytest

from ca_river.running.io import read_npz
from conftest import run_cli, wait_for_checkpoint_step

SETS = ["--set", "run.duration_s=8", "--set", "lattice.size_cm=3", "--set", "run.checkpoint_every_s=1",
        "--set", "run.snapshot_every_s=2", "--set", "source.flux_cm3_s=0.8", "--quiet"]
WALL_KEYS = {"wall_s", "cpu_s"}


def _start(out, threads):
    env = dict(os.environ, TI_SKIP_VERSION_CHECK="ON")
    return subprocess.Popen([sys.executable, "-m", "ca_river.cli", "run", "--out", str(out), "--threads", str(threads), *SETS],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, env=env)


def _outputs(out):
    summary = json.loads((out / "summary.json").read_text())
    for key in WALL_KEYS:
        summary.pop(key)
    snaps = {p.name: read_npz(p) for p in sorted((out / "snapshots").glob("*.npz"))}
    return summary, (out / "timeseries.csv").read_text(), snaps


def _assert_identical(a, b):
    sa, ta, na = _outputs(a)
    sb, tb, nb = _outputs(b)
    assert sa == sb
    assert ta == tb
    assert na.keys() == nb.keys()
    for name in na:
        for key in na[name]:
            assert np.array_equal(na[name][key], nb[name][key]), (name, key)


@pytest.fixture(scope="module")
def reference(tmp_path_factory):
    runs = {}
    for threads in (1, 2):
        out = tmp_path_factory.mktemp("ref") / f"t{threads}"
        res = run_cli("run", "--out", str(out), "--threads", str(threads), *SETS)
        assert res.returncode == 0, res.stderr
        runs[threads] = out
    return runs


@pytest.mark.parametrize("threads", [1, 2])
@pytest.mark.parametrize("kill_after_step", [1, 900, 2200])
def test_sigkill_then_resume_is_bit_identical(tmp_path, reference, threads, kill_after_step):
    out = tmp_path / "killed"
    proc = _start(out, threads)
    wait_for_checkpoint_step(out, kill_after_step, proc)
    proc.kill()
    proc.wait()
    assert not (out / "summary.json").exists(), "a killed run has no summary to be mistaken for a finished one"
    res = run_cli("run", "--resume", str(out), "--threads", str(threads), "--quiet")
    assert res.returncode == 0, res.stderr
    assert not (out / "checkpoint.npz").exists()
    _assert_identical(out, reference[threads])


@pytest.mark.parametrize("sig,status", [(signal.SIGTERM, 143), (signal.SIGINT, 130)])
def test_signals_stop_at_a_step_boundary_with_a_checkpoint(tmp_path, reference, sig, status):
    out = tmp_path / "stopped"
    proc = _start(out, 2)
    wait_for_checkpoint_step(out, 1, proc)
    time.sleep(0.3)
    proc.send_signal(sig)
    assert proc.wait(timeout=60) == status
    summary = json.loads((out / "summary.json").read_text())
    assert summary["status"] == "interrupted"
    assert summary["mass"]["residual_cm3"] == 0
    # an unfinished run is neither overwritten nor silently restarted
    res = run_cli("run", "--out", str(out), *SETS)
    assert res.returncode == 2 and "--resume" in res.stderr
    res = run_cli("run", "--resume", str(out), "--threads", "2", "--quiet")
    assert res.returncode == 0, res.stderr
    _assert_identical(out, reference[2])


def test_checkpoints_load_without_pickle(tmp_path):
    from ca_river.running.io import write_npz

    path = tmp_path / "evil.npz"
    np.savez(path, obj=np.array([{"a": 1}], dtype=object))
    with pytest.raises(ValueError):
        read_npz(path)
    write_npz(tmp_path / "ok.npz", a=np.arange(3))
    assert read_npz(tmp_path / "ok.npz")["a"].tolist() == [0, 1, 2]


def test_a_checkpoint_resumes_across_new_comments_but_not_a_new_generation(tmp_path, reference):
    """Resuming compares the scene's values, not its text (the keys' comments change with the
    package), and refuses a checkpoint written on another generation of the rules."""
    from ca_river.running.io import write_npz

    out = tmp_path / "stopped"
    proc = _start(out, 2)
    wait_for_checkpoint_step(out, 900, proc)
    proc.kill()
    proc.wait()
    ckpt = read_npz(out / "checkpoint.npz")
    ckpt["scene_toml"] = np.array(str(ckpt["scene_toml"]).replace("# [", "#  ["))   # the comments reworded
    write_npz(out / "checkpoint.npz", **ckpt)
    old = dict(ckpt)
    old.pop("model_generation")            # as generation 7 wrote it
    write_npz(tmp_path / "old.npz", **old)
    (tmp_path / "keep.npz").write_bytes((out / "checkpoint.npz").read_bytes())
    (out / "checkpoint.npz").write_bytes((tmp_path / "old.npz").read_bytes())
    res = run_cli("run", "--resume", str(out), "--threads", "2", "--quiet")
    assert res.returncode == 2 and "generation 7 or older" in res.stderr, res.stderr
    (out / "checkpoint.npz").write_bytes((tmp_path / "keep.npz").read_bytes())
    res = run_cli("run", "--resume", str(out), "--threads", "2", "--quiet")
    assert res.returncode == 0, res.stderr
    _assert_identical(out, reference[2])
