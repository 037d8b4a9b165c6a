"""The engine's speed before and after the split of its step into rule terms, in one run.

Issue 13: Taichi inlines ``ti.func``s, so composing the step of rule terms
(``ca_river/model/terms``) must cost nothing against the one ``Engine._one_step`` it
replaced. Both trees are extracted with ``git archive`` (``--before``, default 1dacbac,
the last commit with the one kernel; ``--after``, default HEAD) and each is run in its
own subprocess with ``PYTHONPATH`` set to it, alternating before, after, before, ...
(``--rounds`` pairs per thread count), so that load from other processes hits both
sides alike. Each subprocess runs the workload of ``ca-river bench`` (its scene for an
N x N lattice and its ``busy_state``, from that tree's own bench module) under the
river rules, named explicitly on both sides (``RULES``: at 1dacbac they are the
``river`` preset, not the default rules that its ``ca-river bench`` runs; at HEAD they
are the defaults). After an untimed warm-up (compilation), it times ``--repeats``
runs of the same fixed number of steps from the same state (``load_state`` and step
count reset each time) and reports the median cell-updates/s and the sha256 of the
final state's arrays: the same hash on both sides shows that the same rules ran.

The table gives per size and thread count the median over rounds of cell-updates/s
before and after, and the ratio after/before: the median of the paired ratios (each
pair ran back to back), with their range, the spread.

    PYTHONPATH=. TI_SKIP_VERSION_CHECK=ON python experiments/bench_split.py \\
        --sizes 256,1024 --threads 1,2 --rounds 5 --out docs/bench_split.txt
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]

#: The river rules, passed as ``--set`` overrides to both sides.
RULES = ("rules.vector_gravity=true", "rules.flow_exponent=2", "rules.inertia=2", "rules.thick_cm=0.02",
         "rules.erosion=0.1", "material.saltation_cm=0.6")

#: Run inside each tree: the first module path that imports is that tree's layout.
CHILD = r"""
import hashlib, importlib, json, statistics, sys, time
a = json.loads(sys.argv[1])
def mod(*names):
    for name in names:
        try:
            return importlib.import_module(name)
        except ImportError:
            pass
    raise ImportError(names)
eng_m = mod("ca_river.model.engine", "ca_river.engine")
bench = mod("ca_river.experiments.bench", "ca_river.bench")
scene_m = mod("ca_river.model.scene", "ca_river.scene")
params_m = mod("ca_river.model.params", "ca_river.params")
import taichi as ti
eng_m.init_taichi("cpu", a["threads"])
out = {"file": eng_m.__file__, "sizes": {}}
for n in a["sizes"]:
    base = bench._scene_for(n)
    scene = scene_m.resolve_scene(base, [scene_m.parse_set(s) for s in a["sets"]])
    p = params_m.make_params(scene)
    state0 = bench.busy_state(p)
    e = eng_m.Engine(p)
    steps = max(2, a["cell_steps"] // (n * n))
    rates = []
    for r in range(a["repeats"] + 1):          # the first run compiles and warms up: not counted
        e.load_state(state0); e.step_count = 0; ti.sync()
        t0 = time.perf_counter(); e.advance(steps); ti.sync(); dt = time.perf_counter() - t0
        if r:
            rates.append(n * n * steps / dt)
    st = e.state()
    h = hashlib.sha256(b"".join(st[k].tobytes() for k in sorted(st))).hexdigest()[:16]
    rules = {f"{s}.{k}": v for s in ("rules", "material") for k, v in scene[s].items() if k != "preset"}
    out["sizes"][str(n)] = {"rate": statistics.median(rates), "steps": steps, "hash": h, "rules": rules}
print("RESULT " + json.dumps(out))
"""


def extract(rev: str, dest: Path) -> str:
    """Extract the tree of ``rev`` into ``dest`` (``git archive | tar -x``); returns its short hash."""
    dest.mkdir(parents=True)
    archive = subprocess.run(["git", "-C", str(REPO), "archive", rev], check=True, capture_output=True).stdout
    subprocess.run(["tar", "-x", "-C", str(dest)], input=archive, check=True)
    return subprocess.run(["git", "-C", str(REPO), "rev-parse", "--short", rev], check=True,
                          capture_output=True, text=True).stdout.strip()


def run_side(tree: Path, args, threads: int) -> dict:
    """One subprocess in ``tree``: every size's median rate, step count, state hash and resolved rules."""
    env = dict(os.environ, PYTHONPATH=str(tree), TI_SKIP_VERSION_CHECK="ON")
    spec = {"threads": threads, "sizes": args.sizes, "sets": list(RULES), "repeats": args.repeats,
            "cell_steps": args.cell_steps}
    res = subprocess.run([sys.executable, "-c", CHILD, json.dumps(spec)], cwd=tree, env=env,
                         capture_output=True, text=True, timeout=600)
    lines = [ln for ln in res.stdout.splitlines() if ln.startswith("RESULT ")]
    if res.returncode != 0 or not lines:
        raise RuntimeError(f"the run in {tree} failed:\n{res.stderr[-3000:]}")
    out = json.loads(lines[-1][len("RESULT "):])
    if not out["file"].startswith(str(tree)):
        raise RuntimeError(f"the run in {tree} imported {out['file']}, not its own tree")
    return out


def rules_differences(before: dict, after: dict) -> str:
    """The resolved rules and material: values that differ, and keys only one side has."""
    differ = [f"{k} {before[k]} / {after[k]}" for k in sorted(set(before) & set(after)) if before[k] != after[k]]
    only = [f"{k}={before[k]}" for k in sorted(set(before) - set(after))]
    only_after = [f"{k}={after[k]}" for k in sorted(set(after) - set(before))]
    return (f"values that differ: {', '.join(differ) or 'none'}; keys only before: {', '.join(only) or 'none'}; "
            f"only after: {', '.join(only_after) or 'none'}")


def measure(trees: dict, args, say) -> list[dict]:
    """Alternate the two sides ``args.rounds`` times per thread count; one table row per (threads, size)."""
    rows = []
    for threads in args.threads:
        runs = {"before": [], "after": []}
        for r in range(args.rounds):
            order = ("before", "after") if r % 2 == 0 else ("after", "before")
            for side in order:
                t0 = time.perf_counter()
                runs[side].append(run_side(trees[side], args, threads))
                say(f"  threads {threads} round {r + 1}/{args.rounds} {side:6s} "
                    + " ".join(f"{n}: {runs[side][-1]['sizes'][str(n)]['rate'] / 1e6:6.2f} M/s" for n in args.sizes)
                    + f"  ({time.perf_counter() - t0:.1f} s)")
        for n in args.sizes:
            b = [run["sizes"][str(n)] for run in runs["before"]]
            a = [run["sizes"][str(n)] for run in runs["after"]]
            ratios = [x["rate"] / y["rate"] for x, y in zip(a, b)]
            rows.append({"threads": threads, "n": n, "steps": b[0]["steps"],
                         "before": statistics.median(x["rate"] for x in b),
                         "after": statistics.median(x["rate"] for x in a),
                         "ratio": statistics.median(ratios), "lo": min(ratios), "hi": max(ratios),
                         "hashes": ({x["hash"] for x in b}, {x["hash"] for x in a}),
                         "rules": (b[0]["rules"], a[0]["rules"])})
    return rows


def report(rows: list[dict], revs: dict, args, say) -> None:
    """Print the table, the state hashes and any difference in the resolved rules."""
    say(f"\nbefore = {revs['before']} (one Engine._one_step), after = {revs['after']} (rule terms); "
        f"median of {args.rounds} alternating rounds, each the median of {args.repeats} timed runs")
    say(f"{'lattice':>10} {'threads':>7} {'steps':>5} {'before M/s':>10} {'after M/s':>10} "
        f"{'after/before':>12} {'paired range':>15}")
    for r in rows:
        say(f"{r['n']:>4}x{r['n']:<5} {r['threads']:>7} {r['steps']:>5} {r['before'] / 1e6:10.2f} "
            f"{r['after'] / 1e6:10.2f} {r['ratio']:12.3f} {r['lo']:7.3f}-{r['hi']:.3f}")
    say("\nfinal state sha256 (first 16 hex digits), per size and threads, before / after:")
    for r in rows:
        hb, ha = r["hashes"]
        same = "same" if hb == ha and len(hb) == 1 else "DIFFERENT"
        say(f"{r['n']:>4}x{r['n']:<5} {r['threads']:>2} threads  {', '.join(sorted(hb))} / "
            f"{', '.join(sorted(ha))}  {same}")
    say("resolved rules and material, before / after: " + rules_differences(*rows[0]["rules"]))
    say(f"machine: {os.cpu_count()} cores, load average before/after the run: {args.load0} / "
        f"{' '.join(f'{x:.2f}' for x in os.getloadavg())}")


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--before", default="1dacbac", help="the revision with the one step kernel")
    ap.add_argument("--after", default="HEAD", help="the revision with the rule terms")
    ap.add_argument("--sizes", default="256,1024", help="lattice sides, comma-separated")
    ap.add_argument("--threads", default="1,2", help="CPU thread counts, comma-separated")
    ap.add_argument("--rounds", type=int, default=5, help="alternating before/after pairs per thread count")
    ap.add_argument("--repeats", type=int, default=3, help="timed runs per size in each subprocess")
    ap.add_argument("--cell-steps", type=int, default=1 << 22, help="cell-updates per timed run (steps = this / N^2)")
    ap.add_argument("--out", type=Path, default=None, help="also write the output to this file")
    args = ap.parse_args(argv)
    args.sizes = [int(x) for x in args.sizes.split(",")]
    args.threads = [int(x) for x in args.threads.split(",")]
    args.load0 = " ".join(f"{x:.2f}" for x in os.getloadavg())
    lines = []

    def say(line: str) -> None:
        print(line, flush=True)
        lines.append(line)

    t0 = time.perf_counter()
    with tempfile.TemporaryDirectory(prefix="bench_split_") as tmp:
        trees = {side: Path(tmp) / side for side in ("before", "after")}
        revs = {side: extract(getattr(args, side), trees[side]) for side in trees}
        say(f"$ python experiments/bench_split.py {' '.join(argv if argv is not None else sys.argv[1:])}")
        say(f"rules on both sides: {' '.join(RULES)}")
        rows = measure(trees, args, say)
    report(rows, revs, args, say)
    say(f"wall time {time.perf_counter() - t0:.0f} s")
    if args.out:
        args.out.write_text("\n".join(lines) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
