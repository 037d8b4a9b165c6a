"""Settling and hysteresis: where a slow rolling layer becomes static ground.

A rolling layer of m quanta, slower than ``material.stop_speed_cm_s`` and not in flight
(saltation), with free-surface slope s (the survey's ``surface``) and bed slope b
(``steepest``), settles if

- s < tan Phi1 (``material.stop_angle_deg``): a pond settles even on a steep bed; or
- ``rules.rest_static``: min(s, b) <= tan Phi0 (static friction holds a layer come to rest); or
- ``rules.thin_layer``: s < tan Phi0 and m < h_stop(s) = c (tan Phi0 - s) / (s - tan Phi1)
  (Pouliquen's thin-layer law, c = ``material.h_stop_cm``), cross-multiplied to stay exact.

With ``rules.thick_cm`` a layer thicker than it settles only below Phi1 while it still
moves: static friction and the thin-layer law hold thin layers only (a river's slow, thick
core keeps flowing between Phi1 and Phi0: the hysteresis that keeps a river open). A thick
layer that has come to a full stop (v = 0) is held by static friction like a thin one;
without that, thick layers stopped by friction on slopes between Phi1 and Phi0 stayed
mobile at zero speed for ever (session 4: 71 cells of a 3 cm pile, 3 s after the pour).

With ``grains.two_sizes`` the layer's own tan Phi1, tan Phi0 and c come from its coarse
fraction and its surface's (:mod:`.species`).

A settling layer deposits min(m, max(capacity, 0)): never so much that the bed becomes
steeper than its own Phi0.
"""


import numpy as np
import taichi as ti


@ti.func
def ti_is_thick(p: ti.template(), mc):
    thick = False
    if ti.static(p.on("thick_quanta")):
        thick = mc > p.thick_quanta[None]
    return thick


@ti.func
def ti_settles(p: ti.template(), mc, surface, steepest, rest, thick, at_rest):
    """Whether a slow, landed layer of ``mc`` quanta settles (``at_rest``: its velocity is 0)."""
    return ti_settles_at(p, mc, surface, steepest, rest, thick, at_rest, p.stop_slope[None],
                         p.h_stop_quanta[None])


@ti.func
def ti_settles_at(p: ti.template(), mc, surface, steepest, rest, thick, at_rest, stop_slope, h_stop):
    """:func:`ti_settles` with the layer's own tan Phi1 and thin-layer scale (two grain sizes)."""
    stop = surface < stop_slope
    if ti.static(p.rest_static):
        if ti.min(surface, steepest) <= rest and (at_rest or not thick):
            stop = True
    if ti.static(p.thin_layer):
        if not stop and surface < rest and not thick:
            stop = ti.i64(mc) * (surface - stop_slope) < h_stop * (rest - surface)
    return stop


@ti.func
def ti_deposit(mc, capacity):
    return ti.min(ti.i64(mc), ti.max(capacity, ti.i64(0)))


def is_thick(p, m):
    return m > p.thick_quanta if p.thick_quanta > 0 else np.zeros(m.shape, dtype=bool)


def settles(p, m, surface, steepest, rest, thick, at_rest):
    """:func:`ti_settles` for every cell."""
    return settles_at(p, m, surface, steepest, rest, thick, at_rest, p.stop_slope, p.h_stop_quanta)


def settles_at(p, m, surface, steepest, rest, thick, at_rest, stop_slope, h_stop):
    """:func:`ti_settles_at` for every cell (``stop_slope``, ``h_stop``: scalars or arrays)."""
    stop = surface < stop_slope
    if p.rest_static:
        stop = stop | ((np.minimum(surface, steepest) <= rest) & (at_rest | ~thick))
    if p.thin_layer:
        thin = ~stop & (surface < rest) & ~thick
        stop = np.where(thin, m * (surface - stop_slope) < h_stop * (rest - surface), stop)
    return stop


def deposit(m, capacity):
    return np.minimum(m, np.maximum(capacity, 0))
