"""Output files, each replaced atomically: a reader never sees a half-written file."""

from __future__ import annotations

import csv
import io
import json
import math
import os
import tempfile
from pathlib import Path

import numpy as np


def _umask() -> int:
    mask = os.umask(0o022)
    os.umask(mask)
    return mask


#: The mode of every output file: what ``open()`` would give (0644 under the usual umask 022),
#: not the 0600 of a temporary file.
FILE_MODE = 0o666 & ~_umask()


def atomic_write_bytes(path: Path, data: bytes) -> None:
    """Write ``data`` to a temporary file beside ``path``, then rename it over ``path``."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    try:
        os.fchmod(fd, FILE_MODE)
        with os.fdopen(fd, "wb") as fh:
            fh.write(data)
            fh.flush()
            os.fsync(fh.fileno())
        os.replace(tmp, path)
    except BaseException:
        try:
            os.unlink(tmp)
        except FileNotFoundError:
            pass
        raise


def atomic_write_text(path: Path, text: str) -> None:
    atomic_write_bytes(path, text.encode("utf-8"))


def write_json(path: Path, obj) -> None:
    """Standard JSON (NaN and infinities become null), replaced atomically."""
    atomic_write_text(path, json.dumps(_finite(obj), indent=2, allow_nan=False) + "\n")


def _finite(obj):
    if isinstance(obj, float):
        return obj if math.isfinite(obj) else None
    if isinstance(obj, dict):
        return {k: _finite(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [_finite(v) for v in obj]
    return obj


def write_csv(path: Path, columns: list[str], rows: list[dict]) -> None:
    """A whole CSV file (header and rows), replaced atomically."""
    buf = io.StringIO()
    writer = csv.DictWriter(buf, fieldnames=columns, lineterminator="\n")
    writer.writeheader()
    for row in rows:
        writer.writerow({k: _fmt(row.get(k, "")) for k in columns})
    atomic_write_text(path, buf.getvalue())


def _fmt(value):
    """A cell of a CSV row: floats to 12 significant digits (no binary noise such as
    ``0.7000000000000001`` from ``7 * 0.1``; far finer than any measured quantity),
    numpy scalars as plain numbers.

    >>> _fmt(np.float64(0.1)), _fmt(7 * 0.1), _fmt(np.int64(3)), _fmt("bcii"), _fmt(float("nan"))
    ('0.1', '0.7', 3, 'bcii', 'nan')
    """
    if isinstance(value, np.generic):   # a numpy scalar's repr is "np.float64(...)", not a number
        value = value.item()
    if isinstance(value, float):
        return repr(float(f"{value:.12g}")) if math.isfinite(value) else repr(value)
    return value


def write_npz(path: Path, **arrays) -> None:
    """A compressed .npz of plain arrays (no pickled objects), replaced atomically."""
    buf = io.BytesIO()
    np.savez_compressed(buf, **{k: np.asarray(v) for k, v in arrays.items()})
    atomic_write_bytes(path, buf.getvalue())


def read_npz(path: Path) -> dict[str, np.ndarray]:
    """Load an .npz written by :func:`write_npz`, refusing pickled content."""
    with np.load(path, allow_pickle=False) as data:
        return {k: data[k] for k in data.files}


def read_columns(path) -> dict:
    """The columns of a CSV file such as a run's time series as arrays: text for ``regime``,
    floats otherwise (NaN for an empty cell). Refuses an empty file in one sentence."""
    from ca_river.errors import SceneError

    with open(path, newline="") as fh:
        rows = list(csv.DictReader(fh))
    if not rows:
        raise SceneError(f"{path} has no rows.")
    out = {}
    for key in rows[0]:
        if key == "regime":
            out[key] = np.array([r[key] for r in rows])
        else:
            out[key] = np.array([float(r[key]) if r[key] not in ("", "nan") else np.nan for r in rows])
    return out
