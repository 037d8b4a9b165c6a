"""Failure above Phi0: static ground steeper than its rest angle releases mass.

A static cell whose bed drop to some neighbour is steeper than its own tan Phi0
(``material.rest_angle_deg``, scattered by ``rules.quenched_noise_deg``) releases into its
rolling layer half of the largest excess over tan Phi0 - ``rules.relax_deg`` (in height,
the survey's ``release``), at least one quantum and at most all it has:

    x = clamp(ceil(release / 2), 1, h)

The released grains start at rest, so the layer's momentum is shared over the new mass.
Always on; static ground fails at most once per tau = ``rules.failure_time_s``: in step n
only if floor((n + 1) r) > floor(n r), r = min(1, dt / tau), and a failing cell waits
(it neither fails nor settles nor erodes) in the steps between. A failure front climbs a
pile one cell (two on the 16-neighbour stencil) per failure, so failing in every step made
it climb twice as fast per second at courant 0.25 as at 0.5 (docs/model.md, "The river
against the Courant number (session 7)"). At the default step (2.215 ms) r = 1: every step;
r < 1 is compiled only where a scene has it.
"""


import numpy as np
import taichi as ti

#: r = 1 in the 16-bit fixed point of ``failure_skip_q16`` (1 - r).
_ONE = 1 << 16


@ti.func
def ti_fails(steepest, rest):
    return steepest > rest


@ti.func
def ti_released(release, hc):
    """Quanta released by a failing cell of static height ``hc``."""
    return ti.max(ti.min((release + 1) // 2, ti.i64(hc)), ti.i64(1))


@ti.func
def ti_failure_tick(p: ti.template(), step):
    """Whether static ground may fail in step ``step`` (once per ``rules.failure_time_s``)."""
    tick = True
    if ti.static(p.on("failure_skip_q16")):
        rate = ti.i64(_ONE - p.failure_skip_q16[None])
        s = ti.i64(step)
        tick = ((s + 1) * rate) >> 16 > (s * rate) >> 16
    return tick


def failure_tick(p, step: int) -> bool:
    """:func:`ti_failure_tick` (one step: the same for every cell)."""
    rate = _ONE - p.failure_skip_q16
    return p.failure_skip_q16 == 0 or ((step + 1) * rate) >> 16 > (step * rate) >> 16


def fails(steepest, rest):
    return steepest > rest


def released(release, h):
    """:func:`ti_released` for every cell."""
    return np.maximum(np.minimum((release + 1) // 2, h), 1)
