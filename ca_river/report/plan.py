"""The experiments a report needs, the exact command of each, and running or reusing their folders.

A report runs its experiments (three in a ``--fast`` one; six plans in a full one, the
Hele-Shaw cell's twice: gaps and fluxes, and feeding heights) through the ``ca-river experiment``
command line itself, so that the command a row prints is the one that ran. An experiment
folder is reused, and nothing is run, when its table holds every point of the plan (and,
where it has a ``report_plan.json``, that names the same plan; where it keeps its run
folders, each is complete): first in the ``--reuse`` folder (read-only, e.g. ``docs/``),
then in ``OUT/experiments``.
"""

from __future__ import annotations

import csv
import json
import math
import shlex
from dataclasses import dataclass
from pathlib import Path

from ca_river.errors import SceneError
from ca_river.model.generation import GENERATION, describe, read_record
from ca_river.running.io import write_json
from ca_river.running.rundir import RunDir

MANIFEST = "report_plan.json"


@dataclass(frozen=True)
class ExperimentPlan:
    """One experiment of a report.

    Parameters
    ----------
    name : str
        Its ``ca-river experiment`` name.
    folder : str
        Its folder's name (as in ``docs/``).
    table : str
        The table whose rows must cover :attr:`points`.
    args : tuple of str
        Its options after the name (the plan; ``--out`` and the executor options aside).
    points : tuple of dict
        Column values each of which some row of the table must hold.
    timing : str
        How long it takes, in words.
    key : str, optional
        What the report calls it, where one experiment runs under two plans (the Hele-Shaw
        cell's gaps and fluxes, and its feeding heights); by default :attr:`name`.
    """

    name: str
    folder: str
    table: str
    args: tuple
    points: tuple
    timing: str
    key: str = ""

    @property
    def id(self) -> str:
        """The report's name for this plan's evidence: :attr:`key`, or :attr:`name`."""
        return self.key or self.name

    def command(self, out: Path, extra: tuple = ()) -> str:
        """The exact command line that writes this experiment into ``out``."""
        return shlex.join(["ca-river", "experiment", self.name, "--out", _shown(out), *self.args, *extra])


def _shown(path: Path) -> str:
    """A path as a command shows it: relative to the working folder where it lies inside it."""
    try:
        return str(Path(path).resolve().relative_to(Path.cwd().resolve()))
    except ValueError:
        return str(path)


def _grid(**axes) -> tuple:
    """Every combination of the axes' values, as dicts (the points a sweep runs)."""
    points = [{}]
    for key, values in axes.items():
        points = [{**p, key: v} for p in points for v in values]
    return tuple(points)


def plans(fast: bool) -> list[ExperimentPlan]:
    """The experiments of a full or a ``--fast`` report, in the order they run."""
    from ca_river.experiments import convergence, phase_diagram

    if fast:
        kin_f, kin_s, kin_t = (0.5,), (1,), 90
        hs_f, hs_w, hs_s = (0.125, 0.25, 0.5), (0.4, 1.2), (1,)
        pd = phase_diagram.FAST
    else:
        kin_f, kin_s, kin_t = (0.25, 0.5, 1.0), (1, 2), 300
        hs_f, hs_w, hs_s = (0.125, 0.25, 0.5), (0.4, 0.8, 1.2), (1, 2)
        pd = phase_diagram.FULL
    join = lambda values: ",".join(f"{v:g}" for v in values)   # noqa: E731
    kin_points = _grid(flux_cm3_s=kin_f, seed=kin_s, boundary=("bcii",)) + \
        ({"flux_cm3_s": 0.5, "seed": kin_s[0], "boundary": "bci"},)   # the experiment's one cylinder, at the default F
    out = [
        ExperimentPlan("kinematics", "kinematics", "kinematics.csv",
                       ("--fluxes", join(kin_f), "--seeds", join(kin_s), "--duration", f"{kin_t:g}"), kin_points,
                       "about 4 minutes" if fast else "about 15 minutes on 2 cores (7 piles of 300 s)"),
        ExperimentPlan("phase-diagram", "phase_diagram", "phase_diagram.csv", ("--fast",) if fast else (),
                       _grid(flux_cm3_s=pd.fluxes, seed=pd.seeds),
                       "about a minute" if fast else
                       "about 40 minutes on 2 cores (8 piles of 500 cm^3, 5-13 minutes each on one core)"),
        ExperimentPlan("hele-shaw", "hele_shaw", "hele_shaw.csv",
                       ("--fast", "--duration", "60") * fast +   # 60 s: the 20 s of --fast show no transition
                       ("--fluxes", join(hs_f), "--gaps", join(hs_w), "--seeds", join(hs_s)),
                       _grid(gap_cm=hs_w, flux_cm3_s=hs_f, seed=hs_s),
                       "about a minute" if fast else "about 15 minutes on 2 cores"),
    ]
    if not fast:   # the feeding heights take 5 minutes, the convergence runs 20, the two-size heaps 3-10: full only
        hs_h = (1.0, 2.0, 4.0)   # H8: x_ci against the feeding height at w = 4 mm
        out.append(ExperimentPlan("hele-shaw", "hele_shaw_height", "hele_shaw.csv",
                                  ("--fluxes", "0.125,0.25", "--gaps", "0.4", "--heights", join(hs_h),
                                   "--seeds", join(hs_s)),
                                  _grid(gap_cm=(0.4,), flux_cm3_s=(0.125, 0.25), drop_height_cm=hs_h, seed=hs_s),
                                  "about 5 minutes on 2 cores (12 heaps of 300 s)", key="hele-shaw-height"))
        out.append(ExperimentPlan("convergence", "convergence", "runs.csv", (),
                                  tuple({"run": p.name} for p in convergence.plan(fast=False)),
                                  "about 20 minutes on one core"))
        out.append(ExperimentPlan("segregation", "segregation", "segregation.csv",
                                  ("--shares", "0.15,0.3,0.5", "--seeds", "1,2"),
                                  _grid(coarse_share=(0.0, 0.15, 0.3, 0.5), seed=(1, 2)),
                                  "about 10 minutes on 2 cores (8 heaps of 150 s)"))
    return out


def read_table(path: Path) -> list[dict]:
    """A CSV table's rows, numbers as floats (empty cells NaN), other cells as text."""
    with open(path, newline="") as fh:
        rows = list(csv.DictReader(fh))
    return [{k: _number(v) for k, v in row.items()} for row in rows]


def _number(text):
    if text is None or text == "":
        return math.nan
    try:
        return float(text)
    except ValueError:
        return text


def _holds(row: dict, point: dict) -> bool:
    for key, want in point.items():
        have = row.get(key)
        if isinstance(want, str) or isinstance(have, str):
            if str(have) != str(want):
                return False
        elif have is None or not math.isclose(float(have), float(want), rel_tol=1e-9, abs_tol=1e-12):
            return False
    return True


def missing_points(folder: Path, plan: ExperimentPlan) -> str:
    """Why ``folder`` cannot stand for ``plan`` (``""`` when it can: it is complete and its plan matches)."""
    table = Path(folder) / plan.table
    if not table.is_file():
        return f"{table} does not exist"
    manifest = Path(folder) / MANIFEST
    if manifest.is_file():
        recorded = json.loads(manifest.read_text())
        if list(recorded.get("args", [])) != list(plan.args):
            return f"{folder} ran another plan ({shlex.join(recorded.get('args', []))!r})"
        if not recorded.get("complete"):
            return f"{folder} is unfinished"
    rows = read_table(table)
    lacking = [p for p in plan.points if not any(_holds(r, p) for r in rows)]
    if lacking:
        return f"{table} lacks {len(lacking)} of the plan's {len(plan.points)} points (e.g. {lacking[0]})"
    unfinished = [r for r in inner_runs(folder, rows) if r.status() != "complete"]
    if unfinished:
        return f"{unfinished[0].path} is not complete"
    return ""


def inner_runs(folder: Path, rows: list[dict]) -> list[RunDir]:
    """The run folders a table names that lie inside ``folder`` and exist (a committed folder keeps none)."""
    root = Path(folder).resolve()
    runs = []
    for row in rows:
        path = row.get("run_dir")
        if not isinstance(path, str):
            continue
        run = Path(path)
        try:
            run.resolve().relative_to(root)
        except ValueError:
            continue
        if run.is_dir():
            runs.append(RunDir(run))
    return runs


@dataclass
class Source:
    """Where an experiment's outputs came from: the folder, whether it ran, the command that writes it."""

    plan: ExperimentPlan
    folder: Path
    ran: bool
    command: str
    note: str = ""

    @property
    def generation(self) -> int | None:
        """The generation of the rules its folder records (None: generation 7 or older)."""
        return read_record(self.folder)

    @property
    def older(self) -> str:
        """``''`` when it was measured on this code's rules, else that generation in words."""
        return "" if self.generation == GENERATION else describe(self.generation)


def obtain(plan: ExperimentPlan, out: Path, *, reuse: Path | None, resume: bool, run_options: tuple) -> Source:
    """Reuse the experiment's folder (``reuse/FOLDER``, then ``out/FOLDER``) or run it into ``out/FOLDER``."""
    if reuse is not None:
        theirs = Path(reuse) / plan.folder
        why = missing_points(theirs, plan)
        if not why:
            return Source(plan, theirs, False, plan.command(theirs),
                          "reused" + ("" if (theirs / MANIFEST).is_file() else
                                      ": no report_plan.json, so matched by its table's points only"))
    mine = Path(out) / plan.folder
    why = missing_points(mine, plan)
    if not why:
        return Source(plan, mine, False, plan.command(mine), "reused")
    if mine.exists() and any(mine.iterdir()):
        manifest = mine / MANIFEST
        recorded = json.loads(manifest.read_text()).get("args") if manifest.is_file() else None
        if recorded is not None and list(recorded) != list(plan.args):
            raise SceneError(f"{mine} holds the {plan.name} experiment of another plan ({shlex.join(recorded)}); "
                             "use another --out or remove that folder.")
        if not resume:
            raise SceneError(f"{mine} holds an unfinished {plan.name} experiment ({why}); pass --resume to "
                             "continue it.")
    run_experiment(plan, mine, resume=resume, run_options=run_options)
    return Source(plan, mine, True, plan.command(mine), "ran")


def run_experiment(plan: ExperimentPlan, folder: Path, *, resume: bool, run_options: tuple) -> None:
    """Run ``ca-river experiment NAME`` into ``folder`` in this process, with its manifest around it."""
    from ca_river import cli

    folder.mkdir(parents=True, exist_ok=True)
    write_json(folder / MANIFEST, {"experiment": plan.name, "args": list(plan.args), "complete": False})
    accepted = cli.EXPERIMENT_HELP[plan.name][3]
    extra = []
    for option, flag, value in run_options:
        if option in accepted and value is not None:
            extra += [flag] if value is True else [flag, str(value)]
    if resume and "resume" in accepted and (folder / "sweep" / "results.csv").exists():
        extra.append("--resume")
    status = cli.main(["experiment", plan.name, "--out", str(folder), *plan.args, *extra])
    if status != 0:
        raise SceneError(f"the {plan.name} experiment stopped with exit status {status}; its folder is {folder}.")
    write_json(folder / MANIFEST, {"experiment": plan.name, "args": list(plan.args), "complete": True})
    why = missing_points(folder, plan)
    if why:
        raise SceneError(f"the {plan.name} experiment finished but {why}.")
