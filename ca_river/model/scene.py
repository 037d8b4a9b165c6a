"""Scenes: TOML files in the paper's units, with every key typed, ranged and defaulted.

A scene is a two-level TOML document (``[section]`` then ``key = value``). Every
key below has a default, a unit and a one-line meaning; :func:`resolve_scene`
fills the defaults in, applies the rule preset and any ``--set`` overrides, and
refuses anything it does not know with one sentence naming the key.

Examples
--------
>>> scene = resolve_scene({"source": {"flux_cm3_s": 0.2}})
>>> scene["source"]["flux_cm3_s"], scene["material"]["rest_angle_deg"]
(0.2, 36.5)
>>> resolve_scene({"source": {"flux_cm3_s": -1}})
Traceback (most recent call last):
...
ca_river.errors.SceneError: source.flux_cm3_s = -1 is out of range: it must be at least 0 and at most 100 (cm^3/s).
"""

from __future__ import annotations

import copy
import math
import tomllib
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from ca_river.errors import SceneError
from ca_river import data


@dataclass(frozen=True)
class Key:
    """One scene key: its default, type, unit, meaning and accepted range."""

    default: Any
    kind: type
    unit: str
    meaning: str
    lo: float | None = None
    hi: float | None = None
    choices: tuple[str, ...] | None = None
    lo_open: bool = False


INF = math.inf

SCHEMA: dict[str, dict[str, Key]] = {
    "run": {
        "duration_s": Key(60.0, float, "s", "simulated time to run", 0.0, 1e7, lo_open=True),
        "seed": Key(1, int, "-", "seed of every random number of the run", 0, 2**31 - 1),
        "mirror": Key(False, bool, "-", "reflect the run's random fields (the scatter of Phi0 and every step's rounding draws) about the midline x = 0: a scene symmetric about that line then runs as the exact mirror image (x -> -x) of the unreflected run, its river turning the other way"),
        "sample_every_s": Key(0.5, float, "s", "interval between rows of timeseries.csv", 0.0, 1e6, lo_open=True),
        "snapshot_every_s": Key(5.0, float, "s", "interval between snapshots (and GIF frames)", 0.0, 1e7, lo_open=True),
        "checkpoint_every_s": Key(30.0, float, "s", "simulated time between checkpoints (the state to resume from)", 0.0, 1e7, lo_open=True),
    },
    "lattice": {
        "dx_cm": Key(0.1, float, "cm", "cell size (a numerical setting, not physics)", 0.005, 5.0),
        "size_cm": Key(12.0, float, "cm", "side of the square lattice: the table or the cell", 0.0, 1e4, lo_open=True),
    },
    "source": {
        "flux_cm3_s": Key(0.5, float, "cm^3/s", "volume flux F poured by the funnel (refused where the rolling layer that carries it off the jet, F dx / (A vmax) over the jet's cells A, is thicker than 0.6 run-outs: at most 2.1 at the defaults, issue 15)", 0.0, 100.0),
        "drop_height_cm": Key(2.0, float, "cm", "funnel exit above the pile tip; sets the impact speed", 0.0, 100.0),
        "jet_radius_cm": Key(0.15, float, "cm", "radius of the falling jet where it hits the pile", 0.0, 100.0),
        "x_cm": Key(0.0, float, "cm", "impact point, x from the lattice centre", -1e4, 1e4),
        "y_cm": Key(0.0, float, "cm", "impact point, y from the lattice centre", -1e4, 1e4),
        "pour_s": Key(INF, float, "s", "the funnel pours until this time (inf: the whole run)", 0.0, INF),
    },
    "material": {
        "rest_angle_deg": Key(36.5, float, "deg", "rest angle Phi0: static ground fails above it (scenes below 20 deg are refused: their piles came out 2-3 deg flatter than Phi1, issue 15)", 1.0, 80.0),
        "stop_angle_deg": Key(33.0, float, "deg", "stop angle Phi1: moving grains stop below it", 1.0, 80.0),
        "runout_cm": Key(0.4, float, "cm", "run-out delta_r of flowing grains on the flat floor", 0.0, 100.0, lo_open=True),
        "saltation_cm": Key(0.6, float, "cm", "distance a grain saltates from the impact point before it can settle", 0.0, 1e4),
        "restitution": Key(0.35, float, "-", "share of the impact speed a grain keeps when it bounces", 0.0, 1.0),
        "h_stop_cm": Key(0.04, float, "cm", "thin-layer scale c of h_stop(s) = c (tan Phi0 - s)/(s - tan Phi1) (about two grains): a slow layer thinner than h_stop(slope) stops", 0.0, 10.0),
        "stop_speed_cm_s": Key(4.4, float, "cm/s", "grains slower than this may settle (default sqrt(g d), d = 0.2 mm: too slow to climb over the next grain; at least 0.3: at 0.1 and 0 the pile's flank came out at 0 and 19 deg, issue 15)", 0.3, 1e3),
    },
    "grains": {
        "two_sizes": Key(False, bool, "-", "two grain classes (issue 18): fine, the material above (d about 0.2 mm), and coarse; the rolling layer and the static surface carry their coarse quanta, with species-dependent stopping and kinetic sieving (off: one size, nothing compiled)"),
        "coarse_share": Key(0.3, float, "-", "volume share of coarse grains in the poured sand (grains.two_sizes only)", 0.0, 1.0),
        "size_ratio": Key(2.0, float, "-", "coarse grain diameter over fine grain diameter; h_stop grows with the layer's mean diameter (grains.two_sizes only)", 1.0, 10.0),
        "coarse_size_cm": Key(0.04, float, "cm", "coarse grain diameter: the thickness of the static surface's active layer (grains.two_sizes only)", 0.0, 10.0, lo_open=True),
        "coarse_on_fine_deg": Key(-2.0, float, "deg", "shift of the stopping angles (Phi1, and Phi0 for a layer come to rest) of coarse grains rolling on a fine surface; negative: coarse rolls on (grains.two_sizes only)", -10.0, 10.0),
        "fine_on_coarse_deg": Key(2.0, float, "deg", "shift of the stopping angles of fine grains rolling on a coarse surface; positive: fine is caught (grains.two_sizes only)", -10.0, 10.0),
        "coarse_on_coarse_deg": Key(1.0, float, "deg", "shift of the stopping angles of coarse grains on a coarse surface (the pure coarse species' repose angle against the fine one's; grains.two_sizes only)", -10.0, 10.0),
        "sieve_cm": Key(0.06, float, "cm", "kinetic sieving: a rolling layer thicker than this is sorted, fines at its base, so it deposits its fines first (thinner: mixed, deposits in proportion; grains.two_sizes only); 0: always sorted", 0.0, 10.0),
    },
    "boundary": {
        "kind": Key("bcii", str, "-", "bcii: open table; bci: closed cylinder; box: closed square; hele_shaw: a quasi-2D cell (a flat base lattice.size_cm long, a vertical side wall at x = 0, two glass plates boundary.gap_cm apart, the far end open)", choices=("bcii", "bci", "box", "hele_shaw")),
        "radius_cm": Key(5.0, float, "cm", "cylinder radius (bci only)", 0.0, 1e4, lo_open=True),
        "gap_cm": Key(0.4, float, "cm", "distance w between the glass plates (hele_shaw only); the lattice resolves it with gap_cm / dx_cm cells", 0.0, 100.0, lo_open=True),
        "pour_at_cm": Key(0.5, float, "cm", "distance of the pour line (across the whole gap) from the side wall (hele_shaw only)", 0.0, 1e4),
        "wall_friction": Key(0.0, float, "-", "side-wall friction mu_w of the glass plates (hele_shaw only): the rolling layer's friction gains mu_w * m / w (Taberlet et al. 2003); 0: off, nothing compiled", 0.0, 10.0),
    },
    "rules": {
        "preset": Key("none", str, "-", "rule preset: an ablation of the model, a file in rules/ by name (none: the model itself)"),
        "random": Key(True, bool, "-", "stochastic rounding of moved mass (off: exact floor, for symmetry tests)"),
        "directional": Key(True, bool, "-", "moving mass keeps its velocity (off: it turns to the steepest descent each step)"),
        "thin_layer": Key(True, bool, "-", "slow layers thinner than h_stop(slope) stop between Phi1 and Phi0"),
        "thin_friction": Key(True, bool, "-", "friction of the rolling layer rises from tan(Phi1) towards tan(Phi0) as it thins (mu(h), the inverse of h_stop)"),
        "rest_static": Key(True, bool, "-", "a rolling layer that has come to rest settles on any slope up to Phi0 (static friction), not only below Phi1"),
        "saltation": Key(True, bool, "-", "landing grains bounce off the jet's cells radially outward and fly material.saltation_cm before they can settle (a flight counter), or with rules.impact_zone keep the jet's cells stirred"),
        "impact_zone": Key(True, bool, "-", "with rules.saltation: the rolling layer on the jet's cells neither settles nor brakes (the falling grains keep it stirred) while it is thinner than what the jet lays in one flight time, F (material.saltation_cm / bounce speed) / (pi source.jet_radius_cm^2), in cm at every cell size; the grains land there with the bounce velocity, radially outward; it has no fast state at any cell size or flux (docs/model.md, 'The saltation rule repaired (session 7)'; refused where what the jet lays in one flight time exceeds 0.8 cm, the thickest measured to grow a pile (a point jet's is unbounded)); false: the flight counter of sessions 1-7, whose fast state the jet's cell count picks"),
        "vector_gravity": Key(True, bool, "-", "gravity acts on the layer's velocity as a vector (the 3x3 gradient of h + m): a layer rolling uphill slows down, so a crater's wall can hold moving grains (off: the speed grows with the steepest drop whatever the direction of motion)"),
        "flow_exponent": Key(2, int, "-", "the transport weights are (slope + inertia term)^p: p = 2 concentrates the flow on the steepest path (flow concentration), p = 1 is multiple-flow-direction", 1, 2),
        "erosion_per_s": Key(22.58, float, "1/s", "BCRE exchange rate for moving layers: a layer faster than stop_speed on a bed steeper than Phi1 lifts erosion_per_s * dt * m * (tan s - tan Phi1) / tan Phi1 of its bed per step of dt (at most the excess over Phi1; erosion_per_s * dt at most 1), so a river digs its bed towards Phi1; the default is 0.05 per step of the default time step (2.215 ms), half session 8's rate, which left the river scene's river wandering (docs/model.md, generation 9); 0: off", 0.0, 1e4),
        "thick_cm": Key(0.02, float, "cm", "frozen-side protection: a slow layer thicker than this settles only where its free surface is below Phi1 (rest_static and thin_layer stopping up to Phi0 apply to thinner layers only), and with rules.erosion_per_s only layers thicker than this erode; 0: off", 0.0, 10.0),
        "deposition_per_s": Key(13.545, float, "1/s", "rate-limited deposition of thick ponds (generation 10, issue 14): a slow, moving layer thicker than rules.thick_cm whose free surface is below Phi1 deposits only deposition_per_s * dt * m per step (at least one quantum; with rules.deposition_deficit scaled by (tan Phi1 - tan s) / tan Phi1), not its whole depth, so a fed river's foot stays mobile while a thinly fed one stops (deposition_per_s * dt at most 1); the default 13.545 /s is 0.03 per step of the default time step (docs/model.md, generation 10); 0: off, nothing compiled", 0.0, 1e4),
        "deposition_deficit": Key(False, bool, "-", "with rules.deposition_per_s: true: the pond deposition rate scales with (tan Phi1 - tan s) / tan Phi1 (the BCRE form, an ablation); false (the default): a constant rate, deposition_per_s * dt * m per step"),
        "deposition_confined": Key(True, bool, "-", "with rules.deposition_per_s: the pond rate applies only to a layer confined sideways (both neighbours across its main axis of motion walls or no lower than its free surface less rules.deposition_side_cm), so a channel's layer keeps moving and an open sheet settles whole (the default); false: every pond settles at the rate (an ablation, which let ponds spread on every side of the pile)"),
        "deposition_side_cm": Key(0.008, float, "cm", "with rules.deposition_confined: how much lower a side neighbour's free surface may be and still confine the layer (0.008 cm: a fifth of a grain)", 0.0, 10.0),
        "failure_time_s": Key(0.0022, float, "s", "static ground above its Phi0 fails at most once per this time (a failure front climbs a pile at a speed per second, not a cell per step); at a step of at least this, as at the default step of 2.215 ms, it fails in every step; 0: every step", 0.0, 10.0),
        "heading_time_s": Key(0.0022, float, "s", "how fast a rolling layer's heading turns towards the transport weights' mean direction: by dt / heading_time_s of the way each step (all of it at a step of at least this, as at the default step of 2.215 ms; 0: all of it every step), so the turn per second does not depend on numerics.courant (with rules.directional)", 0.0, 10.0),
        "inertia": Key(2.0, float, "-", "directional memory: a layer at full speed favours its direction by inertia * tan(Phi1) (at most 30: at 100 the flow ignores the pile's slopes and its flank came out at 26 deg against Phi0 = 36.5, issue 15)", 0.0, 30.0),
        "quenched_noise_deg": Key(0.5, float, "deg", "half-width of the cell-to-cell scatter of Phi0", 0.0, 5.0),
        "relax_deg": Key(1.0, float, "deg", "a failing cell relaxes to this far below its Phi0", 0.0, 10.0),
    },
    "observe": {
        "river": Key(True, bool, "-", "write the river's azimuth, omega, share and the foot's helicoid step to timeseries.csv (piles only: a hele_shaw cell writes its foot, flow reach and stop-up fronts instead)"),
        "river_window_s": Key(20.0, float, "s", "trailing window of the least-squares fit that gives omega_rad_s", 0.0, 1e7, lo_open=True),
        "line_height_cm": Key(0.5, float, "cm", "hele_shaw: height above the base of the line along which the heap's foot and the spatio-temporal diagram are read (the paper: 0.5 cm)", 0.0, 1e3, lo_open=True),
        "ladder_window_s": Key(5.0, float, "s", "hele_shaw: window over which the share of samples in which the foot does not advance is taken (the x_ci criterion)", 0.0, 1e6, lo_open=True),
    },
    "numerics": {
        "courant": Key(0.5, float, "-", "largest distance moved per step, in cells; sets the time step (below 0.1 refused: the piles flatten, session 8)", 0.0, 1.0, lo_open=True),
        "skip_frozen": Key(True, bool, "-", "skip 16x16 blocks where nothing moved (the result is the same bit for bit)"),
        "serial_max_cells": Key(4096, int, "cells", "on the CPU, lattices of at most this many cells, and with skip_frozen larger ones while their awake blocks hold at most this many cells, run 64 steps per launch in serial loops (on 2 cores 10x faster at 16^2, 1.4x at 64^2: ca-river bench; the same bits either way); 0: never", 0, 2**31 - 1),
        "quanta_per_cell": Key(256, int, "-", "height quanta per cell size: the mass unit is dx^3/quanta_per_cell (at most 4096: 65536 overflowed, issue 15's stability table)", 8, 4096),
    },
}

#: Cells above this count are refused before any memory is touched.
MAX_CELLS = 16384 * 16384
#: Bytes per cell for the memory check: the engine's fields (about 90) plus the host's
#: copies while sampling and writing snapshots (about 60).
BYTES_PER_CELL = 160


def describe_keys() -> list[tuple[str, Any, str, str]]:
    """Every scene key as ``(dotted_name, default, unit, meaning)``.

    Examples
    --------
    >>> rows = {name: (default, unit) for name, default, unit, _ in describe_keys()}
    >>> rows["source.flux_cm3_s"]
    (0.5, 'cm^3/s')
    """
    return [(f"{s}.{k}", key.default, key.unit, key.meaning) for s, keys in SCHEMA.items() for k, key in keys.items()]


def _range_text(key: Key) -> str:
    parts = []
    if key.lo is not None:
        parts.append(f"{'above' if key.lo_open else 'at least'} {key.lo:g}")
    if key.hi is not None and key.hi != INF:
        parts.append(f"at most {key.hi:g}")
    return " and ".join(parts)


def check_value(name: str, value: Any) -> Any:
    """Check one value against its key; return it in the key's own type.

    Raises :class:`SceneError` with one sentence when the key is unknown or the
    value has the wrong type or lies outside the key's range.
    """
    section, _, key_name = name.partition(".")
    if section not in SCHEMA:
        raise SceneError(f"unknown scene section {section!r} (in {name!r}); known sections: {', '.join(SCHEMA)}.")
    if key_name not in SCHEMA[section]:
        raise SceneError(f"unknown scene key {name!r}; keys of [{section}]: {', '.join(SCHEMA[section])}.")
    key = SCHEMA[section][key_name]
    unit = f" ({key.unit})" if key.unit != "-" else ""
    if key.kind is bool:
        if not isinstance(value, bool):
            raise SceneError(f"{name} must be true or false, not {value!r}.")
        return value
    if key.kind is str:
        if not isinstance(value, str):
            raise SceneError(f"{name} must be a string, not {value!r}.")
        if key.choices and value not in key.choices:
            raise SceneError(f"{name} = {value!r} is not one of {', '.join(key.choices)}.")
        return value
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise SceneError(f"{name} must be a number{unit}, not {value!r}.")
    if key.kind is int:
        if isinstance(value, float):
            if not value.is_integer():
                raise SceneError(f"{name} must be a whole number, not {value!r}.")
            value = int(value)
    else:
        value = float(value)
        if math.isnan(value) or (math.isinf(value) and key.hi != INF):
            raise SceneError(f"{name} = {value!r} is not a finite number{unit}.")
    too_low = key.lo is not None and (value <= key.lo if key.lo_open else value < key.lo)
    too_high = key.hi is not None and value > key.hi
    if too_low or too_high:
        shown = value if isinstance(value, int) else f"{value:g}"
        raise SceneError(f"{name} = {shown} is out of range: it must be {_range_text(key)}{unit}.")
    return value


def _flatten(doc: dict, where: str) -> dict[str, Any]:
    flat = {}
    for section, body in doc.items():
        if section not in SCHEMA:
            raise SceneError(f"unknown scene section {section!r} in {where}; known sections: {', '.join(SCHEMA)}.")
        if not isinstance(body, dict):
            raise SceneError(f"{section!r} in {where} must be a [{section}] table of keys, not a single value.")
        for key_name, value in body.items():
            flat[f"{section}.{key_name}"] = value
    return flat


def parse_set(text: str) -> tuple[str, Any]:
    """Parse one ``--set KEY=VALUE``; the value is read as TOML, else as a bare string.

    Examples
    --------
    >>> parse_set("source.flux_cm3_s=0.25")
    ('source.flux_cm3_s', 0.25)
    >>> parse_set("boundary.kind=bci")
    ('boundary.kind', 'bci')
    """
    name, sep, raw = text.partition("=")
    name = name.strip()
    if not sep or not name:
        raise SceneError(f"--set needs KEY=VALUE, got {text!r}.")
    raw = raw.strip()
    try:
        value = tomllib.loads(f"v = {raw}")["v"]
    except (tomllib.TOMLDecodeError, RecursionError):
        value = raw
    return name, value


def read_toml(path: Path, what: str = "scene") -> dict:
    """Read a TOML file; refuse a missing or malformed one in one sentence."""
    try:
        text = Path(path).read_text(encoding="utf-8-sig")   # a byte-order mark (Windows editors) is dropped
    except FileNotFoundError:
        raise SceneError(f"{what} file {path} does not exist.") from None
    except (OSError, UnicodeDecodeError) as exc:
        raise SceneError(f"{what} file {path} cannot be read: {exc}.") from None
    try:
        return tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise SceneError(f"{what} file {path} is not valid TOML: {exc}.") from None
    except RecursionError:
        raise SceneError(f"{what} file {path} is nested too deeply to be a scene.") from None


def resolve_scene(doc: dict | None = None, sets: list[tuple[str, Any]] | None = None,
                  where: str = "the scene") -> dict[str, dict[str, Any]]:
    """Fill every default in, apply the rule preset, the scene and the overrides; validate.

    Order of precedence, lowest first: schema defaults, the rule preset named by
    ``rules.preset``, the scene document, then ``sets`` (``--set`` overrides).
    """
    scene_flat = _flatten(doc or {}, where)
    set_flat = dict(sets or [])
    for name, value in list(scene_flat.items()) + list(set_flat.items()):
        check_value(name, value)
    preset_name = set_flat.get("rules.preset", scene_flat.get("rules.preset", SCHEMA["rules"]["preset"].default))
    preset_flat = _flatten(load_preset(preset_name), f"rule preset '{preset_name}'")
    preset_flat.pop("rules.preset", None)
    resolved = {s: {k: copy.copy(key.default) for k, key in keys.items()} for s, keys in SCHEMA.items()}
    for layer in (preset_flat, scene_flat, set_flat):
        for name, value in layer.items():
            section, _, key_name = name.partition(".")
            resolved[section][key_name] = check_value(name, value)
    _check_consistency(resolved)
    return resolved


def load_preset(name: str) -> dict:
    """The rule preset ``rules/NAME.toml`` as a scene fragment (its ``description`` dropped); ``none``: {}."""
    if name == "none":
        return {}
    path = data.find("rules", name)
    if path is None:
        raise SceneError(f"rules.preset = {name!r}: no such preset; known presets: none (the model), {', '.join(data.names('rules'))}.")
    doc = read_toml(path, "rule preset")
    doc.pop("description", None)
    return doc


def _check_consistency(scene: dict) -> None:
    mat, lat, bnd = scene["material"], scene["lattice"], scene["boundary"]
    if mat["stop_angle_deg"] > mat["rest_angle_deg"]:
        raise SceneError(
            f"material.stop_angle_deg = {mat['stop_angle_deg']:g} is above material.rest_angle_deg = "
            f"{mat['rest_angle_deg']:g}: the stop angle Phi1 must not exceed the rest angle Phi0.")
    _check_grains(scene)
    _check_deposition(scene)
    cells_side, across = lattice_shape(scene)
    if cells_side < 8:
        raise SceneError(f"lattice.size_cm / lattice.dx_cm gives {cells_side} cells a side; at least 8 are needed.")
    hele_shaw = bnd["kind"] == "hele_shaw"
    if hele_shaw and across < 1:
        raise SceneError(f"boundary.gap_cm = {bnd['gap_cm']:g} is narrower than one cell (lattice.dx_cm = {lat['dx_cm']:g}); "
                         "use a finer cell or a wider gap.")
    if hele_shaw and abs(bnd["gap_cm"] / lat["dx_cm"] - across) > 1e-6 * across:
        # the flux per unit width is the gap's whole effect: a rounded gap would silently change it
        raise SceneError(f"boundary.gap_cm = {bnd['gap_cm']:g} is not a whole number of cells of lattice.dx_cm = "
                         f"{lat['dx_cm']:g}: the lattice would model a {across * lat['dx_cm']:g} cm gap; "
                         "choose a gap that is a multiple of the cell size.")
    cells = cells_side * across
    need = cells * BYTES_PER_CELL
    avail = available_memory_bytes()
    if cells > MAX_CELLS or (avail is not None and need > avail):
        raise SceneError(
            f"lattice.size_cm / lattice.dx_cm gives {cells_side} x {across} cells, about {need / 2**30:.1f} GiB, "
            f"more than this machine can hold ({(avail or 0) / 2**30:.1f} GiB free).")
    if hele_shaw and bnd["pour_at_cm"] >= lat["size_cm"]:
        raise SceneError(f"boundary.pour_at_cm = {bnd['pour_at_cm']:g} lies beyond the cell's open end "
                         f"(lattice.size_cm = {lat['size_cm']:g} cm).")
    half = lat["size_cm"] / 2
    if bnd["kind"] == "bci" and bnd["radius_cm"] > half:
        raise SceneError(f"boundary.radius_cm = {bnd['radius_cm']:g} does not fit on the lattice: it must be at most lattice.size_cm / 2 = {half:g} cm.")
    src = scene["source"]
    # Heights are i32 quanta: the tallest pile this scene can build must fit with room to spare.
    q_cm = lat["dx_cm"] / scene["numerics"]["quanta_per_cell"]
    open_area = math.pi * bnd["radius_cm"] ** 2 if bnd["kind"] == "bci" else lat["size_cm"] ** 2
    poured = src["flux_cm3_s"] * min(scene["run"]["duration_s"], src["pour_s"])
    tallest_cm = half * math.tan(math.radians(mat["rest_angle_deg"])) * 1.5 + (poured / open_area if bnd["kind"] in ("bci", "box") else 0.0)
    if hele_shaw:   # a heap against the wall, as long as the cell, and its flowing layer
        tallest_cm = lat["size_cm"] * math.tan(math.radians(mat["rest_angle_deg"])) * 1.5
    if tallest_cm / q_cm > 2**30:
        raise SceneError(
            f"numerics.quanta_per_cell = {scene['numerics']['quanta_per_cell']} makes a height quantum of {q_cm:.3g} cm, "
            f"too small to count a pile up to {tallest_cm:.3g} cm tall in 32-bit integers; use fewer quanta per cell.")
    if not hele_shaw and src["jet_radius_cm"] > half:
        # issue 15: a jet as wide as the table rains on all of it and no cone forms (flank -9.6 deg)
        raise SceneError(f"source.jet_radius_cm = {src['jet_radius_cm']:g} is wider than the table (half-size {half:g} cm): "
                         "the funnel's jet would rain on the whole lattice instead of building a pile; use a jet "
                         "radius below lattice.size_cm / 2 (0.15 is the default).")
    if not hele_shaw and (abs(src["x_cm"]) > half or abs(src["y_cm"]) > half):
        raise SceneError(f"the impact point ({src['x_cm']:g}, {src['y_cm']:g}) cm lies off the lattice (half-size {half:g} cm).")
    _check_resolvable(scene)


def _check_deposition(scene: dict) -> None:
    """Refuse the pond deposition rate without the thin layer's friction, where it was measured to flatten
    a pile (docs/model.md, 'Generation 10'): a pond that keeps rolling at tan Phi1 travels down the flank
    as it deposits, and the stability table's 3.2 cm pile came out at 27.0 deg (Phi1 = 33, Phi0 = 36.5)."""
    rules, mat = scene["rules"], scene["material"]
    if rules["deposition_per_s"] <= 0:
        return
    without = [text for text, off in (("rules.thin_friction = false", not rules["thin_friction"]),
                                      ("material.h_stop_cm = 0", mat["h_stop_cm"] <= 0)) if off]
    if without:
        raise SceneError(
            f"rules.deposition_per_s = {rules['deposition_per_s']:g} with {' and '.join(without)} was measured to "
            f"flatten a pile to 27 deg (a pond rolling at tan Phi1 travels down the flank as it deposits); "
            f"set rules.deposition_per_s = 0 too (generation 9's rules), or keep the thin layer's friction.")


def _check_grains(scene: dict) -> None:
    """Refuse stopping-angle shifts that would take a stopping angle to 0 degrees or below."""
    grains, mat = scene["grains"], scene["material"]
    if not grains["two_sizes"]:
        return
    for key in ("coarse_on_fine_deg", "fine_on_coarse_deg", "coarse_on_coarse_deg"):
        if mat["stop_angle_deg"] + grains[key] <= 0.0:
            raise SceneError(f"grains.{key} = {grains[key]:g} takes the stop angle material.stop_angle_deg = "
                             f"{mat['stop_angle_deg']:g} to {mat['stop_angle_deg'] + grains[key]:g} deg; the shifted "
                             "angle must stay above 0.")


#: Cells across the poured pile's radius the flank needs (issue 15: 4.7 cells gave a 33.3 deg flank at
#: Phi0 = 36.5, 3.1 cells 1 deg, 1.6 cells (dx 1.5) 17.8 deg); cells up to COARSE_DX_CM are always accepted.
MIN_PILE_CELLS = 4
COARSE_DX_CM = 0.2
GRAVITY_CM_S2 = 981.0


def _round_up(x: float) -> float:
    """x rounded up to two significant digits (a bound the user can type and that passes)."""
    scale = 10 ** (math.floor(math.log10(x)) - 1)
    return math.ceil(x / scale - 1e-9) * scale


def _round_down(x: float) -> float:
    scale = 10 ** (math.floor(math.log10(x)) - 1)
    return math.floor(x / scale + 1e-9) * scale


#: The jet's rolling layer may be at most this many run-outs thick: between the thickest layers measured
#: right and the thinnest measured wrong (issue 15, Phi0 = 36.5 deg, band 30.5-39: flux 2 on a 12 cm
#: table, 0.55 run-outs, flank 34.7 deg; run-out 0.15 cm on a 3.2 cm table, 0.60, 33.2 deg; flux 2.3,
#: 0.64, 30.3 deg; flux 2.5, 0.69, 28.2 deg; flux 3, 0.83, 27.3 deg; run-out 0.1 cm, 1.1, 27.4 deg).
MAX_JET_LAYER_RUNOUTS = 0.6


def jet_cell_count(scene: dict) -> int:
    """The cells the funnel's jet lands on: those within ``source.jet_radius_cm`` of the impact point (at
    least the nearest), as ``params._make_jet`` picks them, counted on a window about the impact point
    (row by row, from each row's chord, where that window would exceed a million cells).

    Examples
    --------
    >>> jet_cell_count(resolve_scene({}))          # radius 0.15 cm on cells of 0.1 cm
    4
    >>> jet_cell_count(resolve_scene({"lattice": {"dx_cm": 0.05}}))
    32
    """
    import numpy as np

    lat, src, bnd = scene["lattice"], scene["source"], scene["boundary"]
    dx, n = lat["dx_cm"], round(lat["size_cm"] / lat["dx_cm"])
    centre = (n - 1) / 2.0
    ci, cj = centre + src["x_cm"] / dx, centre + src["y_cm"] / dx
    radius = max(src["jet_radius_cm"] / dx, 0.5)
    wall = bnd["radius_cm"] / dx if bnd["kind"] == "bci" else math.inf
    rows = np.arange(max(0, math.floor(ci - radius) - 1), min(n, math.ceil(ci + radius) + 2))
    cols = np.arange(max(0, math.floor(cj - radius) - 1), min(n, math.ceil(cj + radius) + 2))
    if rows.size * cols.size > 1_000_000:     # a wide jet: the chord of each row, clipped to the lattice
        half = np.sqrt(np.maximum(radius ** 2 - (rows - ci) ** 2, 0.0))
        lo, hi = np.maximum(np.ceil(cj - half), 0), np.minimum(np.floor(cj + half), n - 1)
        if math.isfinite(wall):
            w = np.sqrt(np.maximum(wall ** 2 - (rows - centre) ** 2, 0.0))
            lo, hi = np.maximum(lo, np.ceil(centre - w)), np.minimum(hi, np.floor(centre + w))
        return max(int(np.maximum(hi - lo + 1, 0).sum()), 1)
    ii, jj = np.meshgrid(rows, cols, indexing="ij")
    dist = np.hypot(ii - ci, jj - cj)
    inside = dist <= max(radius, dist.min() + 1e-9)
    inside &= np.hypot(ii - centre, jj - centre) <= wall
    return int(inside.sum()) if inside.any() else int((dist == dist.min()).sum())


def _check_jet_layer(scene: dict, vmax: float) -> None:
    """Refuse a jet whose rolling layer would be thicker than the run-out (issue 15).

    Under the jet a layer of thickness h moves at most vmax, so carrying the flux F off the jet's
    cells (area A) takes h = F dx / (A vmax) (a cell sends v dt / dx of its layer a step). Where h
    exceeds the run-out, the flank is poured by one thick flow and comes out flat.
    """
    mat, lat, src = scene["material"], scene["lattice"], scene["source"]
    area = jet_cell_count(scene) * lat["dx_cm"] ** 2
    layer = _jet_layer_cm(scene, vmax)
    if layer <= MAX_JET_LAYER_RUNOUTS * mat["runout_cm"]:
        return
    most_flux = MAX_JET_LAYER_RUNOUTS * mat["runout_cm"] * area * vmax / lat["dx_cm"]
    wider = src["jet_radius_cm"]
    while wider < lat["size_cm"] and _jet_layer_cm(dict(scene, source=dict(src, jet_radius_cm=wider)), vmax) > \
            MAX_JET_LAYER_RUNOUTS * mat["runout_cm"]:
        wider = _round_up(max(wider, lat["dx_cm"] / 4) * 1.1)
    raise SceneError(
        f"source.flux_cm3_s = {src['flux_cm3_s']:g} lands on {area / lat['dx_cm'] ** 2:.0f} jet cells of lattice.dx_cm = "
        f"{lat['dx_cm']:g} ({area:.3g} cm^2), so the rolling layer that carries it off at the top speed vmax = {vmax:.3g} cm/s "
        f"(material.runout_cm = {mat['runout_cm']:g}) is about {layer:.2g} cm thick, more than {MAX_JET_LAYER_RUNOUTS:g} "
        f"run-outs: the flank is then poured by one thick flow and comes out flat (28 deg against Phi0 = 36.5 at "
        f"flux 2.5 on the defaults); use "
        f"source.flux_cm3_s <= {_round_down(most_flux):g}, source.jet_radius_cm >= {wider:g} or material.runout_cm >= "
        f"{_round_up(jet_runout_cm(scene)):g}.")


def _jet_layer_cm(scene: dict, vmax: float) -> float:
    """The thickness h = F dx / (A vmax) of the rolling layer that carries the jet's flux off its cells (cm)."""
    lat = scene["lattice"]
    return scene["source"]["flux_cm3_s"] * lat["dx_cm"] / (jet_cell_count(scene) * lat["dx_cm"] ** 2 * vmax)


def jet_runout_cm(scene: dict) -> float:
    """The shortest run-out whose jet layer is at most :data:`MAX_JET_LAYER_RUNOUTS` run-outs thick:
    h = F dx / (A sqrt(2 g tan Phi1 delta_r)) <= k delta_r, so delta_r >= (F dx / (k A sqrt(2 g tan Phi1)))^(2/3)."""
    lat, mat = scene["lattice"], scene["material"]
    area = jet_cell_count(scene) * lat["dx_cm"] ** 2
    root = math.sqrt(2.0 * GRAVITY_CM_S2 * math.tan(math.radians(mat["stop_angle_deg"])))
    return (scene["source"]["flux_cm3_s"] * lat["dx_cm"] / (MAX_JET_LAYER_RUNOUTS * area * root)) ** (2.0 / 3.0)


#: The lowest rest angle whose pile the model gets right (issue 15, 12 cm table, 10 cm^3, then 2 s at rest,
#: Phi1 = Phi0 - 3 deg or so: 30/27 -> 28.8 deg, 25/22 -> 23.7, 20/17 -> 17.7; 15/12 -> 9.3, 10/8 -> 5.7,
#: 6/5 -> 3.0, 3/2 -> -0.5: below 20 deg the flank comes out 2-3 deg under Phi1).
#: Below this Courant number the model's piles flatten (session 8; docs/model.md).
MIN_COURANT = 0.1
#: The thickest stirred-layer threshold F t / (pi a^2) a pile was measured to grow under (F = 2 at
#: the defaults, 0.78 cm, 34.5 deg; a jet of 0.074 cm, 0.795 cm, 35.2 deg; both 30 s on a 12 cm table);
#: a point jet's is unbounded: its apex never settles while the funnel pours.
MAX_STIRRED_LAYER_CM = 0.8
MIN_REST_ANGLE_DEG = 20.0


def _check_stirred_jet(scene: dict) -> None:
    """Refuse the stirred jet cells (rules.impact_zone) where their threshold h_c = F t / (pi a^2), what
    the jet lays in one flight time, exceeds MAX_STIRRED_LAYER_CM, the thickest a pile was measured to
    grow under (docs/model.md, 'Stiff scenes on generation 8, re-measured (session 9)')."""
    rules, mat, src, bnd = scene["rules"], scene["material"], scene["source"], scene["boundary"]
    if not (rules["saltation"] and rules["impact_zone"] and mat["saltation_cm"] > 0) or bnd["kind"] == "hele_shaw":
        return
    bounce = bounce_speed_cm_s(scene)
    if src["flux_cm3_s"] > 0 and bounce > 0:
        layer = stirred_layer_cm(scene)
        if layer > MAX_STIRRED_LAYER_CM:
            need = math.sqrt(src["flux_cm3_s"] * mat["saltation_cm"] / bounce / (math.pi * MAX_STIRRED_LAYER_CM))
            raise SceneError(
                f"with rules.impact_zone the jet's cells stay stirred while their layer is thinner than what the jet "
                f"lays in one flight time, F t / (pi a^2) = {layer:.3g} cm here (source.jet_radius_cm = "
                f"{src['jet_radius_cm']:g}, material.saltation_cm = {mat['saltation_cm']:g}), more than the "
                f"{MAX_STIRRED_LAYER_CM:g} cm a pile was measured to grow under (a point jet's is unbounded: its apex "
                f"never settles while the funnel pours); use source.jet_radius_cm >= {_round_up(need):g}, a shorter "
                f"material.saltation_cm, or rules.impact_zone = false (the flight counter).")


def stirred_layer_cm(scene: dict) -> float:
    """rules.impact_zone's threshold h_c (cm): the layer the jet lays on its footprint in one flight
    time, F (material.saltation_cm / bounce speed) / A. A is the jet's own area, pi a^2 (a =
    source.jet_radius_cm), or in the Hele-Shaw cell its line across the gap, 2 a w: physical, not the
    cells it lands on, so the threshold is the same at every cell size. Infinite where A or the
    bounce speed is 0."""
    src, mat, bnd = scene["source"], scene["material"], scene["boundary"]
    a = src["jet_radius_cm"]
    area = 2.0 * a * bnd["gap_cm"] if bnd["kind"] == "hele_shaw" else math.pi * a * a
    bounce = bounce_speed_cm_s(scene)
    if area <= 0 or bounce <= 0:
        return math.inf
    return src["flux_cm3_s"] * (mat["saltation_cm"] / bounce) / area


def bounce_speed_cm_s(scene: dict) -> float:
    """The saltating grains' launch speed, restitution sqrt(2 g drop height), capped at vmax (cm/s)."""
    mat, src = scene["material"], scene["source"]
    vmax = math.sqrt(2.0 * GRAVITY_CM_S2 * math.tan(math.radians(mat["stop_angle_deg"])) * mat["runout_cm"])
    return min(mat["restitution"] * math.sqrt(2.0 * GRAVITY_CM_S2 * src["drop_height_cm"]), vmax)


def _check_resolvable(scene: dict) -> None:
    """Refuse scenes the model cannot get right (issue 15): a run-out whose top speed is below the
    stop speed, a jet whose rolling layer is thicker than the run-out, a cell far bigger than the pile
    the scene pours."""
    mat, lat, src, bnd = scene["material"], scene["lattice"], scene["source"], scene["boundary"]
    if mat["rest_angle_deg"] < MIN_REST_ANGLE_DEG:
        raise SceneError(
            f"material.rest_angle_deg = {mat['rest_angle_deg']:g} is below {MIN_REST_ANGLE_DEG:g} deg, where the model's "
            f"piles come out 2-3 deg flatter than their stop angle (measured at 15, 10, 6 and 3 deg: a pile that low is "
            f"only a few flowing layers tall); use material.rest_angle_deg >= {MIN_REST_ANGLE_DEG:g} (36.5 is the default).")
    mu = math.tan(math.radians(mat["stop_angle_deg"]))
    vmax = math.sqrt(2.0 * GRAVITY_CM_S2 * mu * mat["runout_cm"])
    if mat["stop_speed_cm_s"] > vmax:
        need = mat["stop_speed_cm_s"] ** 2 / (2.0 * GRAVITY_CM_S2 * mu)
        if bnd["kind"] != "hele_shaw":
            need = max(need, jet_runout_cm(scene))      # so that the suggested run-out passes the jet check too
        raise SceneError(
            f"material.runout_cm = {mat['runout_cm']:g} gives flowing grains a top speed of {vmax:.3g} cm/s, below "
            f"material.stop_speed_cm_s = {mat['stop_speed_cm_s']:g} (a run-out shorter than about one grain), so every "
            f"moving grain would count as stopped and the flank cannot form; use material.runout_cm >= {_round_up(need):g} "
            f"(0.4 is the default) or a smaller material.stop_speed_cm_s.")
    if bnd["kind"] != "hele_shaw" and src["flux_cm3_s"] > 0:
        _check_jet_layer(scene, vmax)
    if scene["numerics"]["courant"] < MIN_COURANT:
        raise SceneError(
            f"numerics.courant = {scene['numerics']['courant']:g} is below {MIN_COURANT:g}, where the model's piles flatten "
            f"(a 3.2 cm pile's flank at 17 deg at courant 0.05 and 31 deg at 0.075, against 33 deg at 0.1-0.5, "
            f"since session 8's rounding repairs; the cause is not isolated); use numerics.courant >= {MIN_COURANT:g} (0.5 is the default).")
    salt = bounce_speed_cm_s(scene)
    if scene["rules"]["saltation"] and mat["saltation_cm"] > 0 and salt > 0:
        dt = scene["numerics"]["courant"] * lat["dx_cm"] / vmax
        if mat["saltation_cm"] / salt / dt > 2**30:    # the flight counter is i32 steps
            raise SceneError(
                f"source.drop_height_cm = {src['drop_height_cm']:g} with material.restitution = {mat['restitution']:g} "
                f"launches grains at {salt:.3g} cm/s, so saltating material.saltation_cm = {mat['saltation_cm']:g} would "
                f"take more than 2^30 steps; use a larger drop height or material.saltation_cm = 0.")
    _check_stirred_jet(scene)
    if bnd["kind"] == "hele_shaw" or src["flux_cm3_s"] <= 0 or lat["dx_cm"] <= COARSE_DX_CM:
        return
    poured = src["flux_cm3_s"] * min(scene["run"]["duration_s"], src["pour_s"])
    radius = (3.0 * poured / (math.pi * math.tan(math.radians(mat["rest_angle_deg"])))) ** (1.0 / 3.0)
    radius = min(radius, lat["size_cm"] / 2.0)
    if radius < MIN_PILE_CELLS * lat["dx_cm"]:
        raise SceneError(
            f"lattice.dx_cm = {lat['dx_cm']:g} is too coarse for the pile this scene pours (radius about {radius:.2g} cm, "
            f"{radius / lat['dx_cm']:.2g} cells): its flank needs at least {MIN_PILE_CELLS} cells across the radius; use "
            f"lattice.dx_cm <= {_round_down(max(radius / MIN_PILE_CELLS, COARSE_DX_CM)):g} (0.1 is the default).")


def lattice_shape(scene: dict) -> tuple[int, int]:
    """Cells along x and y: a square table, or a Hele-Shaw cell's length by its gap.

    Examples
    --------
    >>> lattice_shape(resolve_scene({"boundary": {"kind": "hele_shaw", "gap_cm": 0.4}, "lattice": {"size_cm": 20.0}}))
    (200, 4)
    """
    lat, bnd = scene["lattice"], scene["boundary"]
    n = round(lat["size_cm"] / lat["dx_cm"])
    if bnd["kind"] == "hele_shaw":
        return n, round(bnd["gap_cm"] / lat["dx_cm"])
    return n, n


def available_memory_bytes() -> int | None:
    """Memory the OS reports as available, or None where it cannot tell."""
    try:
        with open("/proc/meminfo", encoding="ascii") as fh:
            for line in fh:
                if line.startswith("MemAvailable:"):
                    return int(line.split()[1]) * 1024
    except OSError:
        pass
    return None


def load_scene(source: str | Path | None = None, sets: list[str] | None = None) -> tuple[dict, str]:
    """Load a scene by built-in name or path, apply ``--set`` strings, and resolve it.

    Returns the resolved scene and its name.

    Examples
    --------
    >>> scene, name = load_scene("bcii", ["run.duration_s=2"])
    >>> name, scene["run"]["duration_s"], scene["boundary"]["kind"]
    ('bcii', 2.0, 'bcii')
    """
    source = source or "bcii"
    path = Path(source)
    # a folder of the same name (a run or experiment folder called hele_shaw, say) is not a scene
    # file: the built-in scene is meant
    if path.suffix == ".toml" or path.is_file():
        name, where = path.stem, str(path)
    else:
        found = data.find("scenes", str(source))
        if found is None:
            raise SceneError(f"no scene file {str(source)!r} and no built-in scene of that name; built-in scenes: {', '.join(data.names('scenes'))}.")
        path, name, where = found, str(source), f"built-in scene '{source}'"
    doc = read_toml(path)
    doc.pop("description", None)
    parsed = [parse_set(s) for s in (sets or [])]
    return resolve_scene(doc, parsed, where), name


def dumps_scene(scene: dict) -> str:
    """The resolved scene as TOML text, each key with its unit and meaning as a comment."""
    lines = ["# Resolved scene: every key, defaults filled in. Units in the comments."]
    for section, keys in SCHEMA.items():
        lines.append(f"\n[{section}]")
        for key_name, key in keys.items():
            lines.append(f"{key_name} = {_toml_value(scene[section][key_name])}  # [{key.unit}] {key.meaning}")
    return "\n".join(lines) + "\n"


def _toml_value(value: Any) -> str:
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, str):
        return '"' + value.replace("\\", "\\\\").replace('"', '\\"') + '"'
    if isinstance(value, float):
        if math.isinf(value):
            return "inf" if value > 0 else "-inf"
        return repr(value)
    return str(value)
