import math
import os
import subprocess
import sys

import pytest

os.environ.setdefault("TI_SKIP_VERSION_CHECK", "ON")

from ca_river.model.engine import Engine, init_taichi  # noqa: E402
from ca_river.model.params import make_params  # noqa: E402
from ca_river.model.scene import load_scene  # noqa: E402

#: A small, fast scene: 3 cm of table at 1 mm cells.
SMALL = ["lattice.size_cm=3", "source.flux_cm3_s=0.5"]


@pytest.fixture(scope="session", autouse=True)
def taichi_cpu():
    init_taichi("cpu")


def build(sets, scene="bcii"):
    """An engine for a built-in scene with overrides, on the CPU."""
    resolved, _ = load_scene(scene, list(sets))
    init_taichi("cpu")
    return Engine(make_params(resolved))


def steps_for(engine, seconds):
    return int(round(seconds / engine.p.dt_s))


def wait_for_checkpoint_step(out, at_least, proc, timeout=120):
    """Wait until the run ``proc`` writing into ``out`` has checkpointed step ``at_least``; return that step."""
    import time

    from ca_river.running.io import read_npz

    t0 = time.time()
    while time.time() - t0 < timeout:
        try:
            step = int(read_npz(out / "checkpoint.npz")["step"])
            if step >= at_least:
                return step
        except (OSError, KeyError, ValueError):
            pass
        assert proc.poll() is None, "the run ended before the kill point"
        time.sleep(0.01)
    raise AssertionError("no checkpoint appeared")


def run_cli(*args, cwd=None, timeout=300, env=None):
    env = dict(os.environ, TI_SKIP_VERSION_CHECK="ON", **(env or {}))
    return subprocess.run([sys.executable, "-m", "ca_river.cli", *args], capture_output=True, text=True,
                          cwd=cwd, env=env, timeout=timeout)


# TOML text for generated documents (the fuzz tests of scenes and sweeps)
def toml_value(v, depth=0):
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, int):
        return str(v)
    if isinstance(v, float):
        return "nan" if math.isnan(v) else ("inf" if v > 0 else "-inf") if math.isinf(v) else repr(v)
    if isinstance(v, str):
        return '"' + "".join(c if c.isprintable() and c not in '"\\' else f"\\u{ord(c):04x}" for c in v) + '"'
    if isinstance(v, list):
        return "[" + ", ".join(toml_value(x, depth + 1) for x in v) + "]"
    return "{" + ", ".join(f"{toml_value(str(k))} = {toml_value(x, depth + 1)}" for k, x in v.items()) + "}"


def to_toml(doc):
    lines = [f"{toml_value(str(k))} = {toml_value(v)}" for k, v in doc.items() if not isinstance(v, dict)]
    for section, body in doc.items():
        if isinstance(body, dict):
            lines.append(f"[{toml_value(str(section))}]")
            lines += [f"{toml_value(str(k))} = {toml_value(v)}" for k, v in body.items()]
    return "\n".join(lines) + "\n"
