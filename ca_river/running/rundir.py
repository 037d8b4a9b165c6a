"""A run folder: the names of the files a run writes, and their readers, in one place.

A run folder holds the run's own resolved ``scene.toml``, its ``timeseries.csv``,
``snapshots/snap_STEP.npz``, a ``checkpoint.npz`` while it is unfinished, its
``summary.json`` (with its ``status``) once it stopped, and where asked for ``frames/``,
``pile.gif`` and (a Hele-Shaw cell) ``spatiotemporal.npz`` and ``.png``. Everything that
reads or writes one of these files names it through :class:`RunDir`.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from ca_river.errors import SceneError
from ca_river.running.io import read_columns, read_npz


class _File:
    """A file of a run folder by its name: on a :class:`RunDir`, the path of that file in it."""

    def __init__(self, name: str):
        self.name = name

    def __get__(self, run, owner=None):
        return self if run is None else run.path / self.name


class RunDir:
    """The files of one run folder and their readers.

    Parameters
    ----------
    path : str or Path
        The run folder (it need not exist yet: the paths are names, the readers read).

    Examples
    --------
    >>> import tempfile
    >>> from ca_river.model.scene import dumps_scene, load_scene
    >>> from ca_river.running.io import atomic_write_text, write_csv, write_json
    >>> run = RunDir(tempfile.mkdtemp())
    >>> run.status() is None, run.snapshots()
    (True, [])
    >>> atomic_write_text(run.scene_path, dumps_scene(load_scene("bcii")[0]))
    >>> write_csv(run.timeseries_path, ["time_s", "regime"], [{"time_s": 0.5, "regime": "unstable"}])
    >>> write_json(run.summary_path, {"status": "complete"})
    >>> run.scene()["material"]["rest_angle_deg"], run.status(), run.timeseries()["time_s"].tolist()
    (36.5, 'complete', [0.5])
    >>> run.snapshot_path(12).relative_to(run.path).as_posix()
    'snapshots/snap_000000012.npz'
    """

    SCENE = "scene.toml"
    SUMMARY = "summary.json"
    TIMESERIES = "timeseries.csv"
    CHECKPOINT = "checkpoint.npz"
    SNAPSHOTS = "snapshots"
    FRAMES = "frames"
    GIF = "pile.gif"
    SPATIOTEMPORAL = "spatiotemporal.npz"
    SPATIOTEMPORAL_PNG = "spatiotemporal.png"

    def __init__(self, path):
        self.path = Path(path)

    def __repr__(self) -> str:
        return f"RunDir({str(self.path)!r})"

    # -- the names ------------------------------------------------------------------
    scene_path = _File(SCENE)
    summary_path = _File(SUMMARY)
    timeseries_path = _File(TIMESERIES)
    checkpoint_path = _File(CHECKPOINT)
    gif_path = _File(GIF)
    spatiotemporal_path = _File(SPATIOTEMPORAL)
    spatiotemporal_png_path = _File(SPATIOTEMPORAL_PNG)
    frames_dir = _File(FRAMES)

    def snapshot_path(self, step: int) -> Path:
        """The snapshot of step ``step``; zero-padded so that the names sort in time."""
        return self.path / self.SNAPSHOTS / f"snap_{step:09d}.npz"

    def frame_path(self, snapshot: Path) -> Path:
        """The rendered frame of a snapshot: ``frames/frame_STEP.png``."""
        return self.frames_dir / (Path(snapshot).stem.replace("snap_", "frame_") + ".png")

    def outputs(self) -> list[Path]:
        """Every file a run writes here, the checkpoint included (what a forced restart removes)."""
        files = [self.checkpoint_path, self.summary_path, self.timeseries_path, self.gif_path,
                 self.spatiotemporal_path, self.spatiotemporal_png_path]
        return files + self.snapshots() + sorted(self.frames_dir.glob("frame_*.png"))

    # -- the readers ----------------------------------------------------------------
    def scene(self) -> dict:
        """The run's own resolved scene (its ``scene.toml``), the one the run ran with."""
        from ca_river.model.scene import load_scene

        return load_scene(str(self.scene_path))[0]

    def scene_text(self) -> str | None:
        """The text of ``scene.toml``, or None when there is none."""
        return self.scene_path.read_text() if self.scene_path.is_file() else None

    def summary(self) -> dict:
        """``summary.json`` (raises OSError or ValueError when it is missing or unreadable)."""
        return json.loads(self.summary_path.read_text())

    def status(self) -> str | None:
        """The ``status`` of ``summary.json``, or None when there is no readable one."""
        try:
            return self.summary().get("status")
        except (OSError, ValueError, AttributeError):
            return None

    def has_checkpoint(self) -> bool:
        """Whether the run is unfinished: it left a checkpoint to continue from."""
        return self.checkpoint_path.is_file()

    def checkpoint(self) -> dict[str, np.ndarray]:
        return read_npz(self.checkpoint_path)

    def timeseries(self) -> dict:
        """The columns of ``timeseries.csv`` (:func:`ca_river.running.io.read_columns`)."""
        return read_columns(self.timeseries_path)

    def snapshots(self) -> list[Path]:
        """The snapshot files, oldest first."""
        return sorted((self.path / self.SNAPSHOTS).glob("snap_*.npz"))

    def last_snapshot(self) -> dict[str, np.ndarray]:
        """The newest snapshot's arrays (``static_cm``, ``mobile_cm``, ``time_s``, ``dx_cm``)."""
        snaps = self.snapshots()
        if not snaps:
            raise SceneError(f"{self.path} has no {self.SNAPSHOTS}/snap_*.npz.")
        return read_npz(snaps[-1])
