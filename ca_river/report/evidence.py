"""What a report measures from: each experiment's tables, side files and (where kept) run folders."""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path

from ca_river.report.plan import Source, inner_runs, read_table
from ca_river.running.rundir import RunDir

#: The tables each experiment writes, by the report's name for its plan (ExperimentPlan.id).
TABLES = {"kinematics": ("kinematics.csv",), "phase-diagram": ("phase_diagram.csv", "phase_runs.csv"),
          "hele-shaw": ("hele_shaw.csv",), "hele-shaw-height": ("hele_shaw.csv",),
          "convergence": ("convergence.csv", "runs.csv", "seed_scatter.csv"), "segregation": ("segregation.csv",)}
#: Side files in JSON, by experiment name (the kinematics experiment's omega windows, row by row).
SIDE_FILES = {"kinematics": ("windows.json",)}


@dataclass
class Outputs:
    """One experiment's outputs as read.

    Parameters
    ----------
    source : Source
        Where they came from and the command that writes them.
    tables : dict
        Rows of each table by file name (numbers as floats, empty cells NaN).
    side : dict
        Parsed JSON side files by file name (absent ones left out).
    runs : dict
        The run folders inside the experiment's folder, by the ``run_dir`` text of a row.
    """

    source: Source
    tables: dict = field(default_factory=dict)
    side: dict = field(default_factory=dict)
    runs: dict = field(default_factory=dict)

    def rows(self, table: str | None = None) -> list[dict]:
        """The rows of a table (the experiment's first table by default)."""
        return self.tables.get(table or TABLES[self.source.plan.id][0], [])

    def run_of(self, row: dict) -> RunDir | None:
        """The run folder behind a row, where it is kept inside the experiment's folder."""
        return self.runs.get(row.get("run_dir"))

    def figure(self, name: str) -> Path | None:
        """A figure the experiment drew, where it exists."""
        path = self.source.folder / name
        return path if path.is_file() else None


def read_outputs(source: Source) -> Outputs:
    """The tables, side files and inner run folders of one experiment's folder."""
    name = source.plan.id
    out = Outputs(source)
    for table in TABLES[name]:
        path = source.folder / table
        if path.is_file():
            out.tables[table] = read_table(path)
    for side in SIDE_FILES.get(name, ()):
        path = source.folder / side
        if path.is_file():
            out.side[side] = json.loads(path.read_text())
    rows = [r for rows in out.tables.values() for r in rows]
    for run in inner_runs(source.folder, rows):
        for row in rows:
            if isinstance(row.get("run_dir"), str) and Path(row["run_dir"]).resolve() == run.path.resolve():
                out.runs[row["run_dir"]] = run
    return out
