"""Does a second CPU thread help Taichi here? Three toy kernels against the lattice side, 1 and 2 threads.

Issue 17 (docs/model.md, "Session 12: the figures on generation 10"): the engine's step gains only
1.07x from a second thread at 256^2 and 1.8x at 1024^2. These kernels separate the machine and
Taichi's CPU backend from the engine's code: ``latency`` (one dependent integer chain a cell,
200 multiply-modulo steps), ``ilp`` (eight independent chains a cell, 200 steps) and ``stencil``
(each cell reads its 8 neighbours and writes 9 int32 values, the engine's access pattern with
almost no arithmetic). Each timing runs in its own process (Taichi's thread count is fixed at
``ti.init``), after one untimed launch; the medians of ``--repeats`` launches.

    python experiments/thread_scaling.py --sizes 256,1024
"""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
import tempfile
from pathlib import Path

CHILD = r'''
import sys, time, statistics
import taichi as ti
kind, n, threads, repeats = sys.argv[1], int(sys.argv[2]), int(sys.argv[3]), int(sys.argv[4])
ti.init(arch=ti.cpu, cpu_max_num_threads=threads, offline_cache=False, log_level=ti.WARN)
a = ti.field(ti.i32, shape=(n, n)); b = ti.field(ti.i64, shape=(n, n)); s = ti.field(ti.i32, shape=(n, n, 8))

@ti.kernel
def latency():
    for i, j in ti.ndrange(n, n):
        x = ti.i64(i * 7 + j)
        for _ in range(200):
            x = (x * ti.i64(1103515245) + ti.i64(12345)) % ti.i64(2147483647)
        b[i, j] = x

@ti.kernel
def ilp():
    for i, j in ti.ndrange(n, n):
        x0, x1, x2, x3 = ti.i64(i), ti.i64(j), ti.i64(i + j), ti.i64(i - j)
        x4, x5, x6, x7 = ti.i64(3 * i), ti.i64(5 * j), ti.i64(i ^ j), ti.i64(i | j)
        for _ in range(200):
            x0 = x0 * 3 + 1; x1 = x1 * 5 + 3; x2 = x2 * 7 + 5; x3 = x3 * 9 + 7
            x4 = x4 * 11 + 1; x5 = x5 * 13 + 3; x6 = x6 * 15 + 5; x7 = x7 * 17 + 7
        b[i, j] = x0 + x1 + x2 + x3 + x4 + x5 + x6 + x7

@ti.kernel
def stencil():
    for i, j in ti.ndrange(n, n):
        total = 0
        for k in ti.static(range(8)):
            di, dj = ti.static([(1, 0), (-1, 0), (0, 1), (0, -1), (1, 1), (1, -1), (-1, 1), (-1, -1)][k])
            total += a[(i + di) % n, (j + dj) % n] * (k + 1)
            s[i, j, k] = total
        b[i, j] = total

kernel = {"latency": latency, "ilp": ilp, "stencil": stencil}[kind]
kernel(); ti.sync()
times = []
for _ in range(repeats):
    t0 = time.perf_counter(); kernel(); ti.sync(); times.append(time.perf_counter() - t0)
print(statistics.median(times) / (n * n) * 1e9)
'''


def ns_per_cell(child: Path, kind: str, n: int, threads: int, repeats: int) -> float:
    env = dict(os.environ, TI_SKIP_VERSION_CHECK="ON")
    out = subprocess.run([sys.executable, str(child), kind, str(n), str(threads), str(repeats)],
                         capture_output=True, text=True, env=env, check=True).stdout
    return float(out.strip().splitlines()[-1])


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--sizes", default="256,1024", help="lattice sides, comma-separated")
    ap.add_argument("--kinds", default="latency,ilp,stencil", help="toy kernels, comma-separated")
    ap.add_argument("--repeats", type=int, default=20, help="timed launches per timing (median)")
    args = ap.parse_args(argv)
    print("kernel    side   1 thread ns/cell   2 threads ns/cell   gain")
    with tempfile.TemporaryDirectory() as tmp:
        child = Path(tmp, "toy_kernels.py")   # a file: Taichi reads a kernel's source from it
        child.write_text(CHILD)
        for kind in args.kinds.split(","):
            for n in (int(x) for x in args.sizes.split(",")):
                one, two = (ns_per_cell(child, kind, n, t, args.repeats) for t in (1, 2))
                print(f"{kind:8s} {n:5d}   {one:16.2f}   {two:17.2f}   {one / two:4.2f}x", flush=True)


if __name__ == "__main__":
    main()
