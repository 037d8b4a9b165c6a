"""Friction: what a rolling layer loses per step, and the bounds of its speed.

Out of flight a layer of m quanta loses g dt mu per step, with

- mu = tan Phi1 (Coulomb), or with ``rules.thin_friction`` Pouliquen's
  mu(m) = tan Phi1 + (tan Phi0 - tan Phi1) c / (m + c), the inverse of h_stop (a thin layer
  brakes on slopes below Phi0; c = ``material.h_stop_cm``, with ``grains.two_sizes`` the
  layer's own, growing with its coarse fraction, :mod:`.species`);
- plus, in a Hele-Shaw cell with ``boundary.wall_friction`` = mu_w > 0, the glass plates'
  mu_w m / w (Taberlet et al. 2003; w = ``boundary.gap_cm``; compiled only then).

The speed is then kept in [0, vmax] (vmax: the speed whose Coulomb run-out on the floor is
``material.runout_cm``; it sets the time step, and each cell-step where it binds is
counted), and a layer whose free surface is steeper than its Phi0 rolls at least at
``material.stop_speed_cm_s``: no static friction holds it (gravity's excess there can be
below one velocity unit per step). That floor is itself capped at vmax: a layer never
moves more than ``numerics.courant`` <= 1 cells a step, so its shares never add up to
more than the layer (issue 15: with ``material.runout_cm`` = 0.001, vmax = 1.1 cm/s is
below stop_speed = 4.4 cm/s, the floor was 1.95 cells a step, and cells sent up to twice
what they held: negative rolling layers).
"""


import numpy as np
import taichi as ti

from ca_river.model.terms.intmath import rdiv, ti_rdiv

_SHIFT = 1 << 32


@ti.func
def ti_brake(eng: ti.template(), m, rest):
    """The speed a non-flying layer of ``m`` quanta loses this step (velocity units)."""
    return ti_brake_with(eng, m, rest, eng.kp.h_stop_quanta[None])


@ti.func
def ti_brake_with(eng: ti.template(), m, rest, c):
    """:func:`ti_brake` with the layer's own thin-layer scale ``c`` (quanta; two grain sizes)."""
    brake = ti.i64(0)
    if ti.static(eng.kp.thin_friction):
        mu = eng.kp.stop_slope[None] + (rest - eng.kp.stop_slope[None]) * c // (ti.i64(m) + c)
        brake = ti_rdiv(mu * eng.kp.gravity_gain[None], ti.i64(_SHIFT))
    else:
        brake = eng.kp.friction[None]
    if ti.static(eng.use_wall_friction):
        mu_w = eng.kp.wall_friction_slope[None] * ti.i64(m) // eng.kp.gap_quanta[None]
        brake += ti_rdiv(mu_w * eng.kp.gravity_gain[None], ti.i64(_SHIFT))
    return brake


def brake(p, m, rest, go):
    """:func:`ti_brake` for every cell (``go``: where the layer moves; elsewhere unused)."""
    return brake_with(p, m, rest, go, int(p.h_stop_quanta))


def brake_with(p, m, rest, go, c):
    """:func:`ti_brake_with` for every cell (``c``: a scalar or an array)."""
    if p.thin_friction:
        mu = p.stop_slope + (rest - p.stop_slope) * c // np.where(go, m + c, 1)
        loss = rdiv(mu * p.gravity_gain, _SHIFT)
    else:
        loss = np.full(m.shape, p.friction, dtype=np.int64)
    if p.wall_friction_slope > 0:
        loss = loss + rdiv(p.wall_friction_slope * m // p.gap_quanta * p.gravity_gain, _SHIFT)
    return loss


@ti.func
def ti_bounded(p: ti.template(), speed, surface, rest):
    """(speed within [0, vmax] and rolling where the surface is steeper than Phi0, capped?)."""
    capped = speed > p.vmax[None]
    s = ti.min(ti.max(speed, ti.i64(0)), p.vmax[None])
    floor = ti.min(p.stop_speed[None], p.vmax[None])
    if surface > rest and s < floor:
        s = floor
    return s, capped


def bounded(p, speed, surface, rest):
    """:func:`ti_bounded` for every cell."""
    capped = speed > p.vmax
    s = np.minimum(np.maximum(speed, 0), p.vmax)
    floor = min(p.stop_speed, p.vmax)
    return np.where((surface > rest) & (s < floor), floor, s), capped
