"""Build a report: obtain the experiments, measure every target, draw and write (``ca-river report``)."""

from __future__ import annotations

import os
import platform
import shlex
import subprocess
import time
from pathlib import Path

from ca_river import __version__
from ca_river.errors import SceneError
from ca_river.model.generation import GENERATION, HISTORY, describe
from ca_river.report import figures as figs
from ca_river.report.evidence import read_outputs
from ca_river.report.measure import measure, roughness_profiles
from ca_river.report.plan import obtain, plans
from ca_river.report.targets import MET, MISSED, NOT_MEASURABLE, TARGETS, row_verdict
from ca_river.report.write import Row, write_report


def git_commit(where: Path | None = None) -> str:
    """The commit of the checkout the package runs from (``-dirty`` when it has changes), or
    ``'not a git checkout'``."""
    where = Path(where or Path(__file__).resolve().parent)
    try:
        head = subprocess.run(["git", "-C", str(where), "rev-parse", "HEAD"], capture_output=True, text=True,
                              timeout=10)
        if head.returncode != 0:
            return "not a git checkout"
        dirty = subprocess.run(["git", "-C", str(where), "status", "--porcelain", "--untracked-files=no"],
                               capture_output=True, text=True, timeout=10).stdout.strip()
        return head.stdout.strip() + ("-dirty" if dirty else "")
    except (OSError, subprocess.SubprocessError):
        return "not a git checkout"


def rule_set(scene: dict) -> str:
    """The rule keys of the model's scene defaults, in one line."""
    rules = scene["rules"]
    return "preset " + str(rules.get("preset", "none")) + " (the model: scene defaults); " + ", ".join(
        f"{k} = {v}" for k, v in rules.items() if k != "preset")


def _header(args_text, fast, sources, scene, wall_s) -> list[tuple[str, str]]:
    seeds = sorted({int(p["seed"]) for s in sources for p in s.plan.points if "seed" in p})
    header = [("report", ("FAST RUN: small scenes, the numbers are not the model's full measurement; "
                          if fast else "") + args_text),
              ("version", f"ca_river {__version__}"), ("git commit", git_commit()), ("rule set", rule_set(scene)),
              ("scenes", "bcii and bci piles (kinematics, phase-diagram), hele_shaw heaps (hele-shaw)" +
               ("" if fast else ", bcii and river (convergence), hele_shaw heaps of one and two grain sizes "
                               "(segregation)")),
              ("seeds", ", ".join(map(str, seeds))),
              ("machine", f"{platform.node() or 'unknown'}: {platform.platform()}, {os.cpu_count()} cores, "
                          f"Python {platform.python_version()}"),
              ("wall time", f"{wall_s:.0f} s for this report (experiments run: "
                            f"{', '.join(s.plan.id for s in sources if s.ran) or 'none, all reused'})")]
    older = [s.plan.id for s in sources if s.older]
    header.append(("model generation", f"{GENERATION}: {HISTORY[GENERATION]}; " +
                   (f"measured on an older generation, and marked so in their rows: {', '.join(older)}"
                    if older else "every experiment read was measured on it")))
    for s in sources:
        header.append((f"experiment {s.plan.id}", f"{s.note}, {describe(s.generation)}: {s.folder} "
                                                    f"({s.plan.timing}); command: {s.command}"))
    header.append(("error against run time", "see the figure 'Error against run time' (convergence experiment)"
                   if any(s.plan.id == "convergence" for s in sources) else
                   "not in a fast report (the convergence experiment takes 25 minutes)"))
    return header


def build_report(out: Path, *, fast: bool = False, workers: int | None = None, executor: str = "local",
                 resume: bool = False, reuse: Path | None = None, command: str | None = None) -> tuple[Path, Path]:
    """Run or reuse the experiments of a full or fast report and write ``out/report.html`` and ``report.md``.

    Parameters
    ----------
    out : Path
        The report's folder; experiments it runs go to ``out/experiments/NAME``.
    fast : bool
        Small scenes (a few minutes on 2 cores); every row says it is a fast run.
    workers, executor : int or None, str
        Passed to the experiments that take them.
    resume : bool
        Continue unfinished experiment folders under ``out/experiments``.
    reuse : Path, optional
        A folder of experiment folders (``docs/``) to read first, read-only.
    command : str, optional
        The command line shown in the header (default: rebuilt from the arguments).
    """
    from ca_river.model.scene import load_scene

    start = time.perf_counter()
    out = Path(out)
    if out.exists() and not out.is_dir():
        raise SceneError(f"--out {out} exists and is not a folder.")
    if reuse is not None and not Path(reuse).is_dir():
        raise SceneError(f"--reuse {reuse} is not a folder (it should hold experiment folders such as kinematics/).")
    options = (("workers", "--workers", workers), ("executor", "--executor", executor if executor != "local" else None))
    sources = [obtain(p, out / "experiments", reuse=reuse, resume=resume, run_options=options) for p in plans(fast)]
    evidence = {s.plan.id: read_outputs(s) for s in sources}
    scene = load_scene("bcii")[0]
    figures = figs.collect(evidence, roughness_profiles(evidence))
    commands = {s.plan.id: s.command for s in sources}
    rows = []
    for target in TARGETS:
        checks = measure(target.id, evidence, scene)
        fig = figures.get(target.figure)
        shown = target.figure if fig is not None and (fig.model or fig.paper) else ""
        used = [name for c in checks for name in (c.source or target.experiment).split()]
        behind = "; ".join(dict.fromkeys(commands[n] for n in used if n in commands))
        older = "; ".join(dict.fromkeys(f"{s.plan.id} on {s.older}" for s in sources
                                        if s.plan.id in used and s.older))
        rows.append(Row(target, checks, row_verdict(checks), shown, behind or "none: no experiment measures it",
                        fast, older))
    args_text = command or shlex.join(["ca-river", "report", "--out", str(out)] + ["--fast"] * fast +
                                      (["--reuse", str(reuse)] if reuse else []) +
                                      (["--workers", str(workers)] if workers else []) +
                                      (["--executor", executor] if executor != "local" else []))
    header = _header(args_text, fast, sources, scene, time.perf_counter() - start)
    counts = {v: sum(r.verdict == v for r in rows) for v in (MET, MISSED, NOT_MEASURABLE)}
    header.insert(1, ("verdicts", f"{len(rows)} targets: " + ", ".join(f"{n} {v}" for v, n in counts.items())))
    return write_report(out, header, rows, figures)
