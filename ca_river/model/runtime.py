"""The Taichi runtime of the process: started once on a backend, with the settings every
engine shares (integer defaults, the kernel cache, the IR optimisation), and which GPU
backends this machine has."""

import taichi as ti

from ca_river.model.pool import POOL

_INITIALISED: dict = {}


def init_taichi(arch: str = "cpu", threads: int | None = None, optimize: bool | None = None) -> str:
    """Start Taichi once per process on ``arch`` ('cpu', 'vulkan', 'cuda' or 'auto').

    Returns the name of the arch actually in use. Calling it again with the same
    settings is free; with other settings it restarts the runtime.

    ``optimize``: Taichi's own optimisation of the kernels' IR (``advanced_optimization``).
    None reads the environment variable ``CA_RIVER_OPTIMIZE`` (``1`` on, ``0`` off) and without
    it is off on the CPU and on for a GPU. Off, a step kernel compiles in about 2 s instead of
    13-18 s on the CPU and steps as fast (LLVM still optimises the code; docs/model.md,
    "Compiled once per process"); a GPU was not measured. The bits are the same either way.
    """
    import os

    os.environ.setdefault("TI_SKIP_VERSION_CHECK", "ON")
    if optimize is None:
        chosen = os.environ.get("CA_RIVER_OPTIMIZE", "").strip()
        optimize = chosen != "0" if chosen else arch != "cpu"
    key = (arch, threads, bool(optimize))
    if _INITIALISED.get("key") == key:
        return _INITIALISED["arch"]
    archs = {"cpu": ti.cpu, "vulkan": ti.vulkan, "cuda": ti.cuda, "auto": None}
    # the disk cache of compiled kernels: Taichi's default cap (100 MB) is less than the test
    # suite's kernels, so it evicted as it went (it sat at 106 MB)
    kwargs = dict(default_ip=ti.i32, default_fp=ti.f32, fast_math=False, offline_cache=True,
                  offline_cache_max_size_of_files=1 << 30, log_level=ti.ERROR, random_seed=0,
                  advanced_optimization=bool(optimize))
    if threads:
        kwargs["cpu_max_num_threads"] = int(threads)
    import contextlib
    import io

    with contextlib.redirect_stdout(io.StringIO()):   # keep Taichi's start-up line out of results
        if arch == "auto":
            ti.init(arch=[ti.cuda, ti.vulkan, ti.cpu], **kwargs)
        else:
            ti.init(arch=archs[arch], **kwargs)
    used = str(ti.lang.impl.current_cfg().arch).split(".")[-1]
    if arch in ("vulkan", "cuda") and used != arch:
        from ca_river.errors import SceneError

        others = [a for a in ("cuda", "vulkan") if a != arch and backend_works(a)]
        raise SceneError(f"--arch {arch}: this machine has no working {BACKEND_NAMES[arch]} device "
                         f"(backends available here: {', '.join(['cpu'] + others)}); {BACKEND_HELP[arch]}, "
                         "or run with --arch cpu.")
    POOL.forget()   # the old runtime's fields are gone with it
    _INITIALISED.update(key=key, arch=used)
    return used


def ir_optimised() -> bool:
    """Whether the running Taichi optimises the kernels' IR (see :func:`init_taichi`)."""
    return bool(_INITIALISED.get("key", (None, None, False))[2])


#: How each GPU backend is named and how a user gets one (the sentence of a missing backend).
BACKEND_NAMES = {"cuda": "CUDA", "vulkan": "Vulkan"}
BACKEND_HELP = {"cuda": "CUDA needs an NVIDIA GPU and its driver",
                "vulkan": "for Vulkan install a driver, e.g. the software one with "
                          "`apt-get install mesa-vulkan-drivers libvulkan1`"}


def backend_works(arch: str, timeout_s: float = 120.0) -> bool:
    """Whether Taichi starts on ``arch`` without falling back, tried in a child process
    (a process has one Taichi runtime, and this one's must stay as it is)."""
    import os
    import subprocess
    import sys

    code = (f"import taichi as ti; ti.init(arch=ti.{arch}, log_level=ti.ERROR); "
            f"raise SystemExit(0 if str(ti.lang.impl.current_cfg().arch).endswith('{arch}') else 1)")
    try:
        return subprocess.run([sys.executable, "-c", code], capture_output=True, timeout=timeout_s,
                              env=dict(os.environ, TI_SKIP_VERSION_CHECK="ON")).returncode == 0
    except (OSError, subprocess.TimeoutExpired):
        return False
