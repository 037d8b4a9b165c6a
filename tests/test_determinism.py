"""Bit-identical results across thread counts and backends (each run in its own process)."""

import json
import os
import shutil
import subprocess
import sys

import numpy as np
import pytest

from ca_river.running.io import read_npz
from conftest import run_cli

SCENE = ["--set", "run.duration_s=1.5", "--set", "lattice.size_cm=3", "--set", "run.snapshot_every_s=0.75",
         "--set", "source.flux_cm3_s=1.0", "--quiet"]


def _final(out):
    snaps = sorted((out / "snapshots").glob("*.npz"))
    return [read_npz(s) for s in snaps], (out / "timeseries.csv").read_text()


def _run(tmp_path, name, *extra, env=None):
    out = tmp_path / name
    res = run_cli("run", "--out", str(out), *SCENE, *extra, env=env)
    assert res.returncode == 0, res.stderr
    return out


def _assert_same(a, b):
    snaps_a, ts_a = _final(a)
    snaps_b, ts_b = _final(b)
    assert len(snaps_a) == len(snaps_b) == 3
    for sa, sb in zip(snaps_a, snaps_b):
        for key in ("static_cm", "mobile_cm"):
            assert np.array_equal(sa[key], sb[key])
    assert ts_a == ts_b
    ma = json.loads((a / "summary.json").read_text())["mass"]
    mb = json.loads((b / "summary.json").read_text())["mass"]
    assert ma == mb and ma["residual_cm3"] == 0


def test_one_and_two_threads_and_taichi_optimisation_give_the_same_bits(tmp_path):
    # the 900-cell lattice would run serially (numerics.serial_max_cells): force the parallel
    # launches here, and compare both with the serial run; on the CPU Taichi's IR optimisation
    # is off unless CA_RIVER_OPTIMIZE=1 (init_taichi)
    parallel = ["--set", "numerics.serial_max_cells=0"]
    t1 = _run(tmp_path, "t1", "--threads", "1", *parallel)
    _assert_same(t1, _run(tmp_path, "t2", "--threads", "2", *parallel))
    _assert_same(t1, _run(tmp_path, "serial", "--threads", "2"))
    _assert_same(t1, _run(tmp_path, "optimised", "--threads", "2", *parallel, env={"CA_RIVER_OPTIMIZE": "1"}))


def _vulkan_works():
    probe = "import taichi as ti; ti.init(arch=ti.vulkan); import sys; sys.exit(0 if ti.lang.impl.current_cfg().arch == ti.vulkan else 3)"
    try:
        res = subprocess.run([sys.executable, "-c", probe], capture_output=True, timeout=120,
                             env=dict(os.environ, TI_SKIP_VERSION_CHECK="ON"))
    except subprocess.TimeoutExpired:
        return False
    return res.returncode == 0


@pytest.mark.skipif(not _vulkan_works(), reason="no Vulkan device (install mesa-vulkan-drivers libvulkan1 for the software one)")
def test_cpu_and_vulkan_give_the_same_bits(tmp_path):
    cpu = _run(tmp_path, "cpu", "--arch", "cpu")      # serial on the CPU (a small lattice), parallel on Vulkan
    vk = _run(tmp_path, "vk", "--arch", "vulkan")
    assert json.loads((vk / "summary.json").read_text())["arch"] == "vulkan"
    _assert_same(cpu, vk)
