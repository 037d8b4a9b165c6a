"""Invariants every state of a run must hold, checked at each sample (not each step).

- ``finite``: every field and counter is a finite number;
- ``no negative layer``: static height and rolling layer are >= 0 in every cell;
- ``Courant bound``: no layer moves faster than vmax (``numerics.courant`` cells a step,
  at most one): the time step is inside its Courant bound; the stored velocity is a
  mass-weighted mean of headings of length <= vmax, each component rounded, so
  ``vmax + COURANT_SLACK`` velocity units is the honest bound;
- ``static slope``: no static slope (16-neighbour stencil, as the failure rule measures
  it) is steeper than the cell's own Phi0 by more than :data:`SLOPE_TOLERANCE_DEG`. A
  static cell above its Phi0 fails at the next step, so while grains pour, deposit and
  erode, some cells are above Phi0 for a step (``slope_violations`` in summary.json); the
  tolerance is what one step of the rules creates (measured: docs/model.md, 'Stiff and
  extreme scenes (issue 15)'), a cell beyond it means a rule let the bed get steeper than
  failure can undo.

:func:`check_state` returns the first violation as an :class:`InvariantViolation` whose
message is one sentence naming the invariant, the cell, the time and the scene keys that
likely caused it (:func:`likely_keys`); the runner raises it, after a checkpoint, and the
command line exits with status 3.
"""

from __future__ import annotations

import math

import numpy as np

from ca_river.model.params import INV_DIST, SLOPE_ONE, STENCIL, VEL_ONE

#: Degrees a static slope may exceed its cell's own Phi0 (transiently, for one step).
SLOPE_TOLERANCE_DEG = 10.0
#: Velocity units |v| may exceed vmax by (the rounding of the two components of a heading).
COURANT_SLACK = 2


class InvariantViolation(Exception):
    """A state that breaks an invariant; ``exit_status`` 3, ``message`` one sentence."""

    exit_status = 3

    def __init__(self, invariant: str, message: str, cell: tuple[int, int] | None = None, time_s: float = 0.0):
        super().__init__(message)
        self.invariant, self.message, self.cell, self.time_s = invariant, message, cell, time_s


def static_slope_excess(p, static: np.ndarray) -> np.ndarray:
    """Per cell, the steepest static slope minus the cell's own Phi0, in slope units (<= 0 where it holds)."""
    h = static.astype(np.int64)
    rest = p.rest_slope_field if p.rest_slope_field is not None else np.full(h.shape, p.rest_slope, np.int64)
    wall = p.wall.astype(bool) if p.wall is not None else np.zeros(h.shape, bool)
    pad = 2
    edge = 0 if p.boundary == "bcii" else -1   # off an open table: empty floor; else no neighbour (as max_static_slope)
    big = np.pad(np.where(wall, -1, h), pad, constant_values=edge)
    steepest = np.zeros(h.shape, np.int64)
    for (di, dj), inv in zip(STENCIL, INV_DIST):
        nb = big[pad + di:pad + di + h.shape[0], pad + dj:pad + dj + h.shape[1]]
        steepest = np.maximum(steepest, np.where(nb >= 0, (h - nb) * inv, 0))
    return np.where(wall, np.minimum(steepest - rest, 0), steepest - rest), steepest, rest


def likely_keys(scene: dict, p, invariant: str) -> str:
    """The scene keys that most likely caused a broken ``invariant``, as a clause."""
    mat, num, lat, rules = scene["material"], scene["numerics"], scene["lattice"], scene["rules"]
    if invariant in ("no negative layer", "Courant bound", "finite"):
        if mat["stop_speed_cm_s"] > p.vmax_cm_s:
            return (f"material.runout_cm = {mat['runout_cm']:g} gives a top speed vmax = {p.vmax_cm_s:.3g} cm/s below "
                    f"material.stop_speed_cm_s = {mat['stop_speed_cm_s']:g}")
        return (f"numerics.courant = {num['courant']:g}, material.runout_cm = {mat['runout_cm']:g} (vmax "
                f"{p.vmax_cm_s:.3g} cm/s, dt {p.dt_s * 1e3:.3g} ms) or material.stop_speed_cm_s = {mat['stop_speed_cm_s']:g}")
    if invariant == "species within layer":
        return "none of the grains.* keys: the species bookkeeping of terms/species.py (a bug, please report it)"
    return (f"material.rest_angle_deg = {mat['rest_angle_deg']:g}, rules.quenched_noise_deg = "
            f"{rules['quenched_noise_deg']:g}, rules.erosion_per_s = {rules['erosion_per_s']:g} or lattice.dx_cm = {lat['dx_cm']:g}")


def _where(p, idx: tuple[int, ...]) -> str:
    if len(idx) != 2:
        return f"entry {idx}"
    i, j = idx
    cx = (p.nx - 1) / 2.0 if p.boundary != "hele_shaw" else -0.5
    cy = (p.ny - 1) / 2.0
    return f"cell ({i}, {j}), x = {(i - cx) * p.dx_cm:.2f} cm, y = {(j - cy) * p.dx_cm:.2f} cm"


def check_state(scene: dict, p, state: dict, time_s: float, counters: tuple[int, ...] = ()) -> None:
    """Raise :class:`InvariantViolation` for the first invariant ``state`` breaks (None if all hold).

    ``state``: the engine's integer fields (``Engine.state()``); ``counters``: its exact counters.

    Examples
    --------
    >>> from ca_river.model.scene import resolve_scene
    >>> from ca_river.model.params import make_params
    >>> scene = resolve_scene({"lattice": {"size_cm": 1.6}})
    >>> p = make_params(scene)
    >>> st = {k: np.zeros((p.nx, p.ny), np.int32) for k in ("static", "mobile", "vel_x", "vel_y")}
    >>> check_state(scene, p, st, 0.0)
    >>> st["mobile"][3, 4] = -5
    >>> check_state(scene, p, st, 1.5)
    Traceback (most recent call last):
    ...
    ca_river.running.invariants.InvariantViolation: invariant 'no negative layer' broken: the rolling layer is -0.00195 cm at cell (3, 4), x = -0.45 cm, y = -0.35 cm at t = 1.5 s; likely cause: numerics.courant = 0.5, material.runout_cm = 0.4 (vmax 22.6 cm/s, dt 2.21 ms) or material.stop_speed_cm_s = 4.4.
    """
    def fail(invariant, what, idx):
        idx = tuple(int(v) for v in idx)
        raise InvariantViolation(
            invariant, f"invariant '{invariant}' broken: {what} at {_where(p, idx)} at t = {time_s:.4g} s; "
                       f"likely cause: {likely_keys(scene, p, invariant)}.", idx, time_s)

    for name, a in state.items():
        a = np.asarray(a)
        if a.dtype.kind == "f" and not np.isfinite(a).all():
            fail("finite", f"{name} is not finite", np.unravel_index(np.argmin(np.isfinite(a)), a.shape))
    for c in counters:
        if not math.isfinite(float(c)):
            raise InvariantViolation("finite", f"invariant 'finite' broken: a mass counter is {c} at t = {time_s:.4g} s.",
                                     None, time_s)
    for name, label in (("mobile", "the rolling layer"), ("static", "the static height")):
        a = np.asarray(state[name])
        k = int(np.argmin(a))
        if a.flat[k] < 0:
            fail("no negative layer", f"{label} is {a.flat[k] * p.q_cm:.3g} cm", np.unravel_index(k, a.shape))
    if "mobile_c" in state:
        _check_species(p, state, fail)
    vx, vy = np.asarray(state["vel_x"], np.int64), np.asarray(state["vel_y"], np.int64)
    speed2 = np.where(np.asarray(state["mobile"]) > 0, vx * vx + vy * vy, 0)
    k = int(np.argmax(speed2))
    bound = min(p.vmax, VEL_ONE) + COURANT_SLACK
    if speed2.flat[k] > bound * bound:
        cells = math.sqrt(speed2.flat[k]) / VEL_ONE
        fail("Courant bound", f"a layer moves {cells:.3g} cells a step (numerics.courant = "
                              f"{scene['numerics']['courant']:g}, dt = {p.dt_s * 1e3:.3g} ms)", np.unravel_index(k, speed2.shape))
    excess, steepest, rest = static_slope_excess(p, np.asarray(state["static"]))
    k = int(np.argmax(excess))
    if excess.flat[k] > 0:
        unit = SLOPE_ONE * (p.dx_cm / p.q_cm)
        got = math.degrees(math.atan(steepest.flat[k] / unit))
        phi0 = math.degrees(math.atan(rest.flat[k] / unit))
        if got - phi0 > SLOPE_TOLERANCE_DEG:
            fail("static slope", f"a static slope of {got:.1f} deg exceeds the cell's Phi0 = {phi0:.1f} deg by more "
                                 f"than the {SLOPE_TOLERANCE_DEG:g} deg one step of the rules allows",
                 np.unravel_index(k, excess.shape))


def _check_species(p, state: dict, fail) -> None:
    """grains.two_sizes: each coarse count within its layer (0 <= coarse <= the layer's quanta)."""
    static = np.asarray(state["static"], np.int64)
    active = np.minimum(static, p.active_quanta)
    for name, upper, label in (("mobile_c", np.asarray(state["mobile"], np.int64), "the rolling layer"),
                               ("active_c", active, "the active layer"), ("sub_c", static - active, "the substrate")):
        a = np.asarray(state[name], np.int64)
        bad = (a < 0) | (a > upper)
        if bad.any():
            k = int(np.argmax(bad))
            fail("species within layer", f"{label} holds {a.flat[k]} coarse quanta of {upper.flat[k]}",
                 np.unravel_index(k, a.shape))


#: The speed-cap check (:class:`SpeedCapMonitor`): a run fails where the cap held more than this share of
#: its rolling cells (cap hits per step over the rolling cells) at this many consecutive samples spanning
#: at least CAP_SPAN_S seconds of simulated time, and on average over them (their hits per step over
#: their mean rolling cells). Measured (docs/model.md 'Stiff and extreme scenes (issue 15)'): a pile that
#: forms right sits below 0.01 after its first 0.5 s (0.04-0.14 while it is a few cells wide); the 8-cell
#: table and run-out 0.016 cm hold 0.12-0.13 from the start; the `river` scene at F = 0.25 cm^3/s, a right
#: pile, holds 0.06 on average from 3.0 to 4.2 s while its pile is 1 cm wide (session 6: 0.05 failed it).
CAP_SHARE_LIMIT = 0.10
CAP_SAMPLES = 2
CAP_SPAN_S = 1.0
#: The pour's start-up on a bare table (simulated seconds): the jet meeting the floor holds layers at the
#: cap for a moment (the default scene: 8.3 and 4.8 hits a step in its first two quarter-seconds, none
#: after 0.5 s), so the run's speed-cap warning counts the hits after it.
START_UP_S = 1.0


class SpeedCapMonitor:
    """Stops a run whose speed cap binds in a large share of its rolling cells for a second or more.

    A cap hit is a cell-step where gravity would push a layer past vmax and the cap held it: the
    flow lost momentum the rules did not take. In a few cells by the jet that is harmless; in a
    large share of the rolling layer for a sustained time the flow is not resolved and the flank
    flattens. Checked at samples only: the engine counts the hits, :meth:`check` reads the count.
    """

    #: The monitor's state, in the order a checkpoint keeps it.
    STATE = ("hits", "step", "streak", "since_step", "start_hits", "start_step", "since_hits", "rolling_sum")

    def __init__(self, scene: dict, p):
        self.scene, self.p = scene, p
        self.hits, self.step, self.streak, self.since_step = 0, 0, 0, 0
        self.start_hits, self.start_step = 0, -1     # the count at the first sample after START_UP_S
        self.since_hits, self.rolling_sum = 0, 0     # the streak's first count, and its samples' rolling cells

    def remembered(self) -> dict:
        """The monitor's state for a checkpoint (so a resumed run fails where an unbroken one does)."""
        return {"cap_monitor": np.array([getattr(self, name) for name in self.STATE], np.int64)}

    def restore(self, ckpt: dict) -> None:
        if "cap_monitor" in ckpt:
            for name, value in zip(self.STATE, np.asarray(ckpt["cap_monitor"])):
                setattr(self, name, int(value))

    def rate_after_start_up(self, hits: int, step: int) -> float | None:
        """Cap hits per step from the first sample after :data:`START_UP_S` to ``step`` (None: too early)."""
        if self.start_step < 0 or step <= self.start_step:
            return None
        return (hits - self.start_hits) / (step - self.start_step)

    def share(self, hits: int, step: int, mobile: np.ndarray) -> float:
        """Cap hits per step since the last sample over the rolling cells now."""
        return self._share(hits, step, _rolling_cells(mobile))

    def _share(self, hits: int, step: int, rolling: int) -> float:
        return (hits - self.hits) / max(step - self.step, 1) / rolling

    def check(self, hits: int, step: int, mobile: np.ndarray) -> None:
        """Fold in the sample at ``step`` (``hits``: the engine's count so far); raise :class:`InvariantViolation`
        when the share has been above :data:`CAP_SHARE_LIMIT` long enough, sample by sample and on average."""
        if step <= self.step:
            return
        if self.start_step < 0 and step * self.p.dt_s >= START_UP_S:
            self.start_hits, self.start_step = hits, step
        rolling = _rolling_cells(mobile)
        share = self._share(hits, step, rolling)
        if share <= CAP_SHARE_LIMIT:
            self.streak, self.hits, self.step = 0, hits, step
            return
        if self.streak == 0:
            self.since_step, self.since_hits, self.rolling_sum = self.step, self.hits, 0
        self.streak += 1
        self.rolling_sum += rolling
        self.hits, self.step = hits, step
        dt = self.p.dt_s
        mean = (hits - self.since_hits) / (step - self.since_step) / (self.rolling_sum / self.streak)
        if self.streak >= CAP_SAMPLES and (step - self.since_step) * dt >= CAP_SPAN_S and mean > CAP_SHARE_LIMIT:
            raise InvariantViolation(
                "speed cap", f"the speed cap held {mean:.0%} of the rolling cells on average from t = "
                             f"{self.since_step * dt:.4g} s to {step * dt:.4g} s (more than {CAP_SHARE_LIMIT:.0%} at every "
                             f"sample): the flow is not resolved (held at vmax = {self.p.vmax_cm_s:.3g} cm/s) and the "
                             f"flank flattens; likely because {'; '.join(speed_cap_causes(self.scene, self.p))}.",
                None, step * dt)


def _rolling_cells(mobile: np.ndarray) -> int:
    return max(int(np.count_nonzero(np.asarray(mobile) > 0)), 1)


#: Thresholds of :func:`speed_cap_causes` (measured, docs/model.md 'Stiff and extreme scenes (issue 15)').
#: The flank length over which a flow at Phi0 gains vmax, delta_r tan Phi1 / (tan Phi0 - tan Phi1):
#: 2.9 cm at the defaults (0.3 hits a step), 0.8 cm at Phi0/Phi1 = 3/2, 1.1 cm at 75/70.
SHORT_RUNUP_CM = 1.5
#: The jet's flux density F / A (A: its cells' area) above which the cap binds at the jet: 12.5 cm/s at the
#: defaults, against vmax 22.6 cm/s; flux 40 gives 1000 cm/s.
#: Below SLOW_JET_CM_S the saltation rule can sit in its fast state (docs/model.md: 6.3 cm/s at dx 0.141).
SLOW_JET_CM_S = 10.0
#: Cells across the pile's radius below which its flank is not resolved (lattice.dx_cm).
MIN_PILE_CELLS = 4


def pile_radius_cm(scene: dict, on_table: bool = True) -> float:
    """The radius of the cone at Phi0 holding what the funnel pours in the run (``on_table``: capped at the half table)."""
    src, mat, lat = scene["source"], scene["material"], scene["lattice"]
    poured = src["flux_cm3_s"] * min(scene["run"]["duration_s"], src["pour_s"])
    radius = (3.0 * poured / (math.pi * math.tan(math.radians(mat["rest_angle_deg"])))) ** (1.0 / 3.0)
    return min(radius, lat["size_cm"] / 2.0) if on_table else radius


def speed_cap_causes(scene: dict, p) -> list[str]:
    """The scene's likely reasons for a speed cap that binds often, most likely first (clauses)."""
    mat, src, lat, rules = scene["material"], scene["source"], scene["lattice"], scene["rules"]
    causes = []
    if mat["stop_speed_cm_s"] > p.vmax_cm_s:
        causes.append(f"material.runout_cm = {mat['runout_cm']:g} makes the top speed vmax = {p.vmax_cm_s:.3g} cm/s, "
                      f"below material.stop_speed_cm_s = {mat['stop_speed_cm_s']:g}, so every moving layer runs at the cap")
    t0, t1 = math.tan(math.radians(mat["rest_angle_deg"])), math.tan(math.radians(mat["stop_angle_deg"]))
    runup = mat["runout_cm"] * t1 / (t0 - t1) if t0 > t1 else math.inf
    if mat["runout_cm"] < lat["dx_cm"]:
        causes.append(f"material.runout_cm = {mat['runout_cm']:g} is shorter than one cell (lattice.dx_cm = "
                      f"{lat['dx_cm']:g}): at dx 0.1 a run-out of 0.05 cm gave 2 hits a step and a 10 deg flank")
    if runup < SHORT_RUNUP_CM:
        causes.append(f"the angles Phi0 = {mat['rest_angle_deg']:g} and Phi1 = {mat['stop_angle_deg']:g} deg with "
                      f"material.runout_cm = {mat['runout_cm']:g} let a flow on the flank reach vmax within "
                      f"{runup:.2g} cm (2.9 cm at the defaults)")
    area = len(p.jet_cells) * p.dx_cm ** 2
    density = src["flux_cm3_s"] / area
    if density > p.vmax_cm_s:
        causes.append(f"source.flux_cm3_s = {src['flux_cm3_s']:g} on a jet of {len(p.jet_cells)} cells "
                      f"({area:.3g} cm^2) is {density:.3g} cm/s, more than a layer one cell thick at vmax = "
                      f"{p.vmax_cm_s:.3g} cm/s carries away (its layer is {density * p.dx_cm / p.vmax_cm_s:.2g} cm thick)")
    if pile_radius_cm(scene) < MIN_PILE_CELLS * lat["dx_cm"]:
        causes.append(f"lattice.dx_cm = {lat['dx_cm']:g} is coarse for a pile of radius about {pile_radius_cm(scene):.2g} cm")
    spill = pile_radius_cm(scene, on_table=False)
    if scene["boundary"]["kind"] == "bcii" and spill > lat["size_cm"] / 2:
        causes.append(f"the table (lattice.size_cm = {lat['size_cm']:g}) is smaller than the pile the scene pours "
                      f"(radius about {spill:.2g} cm at Phi0 = {mat['rest_angle_deg']:g} deg), so its flows run off the "
                      f"table's edge, a drop the cap holds")
    if p.saltation and density < SLOW_JET_CM_S:
        causes.append(f"the saltation rule is probably in its fast state: the jet's footprint is quantised to "
                      f"{len(p.jet_cells)} cells of lattice.dx_cm = {lat['dx_cm']:g} ({area:.3g} cm^2 against "
                      f"source.jet_radius_cm = {src['jet_radius_cm']:g}), a flux density of {density:.3g} cm/s, "
                      f"below about {SLOW_JET_CM_S:g} cm/s (docs/model.md, 'The saltation rule has two states'; "
                      f"rules.impact_zone = true, the default stirred jet cells, has no fast state)")
    if not causes:
        causes.append(f"no scene key stands out (numerics.courant = {scene['numerics']['courant']:g}, "
                      f"vmax = {p.vmax_cm_s:.3g} cm/s)")
    return causes
