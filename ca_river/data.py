"""Where the built-in data lives: the ``rules/`` presets and the ``ca_river/scenes/`` scenes.

The scenes are package data and travel in the wheel as they are; the presets are the
top-level ``rules/`` folder in a source checkout, and a wheel carries a copy under
``ca_river/_data/rules`` (see ``pyproject.toml``), so a plain ``pip install .`` finds both.
"""

from __future__ import annotations

from pathlib import Path

_PACKAGE = Path(__file__).resolve().parent
_FOLDERS = {
    "rules": (_PACKAGE / "_data" / "rules", _PACKAGE.parent / "rules"),
    "scenes": (_PACKAGE / "scenes",),
}


def folder(kind: str) -> Path | None:
    """The folder holding the built-in ``kind`` ('rules' or 'scenes'), or None."""
    for candidate in _FOLDERS[kind]:
        if candidate.is_dir():
            return candidate
    return None


def names(kind: str) -> list[str]:
    """Names of the built-in files of ``kind``, sorted."""
    where = folder(kind)
    return sorted(p.stem for p in where.glob("*.toml")) if where else []


def find(kind: str, name: str) -> Path | None:
    """The built-in file ``name`` of ``kind``, or None when there is none."""
    where = folder(kind)
    if where is None or "/" in name or "\\" in name or name.startswith("."):
        return None
    path = where / f"{name}.toml"
    return path if path.is_file() else None
