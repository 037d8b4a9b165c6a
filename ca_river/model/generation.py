"""The model's generation: which rules a result was measured on.

Every change that moves the bits of a run at the scene defaults starts a new generation.
``summary.json`` and each experiment's folder (``model_generation.json``) record the
generation they ran on; the report marks every number read from an older one, and a sweep
does not resume a run of another generation into a new table. ``tests/test_generation.py``
runs :data:`FINGERPRINT_SCENE` and compares the hash of its state with :data:`FINGERPRINT`,
so bits that move without a new generation fail the suite.

Examples
--------
>>> from ca_river.model.generation import GENERATION, HISTORY
>>> GENERATION in HISTORY
True
"""

from __future__ import annotations

import hashlib
import json
from pathlib import Path

import numpy as np

#: The generation of the rules in this code.
GENERATION = 10

#: What each generation changed (a folder without a record is from generation 7 or older).
HISTORY = {
    7: "sessions 1-7: saltation by a flight counter; erosion floored to whole quanta; velocities "
       "rounded towards zero; the heading reset and the ground failing once per step",
    8: "session 8: the stirred jet cells (rules.impact_zone) by default; the erosion's lift rounded "
       "stochastically; velocities rounded to the nearest unit; the heading and failure at a rate per "
       "second (rules.heading_time_s, rules.failure_time_s)",
    9: "session 10: half the erosion rate (rules.erosion_per_s 22.58 /s, 0.05 per default step), which "
       "made the river scene steady in 5 seeds of 7 and opened the continuous window on grown piles",
    10: "session 11: rate-limited deposition of thick, sideways-confined ponds (rules.deposition_per_s "
        "13.545 /s, 0.03 per default step, a constant rate, rules.deposition_confined with "
        "deposition_side_cm 0.008), which made x_ci grow as F^1.06 in the strip on seeds 1-2 (F^0.69 on "
        "seeds 3-4, session 13) and the continuous "
        "window wide at F = 1 and absent above, at the cost of omega ~ r^-2 in the 300-s piles",
}

#: The folder file that records an experiment's generation.
RECORD = "model_generation.json"

#: The scene, keys and steps whose final state :data:`FINGERPRINT` hashes (every rule at its
#: default, saltation and the crater included; about a second on one core).
FINGERPRINT_SCENE = ("bcii", ("lattice.size_cm=3", "run.seed=2"), 1500)

#: sha256 (first 16 hex digits) of the fingerprint scene's static, mobile and velocity fields.
FINGERPRINT = "b0897575ee6e6775"


def state_fingerprint(state: dict) -> str:
    """The first 16 hex digits of the sha256 of a state's static, mobile and velocity fields."""
    digest = hashlib.sha256()
    for key in ("static", "mobile", "vel_x", "vel_y"):
        digest.update(np.ascontiguousarray(state[key], dtype=np.int64).tobytes())
    return digest.hexdigest()[:16]


def write_record(folder: Path) -> None:
    """Record in ``folder`` that what it holds is measured on this code's generation."""
    from ca_river.running.io import write_json

    Path(folder).mkdir(parents=True, exist_ok=True)
    write_json(Path(folder) / RECORD, {"generation": GENERATION, "rules": HISTORY[GENERATION]})


def read_record(folder: Path) -> int | None:
    """The generation ``folder`` records, or None where it records none (generation 7 or older)."""
    try:
        return int(json.loads((Path(folder) / RECORD).read_text())["generation"])
    except (OSError, ValueError, KeyError, TypeError):
        return None


def describe(generation: int | None) -> str:
    """A generation in words, e.g. ``'generation 7 or older (no record)'``."""
    if generation is None:
        return f"generation {min(HISTORY)} or older (no record)"
    return f"generation {generation}"
