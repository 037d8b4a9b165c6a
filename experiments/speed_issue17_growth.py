"""Issue 17, growth A/B: main against this branch on the pile saved by ``speed_issue17.py --grow``
(its 130^2 centre on a 13 cm table, which the r = 4 cm pile nearly covers), 2000 untimed
steps, the state loaded again, then 30 s more of growth timed (the per-chunk choice of
serial or parallel included); trees alternating, one process per timing; the end states'
hash must agree. The paths are this session's: main extracted with ``git archive`` into
/work/runs-speed/main_tree, the pile in /work/runs-speed/pile.npz.

    python experiments/speed_issue17_growth.py THREADS ROUNDS
"""
import sys, subprocess, os, statistics
code = """
import time, numpy as np, taichi as ti, hashlib
from ca_river.model.engine import Engine, init_taichi
from ca_river.model.params import make_params
from ca_river.model.scene import load_scene
init_taichi('cpu', {threads})
sc, _ = load_scene('bcii', ['lattice.size_cm=13'])
e = Engine(make_params(sc))
s = np.load('/work/runs-speed/pile.npz'); c = slice(35, 165)
def load():
    e.load_state({{k: s[k][c, c] for k in ('static', 'mobile', 'vel_x', 'vel_y', 'flight')}})
    e.set_counters(0, 0); e.step_count = int(s['step'])
load(); e.advance(2000); ti.sync(); load()
t0 = time.perf_counter(); e.advance(int(30 / e.p.dt_s)); ti.sync()
h = hashlib.sha256(b''.join(np.ascontiguousarray(v).tobytes() for _, v in sorted(e.state().items()))).hexdigest()[:12]
print(time.perf_counter() - t0, h)
"""
trees = {"main": "/work/runs-speed/main_tree", "speed": "/work/wt-speed"}
threads, rounds = int(sys.argv[1]), int(sys.argv[2])
res = {k: [] for k in trees}
for r in range(rounds):
    for k in (list(trees) if r % 2 == 0 else list(trees)[::-1]):
        out = subprocess.run([sys.executable, "-c", code.format(threads=threads)], capture_output=True, text=True,
                             env=dict(os.environ, PYTHONPATH=trees[k], TI_SKIP_VERSION_CHECK="ON"), check=True)
        wall, h = out.stdout.strip().splitlines()[-1].split()
        res[k].append(float(wall)); print(k, wall, h, flush=True)
for k, v in res.items():
    print(f"{k}: threads {threads}: 30 s simulated in {statistics.median(v):.1f} s wall (median of {rounds}; {v})")
