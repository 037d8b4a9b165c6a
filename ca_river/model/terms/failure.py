"""Failure above Phi0: static ground steeper than its rest angle releases mass.

A static cell whose bed drop to some neighbour is steeper than its own tan Phi0
(``material.rest_angle_deg``, scattered by ``rules.quenched_noise_deg``) releases into its
rolling layer half of the largest excess over tan Phi0 - ``rules.relax_deg`` (in height,
the survey's ``release``), at least one quantum and at most all it has:

    x = clamp(ceil(release / 2), 1, h)

The released grains start at rest, so the layer's momentum is shared over the new mass.
Always on.
"""


import numpy as np
import taichi as ti


@ti.func
def ti_fails(steepest, rest):
    return steepest > rest


@ti.func
def ti_released(release, hc):
    """Quanta released by a failing cell of static height ``hc``."""
    return ti.max(ti.min((release + 1) // 2, ti.i64(hc)), ti.i64(1))


def fails(steepest, rest):
    return steepest > rest


def released(release, h):
    """:func:`ti_released` for every cell."""
    return np.maximum(np.minimum((release + 1) // 2, h), 1)
