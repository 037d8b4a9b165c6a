"""From a scene in physical units to the integer constants the lattice rules use.

Everything a step decides is integer arithmetic on these constants, so the Taichi
kernels (on any backend and thread count) and the numpy reference give the same
bits. Floating point is used only here, once, on the host.

Units on the lattice
--------------------
- height and mass: quanta; one quantum is ``q_cm = dx / quanta_per_cell`` of height
  over one cell, a volume ``q_cm * dx**2`` (cm^3);
- slope: ``SLOPE_ONE`` fixed-point units per (quantum per cell), so a tangent
  ``t`` is ``t * quanta_per_cell * SLOPE_ONE``;
- velocity: ``VEL_ONE`` units per (cell per step).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from ca_river.model.scene import bounce_speed_cm_s, lattice_shape, stirred_layer_cm

GRAVITY_CM_S2 = 981.0
VEL_ONE = 1 << 12          # velocity fixed point: units per (cell / step)
SLOPE_ONE = 1 << 16        # slope fixed point: units per (quantum / cell)

#: The 16-neighbour stencil (axes, diagonals, knight moves): its 1/d weights make
#: the static stability test nearly isotropic (about 3 % anisotropy, model-notes).
STENCIL = [(1, 0), (-1, 0), (0, 1), (0, -1), (1, 1), (1, -1), (-1, 1), (-1, -1),
           (2, 1), (2, -1), (-2, 1), (-2, -1), (1, 2), (1, -2), (-1, 2), (-1, -2)]
#: The 8 neighbours the rolling layer moves to (the first 8 of STENCIL) and their unit vectors.
NEIGH8 = STENCIL[:8]
UNIT8 = [(round(VEL_ONE * di / math.hypot(di, dj)), round(VEL_ONE * dj / math.hypot(di, dj))) for di, dj in NEIGH8]
#: Frozen-block skipping: blocks of BLOCK^2 cells; a change wakes the blocks within
#: AWAKE_HALO cells (the 16-neighbour reach of a failure test, 2, plus one cell of motion).
BLOCK = 16
AWAKE_HALO = 3
INV_DIST = [round(SLOPE_ONE / math.hypot(di, dj)) for di, dj in STENCIL]
#: Each of the 8 neighbours' place on the compass (0 = +x, counting 45 degrees counter-clockwise):
#: the stochastic rounding visits them in compass order from a random start, in a random sense,
#: so no fixed order gives the lattice a handedness (and a reflected run rounds as a mirror).
COMPASS8 = [round(math.degrees(math.atan2(dj, di)) / 45.0) % 8 for di, dj in NEIGH8]


def seed_key(seed: int) -> int:
    """The 32-bit key the counter hash mixes with step and cell (shared by engine and reference).

    Examples
    --------
    >>> seed_key(1)
    23289700
    """
    return (int(seed) * 0x9E3779B9 + 0x632BE5AB) & 0xFFFFFFFF


@dataclass
class Params:
    """Integer constants of one scene's rules, plus the physical scales behind them."""

    nx: int
    ny: int
    dx_cm: float
    q_cm: float
    dt_s: float
    quanta_volume_cm3: float
    inject_rate: float                # quanta per step while pouring
    pour_steps: float                 # steps the funnel pours
    seed: int
    boundary: str
    # thresholds (slope units)
    rest_slope: int                   # tan(Phi0) without noise
    stop_slope: int                   # tan(Phi1)
    relax_drop: int                   # how far below its own Phi0 a failing cell relaxes
    h_stop_quanta: int               # thin-layer scale c of h_stop(s), quanta
    # velocities and accelerations (velocity units per step)
    vmax: int
    stop_speed: int
    gravity_gain: int                 # (slope * gain) >> 32 = speed gained per step
    inertia_slope: int                # a layer at full speed favours its direction by this slope
    friction: int                     # deceleration by Coulomb friction at tan(Phi1)
    salt_speed: int
    flight_steps: int
    # flags
    random: bool
    directional: bool
    thin_layer: bool
    thin_friction: bool
    rest_static: bool
    vector_gravity: bool
    saltation: bool
    quenched_noise: bool
    skip_frozen: bool
    impact_zone: bool = True          # the jet's cells neither settle nor brake, no flight counter (terms/source.py)
    stir_quanta: int = 0              # impact_zone: ... while their layer is thinner than this (one flight's pour)
    stir_until: int = 0               # impact_zone: ... and the funnel pours (steps before this one)
    mirror: bool = False              # the random fields reflected about the midline x = 0 (i -> nx - 1 - i)
    flow_exponent: int = 1
    heading_keep_q16: int = 0         # terms/transport.py: share 1 - f of the old heading kept per step / 65536; 0: reset each step
    failure_skip_q16: int = 0         # terms/failure.py: 1 - r, r = min(1, dt / rules.failure_time_s) / 65536; 0: fails every step
    erosion_q16: int = 0              # erosion per step (rules.erosion_per_s * dt), fixed point / 65536
    thick_quanta: int = 0             # layers thicker than this settle only below Phi1 (and alone erode); 0: off
    deposition_q16: int = 0           # terms/deposition.py: pond deposition rate of thick layers / 65536; 0: off
    deposition_deficit: bool = True   # terms/deposition.py: the rate scales with (tan Phi1 - s) / tan Phi1
    deposition_confined: bool = False # terms/deposition.py: the rate applies only to layers confined sideways
    deposition_side_quanta: int = 0   # terms/deposition.py: the sideways tolerance (quanta)
    wall_friction_slope: int = 0      # hele_shaw: side-wall friction mu_w in slope units; 0: off
    gap_quanta: int = 1               # hele_shaw: the gap w in height quanta
    serial_max_cells: int = 0         # lattices up to this many cells step serially, several steps per launch (CPU)
    # grains.two_sizes (issue 18): two grain classes; off, none of these is read
    two_sizes: bool = False
    coarse_q16: int = 0               # coarse share of the poured quanta, fixed point / 65536
    active_quanta: int = 1            # thickness of the static surface's active layer (one coarse grain)
    sieve_quanta: int = 0             # layers thicker than this deposit their fines first
    h_stop_extra: int = 0             # h_stop of a pure coarse layer minus the fine one's (quanta)
    shift_cf: int = 0                 # stopping-slope shifts (slope units): coarse on fine, fine on coarse,
    shift_fc: int = 0                 #   coarse on coarse (fine on fine: 0, the material's own angles)
    shift_cc: int = 0
    # host arrays
    rest_slope_field: np.ndarray | None = field(repr=False, default=None)
    wall: np.ndarray | None = field(repr=False, default=None)
    jet_cells: np.ndarray = field(repr=False, default=None)      # (n, 2) int
    jet_weights: np.ndarray = field(repr=False, default=None)    # (n,) int
    jet_vel: np.ndarray = field(repr=False, default=None)        # (n, 2) int
    vmax_cm_s: float = 0.0
    salt_speed_cm_s: float = 0.0

    @property
    def jet_weight_total(self) -> int:
        return int(self.jet_weights.sum())

    def quanta_to_cm3(self, quanta: int) -> float:
        return float(quanta) * self.quanta_volume_cm3

    def injected_by_step(self, step: int) -> int:
        """Cumulative quanta the funnel has delivered after ``step`` steps (host side)."""
        return int(math.floor(min(step, self.pour_steps) * self.inject_rate))


def tan_slope(angle_deg: float, quanta_per_cell: int) -> int:
    """A tangent in slope fixed point."""
    return round(math.tan(math.radians(angle_deg)) * quanta_per_cell * SLOPE_ONE)


def short_step_q16(time_s: float, dt_s: float) -> int:
    """1 - min(1, dt / tau) in 1/65536, tau = ``time_s``: how far a step of ``dt_s`` falls short of
    the time a rule takes to act once (0 at a step of at least tau, and for tau = 0).

    It makes a rule that acted once per step act at a rate per second: the heading keeps this
    share of its old direction in a step (``rules.heading_time_s``, :mod:`~.terms.transport`),
    and static ground may fail in all but this share of the steps (``rules.failure_time_s``,
    :mod:`~.terms.failure`).

    Examples
    --------
    >>> short_step_q16(0.0022, 0.5 * 0.1 / 22.5757), short_step_q16(0.0022, 0.25 * 0.1 / 22.5757)
    (0, 32548)
    """
    if time_s <= 0.0:
        return 0
    return 65536 - round(min(dt_s / time_s, 1.0) * 65536)


def erosion_q16(rate_per_s: float, dt_s: float) -> int:
    """The erosion rate per step (``rules.erosion_per_s`` times dt, at most 1) in 1/65536.

    A rate per second, not per step: at a fixed rate per step a halved time step (courant
    0.25, or dx halved at the same courant) doubled the erosion per second (docs/model.md,
    'Numerics: convergence').

    Examples
    --------
    >>> erosion_q16(22.58, 0.5 * 0.1 / 22.5757), erosion_q16(1e4, 0.01)   # the default step; a clipped one
    (3277, 65536)
    """
    return round(min(rate_per_s * dt_s, 1.0) * 65536)


def make_params(scene: dict) -> Params:
    """Derive the lattice constants of a resolved scene (see :func:`ca_river.model.scene.resolve_scene`).

    Examples
    --------
    >>> from ca_river.model.scene import resolve_scene
    >>> p = make_params(resolve_scene())
    >>> p.nx, round(p.vmax_cm_s, 1), round(p.dt_s * 1e3, 2)
    (120, 22.6, 2.21)
    """
    lat, src, mat, rules, num = (scene[s] for s in ("lattice", "source", "material", "rules", "numerics"))
    dx = lat["dx_cm"]
    nx, ny = lattice_shape(scene)
    qpc = num["quanta_per_cell"]
    q_cm = dx / qpc
    phi0, phi1 = mat["rest_angle_deg"], mat["stop_angle_deg"]
    mu = math.tan(math.radians(phi1))
    # Grains leave the flank at the speed whose Coulomb run-out on the floor is delta_r.
    vmax_cm_s = math.sqrt(2.0 * GRAVITY_CM_S2 * mu * mat["runout_cm"])
    salt_cm_s = bounce_speed_cm_s(scene)
    dt = num["courant"] * dx / vmax_cm_s
    vel_per_cm_s = dt / dx * VEL_ONE
    accel_per_tan = GRAVITY_CM_S2 * dt * dt / dx * VEL_ONE      # velocity units per step per unit tangent
    gravity_gain = round(accel_per_tan / qpc * 65536)
    friction = round(accel_per_tan * mu)
    qvol = q_cm * dx * dx
    pour_steps = src["pour_s"] / dt if math.isfinite(src["pour_s"]) else math.inf
    salt_on = rules["saltation"] and mat["saltation_cm"] > 0 and salt_cm_s > 0
    zone = salt_on and rules["impact_zone"]
    flight = round(mat["saltation_cm"] / salt_cm_s / dt) if salt_on and not zone else 0

    p = Params(
        nx=nx, ny=ny, dx_cm=dx, q_cm=q_cm, dt_s=dt, quanta_volume_cm3=qvol,
        inject_rate=src["flux_cm3_s"] * dt / qvol, pour_steps=pour_steps,
        seed=scene["run"]["seed"], boundary=scene["boundary"]["kind"],
        rest_slope=tan_slope(phi0, qpc), stop_slope=tan_slope(phi1, qpc),
        relax_drop=tan_slope(phi0, qpc) - tan_slope(max(phi0 - rules["relax_deg"], 0.0), qpc),
        h_stop_quanta=round(mat["h_stop_cm"] / q_cm),
        vmax=max(1, round(vmax_cm_s * vel_per_cm_s)),
        stop_speed=round(mat["stop_speed_cm_s"] * vel_per_cm_s),
        gravity_gain=gravity_gain, friction=friction,
        inertia_slope=round(rules["inertia"] * tan_slope(phi1, qpc)),
        salt_speed=round(salt_cm_s * vel_per_cm_s), flight_steps=flight,
        random=rules["random"], directional=rules["directional"], thin_layer=rules["thin_layer"],
        thin_friction=rules["thin_friction"], rest_static=rules["rest_static"], vector_gravity=rules["vector_gravity"], flow_exponent=rules["flow_exponent"],
        heading_keep_q16=short_step_q16(rules["heading_time_s"], dt) if rules["directional"] else 0,
        failure_skip_q16=short_step_q16(rules["failure_time_s"], dt),
        erosion_q16=erosion_q16(rules["erosion_per_s"], dt),
        thick_quanta=round(rules["thick_cm"] / q_cm), deposition_q16=erosion_q16(rules["deposition_per_s"], dt),
        deposition_deficit=rules["deposition_deficit"], deposition_confined=rules["deposition_confined"],
        deposition_side_quanta=round(rules["deposition_side_cm"] / q_cm),
        saltation=salt_on and flight > 0, impact_zone=zone,
        stir_quanta=_stir_quanta(scene, q_cm) if zone else 0,
        stir_until=_stir_until(pour_steps) if zone else 0, quenched_noise=rules["quenched_noise_deg"] > 0,
        skip_frozen=num["skip_frozen"], mirror=scene["run"]["mirror"], serial_max_cells=num["serial_max_cells"],
        vmax_cm_s=vmax_cm_s, salt_speed_cm_s=salt_cm_s,
    )
    if scene["grains"]["two_sizes"]:
        _grain_params(p, scene, qpc)
    if p.quenched_noise:
        rng = np.random.default_rng([p.seed, 0x5EED])
        phi = phi0 + rng.uniform(-1.0, 1.0, size=(nx, ny)) * rules["quenched_noise_deg"]
        phi = np.clip(phi, phi1, 89.0)
        if p.mirror:
            phi = phi[::-1, :]
        p.rest_slope_field = np.rint(np.tan(np.radians(phi)) * qpc * SLOPE_ONE).astype(np.int64)
    ii, jj = np.meshgrid(np.arange(nx), np.arange(ny), indexing="ij")
    if p.boundary == "hele_shaw":
        # the pour line spans the gap (the paper's sliding window of width w); x from the side wall
        ci, cj = scene["boundary"]["pour_at_cm"] / dx - 0.5, (ny - 1) / 2.0
        _make_jet(p, ii, np.full_like(jj, round(cj)), ci, round(cj), max(src["jet_radius_cm"] / dx, 0.5),
                  along_x=True)
        mu_w = scene["boundary"]["wall_friction"]
        if mu_w > 0:
            # the plates' friction mu_w m / w in slope units: m in quanta, w = ny cells of qpc quanta
            p.wall_friction_slope = tan_slope(math.degrees(math.atan(mu_w)), qpc)
            p.gap_quanta = ny * qpc
    else:
        centre = (nx - 1) / 2.0
        ci = centre + src["x_cm"] / dx
        cj = centre + src["y_cm"] / dx
        if p.boundary == "bci":
            radius = scene["boundary"]["radius_cm"] / dx
            p.wall = ((ii - centre) ** 2 + (jj - centre) ** 2 > radius * radius).astype(np.int32)
        _make_jet(p, ii, jj, ci, cj, max(src["jet_radius_cm"] / dx, 0.5))
    return p


def _grain_params(p: Params, scene: dict, qpc: int) -> None:
    """The integer constants of the two grain classes (``grains.*``)."""
    grains, phi1 = scene["grains"], scene["material"]["stop_angle_deg"]
    p.two_sizes = True
    p.coarse_q16 = round(grains["coarse_share"] * 65536)
    p.active_quanta = max(1, round(grains["coarse_size_cm"] / p.q_cm))
    p.sieve_quanta = round(grains["sieve_cm"] / p.q_cm)
    p.h_stop_extra = round(p.h_stop_quanta * (grains["size_ratio"] - 1.0))
    p.shift_cf, p.shift_fc, p.shift_cc = (tan_slope(phi1 + grains[k], qpc) - p.stop_slope for k in
                                          ("coarse_on_fine_deg", "fine_on_coarse_deg", "coarse_on_coarse_deg"))


def _make_jet(p: Params, ii, jj, ci: float, cj: float, radius_cells: float, along_x: bool = False) -> None:
    """The cells the jet lands on, equal weights, and the outward saltation velocity of each.

    ``along_x``: the Hele-Shaw cell's pour line across the gap, whose grains bounce along the
    cell (x) only: a component across the gap would push them against one plate (the line's
    middle is not a cell centre when the gap has an even number of cells)."""
    dist = np.hypot(ii - ci, jj - cj)
    inside = dist <= max(radius_cells, dist.min() + 1e-9)
    if p.wall is not None:
        inside &= p.wall == 0
    if not inside.any():
        inside = dist == dist.min()
    cells = np.argwhere(inside)
    p.jet_cells = cells.astype(np.int32)
    p.jet_weights = np.full(len(cells), 1000, dtype=np.int64)
    vel = np.zeros((len(cells), 2), dtype=np.int64)
    if p.saltation or p.impact_zone:
        di = cells[:, 0] - ci
        dj = np.zeros(len(cells)) if along_x else cells[:, 1] - cj
        d = np.hypot(di, dj)
        nz = d > 1e-9
        vel[nz, 0] = np.rint(p.salt_speed * di[nz] / d[nz])
        vel[nz, 1] = np.rint(p.salt_speed * dj[nz] / d[nz])
    p.jet_vel = vel


def stop_pouring_after(p: Params, steps: int) -> None:
    """Let the funnel of ``p`` pour at most ``steps`` steps (for harnesses that pour, then let the pile
    rest): the injection and, with rules.impact_zone, the jet's stirring both stop there. Call it before
    building the engine, which writes the stirring's end into its fields when it starts."""
    p.pour_steps = min(p.pour_steps, steps)
    if p.stir_until:
        p.stir_until = _stir_until(p.pour_steps)


def _stir_until(pour_steps: float) -> int:
    """rules.impact_zone: the first step the funnel no longer pours, as an integer the kernels read
    (2^62 for a funnel that pours the whole run)."""
    return math.ceil(pour_steps) if math.isfinite(pour_steps) else 2**62


def _stir_quanta(scene: dict, q_cm: float) -> int:
    """rules.impact_zone: the threshold :func:`~ca_river.model.scene.stirred_layer_cm` in quanta
    (2^62, never reached, where it is infinite)."""
    layer = stirred_layer_cm(scene)
    return min(max(1, round(layer / q_cm)), 2**62) if math.isfinite(layer) else 2**62
