"""Gravity: the rolling layer's speed gain in one step.

- ``rules.vector_gravity`` (the model): gravity acts on the velocity as a vector,
  v += g dt grad_down(h + m), with the gradient from 3x3 (1,2,1)/4-smoothed central
  differences of the free surface, so a layer rolling uphill slows down and a crater's
  wall can hold moving grains; the speed is |v|.
- off: the speed grows by g dt s, s the free surface's steepest drop on the 16-neighbour
  stencil (within 2.6 % of the true gradient at any azimuth), whatever the direction of motion.
"""


import taichi as ti

from ca_river.model.terms.intmath import isqrt_near, rdiv, ti_isqrt_near, ti_rdiv

_SHIFT = 1 << 32


@ti.func
def ti_gained_speed(p: ti.template(), vx, vy, speed, surface, dropq):
    """The speed after gravity; ``dropq``: the free-surface drop (quanta) to each of the 8
    neighbours in NEIGH8 order (+x, -x, +y, -y, (1,1), (1,-1), (-1,1), (-1,-1)), 0 towards a wall."""
    new_speed = speed
    if ti.static(p.vector_gravity):
        gx = (2 * (dropq[0] - dropq[1]) + (dropq[4] - dropq[7]) + (dropq[5] - dropq[6])) * 8192
        gy = (2 * (dropq[2] - dropq[3]) + (dropq[4] - dropq[7]) + (dropq[6] - dropq[5])) * 8192
        nvx = vx + ti_rdiv(gx * p.gravity_gain[None], ti.i64(_SHIFT))
        nvy = vy + ti_rdiv(gy * p.gravity_gain[None], ti.i64(_SHIFT))
        new_speed = ti_isqrt_near(nvx * nvx + nvy * nvy)
    else:
        new_speed = speed + ti_rdiv(surface * p.gravity_gain[None], ti.i64(_SHIFT))
    return new_speed


def gained_speed(p, vx, vy, speed, surface, dropq):
    """:func:`ti_gained_speed` for every cell (``dropq``: a list of 8 arrays)."""
    if p.vector_gravity:
        gx = (2 * (dropq[0] - dropq[1]) + (dropq[4] - dropq[7]) + (dropq[5] - dropq[6])) * 8192
        gy = (2 * (dropq[2] - dropq[3]) + (dropq[4] - dropq[7]) + (dropq[6] - dropq[5])) * 8192
        nvx = vx + rdiv(gx * p.gravity_gain, _SHIFT)
        nvy = vy + rdiv(gy * p.gravity_gain, _SHIFT)
        return isqrt_near(nvx * nvx + nvy * nvy)
    return speed + rdiv(surface * p.gravity_gain, _SHIFT)
