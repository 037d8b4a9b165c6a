"""Exact integer plumbing shared by every term: the counter hash, the integer square
root and division rounding towards zero, each as a Taichi ``ti.func`` and its numpy twin.

Every rule decision is integer arithmetic on these, so the kernels (any backend, any
thread count) and the numpy reference give the same bits.

Examples
--------
>>> import numpy as np
>>> isqrt(np.array([0, 15, 16, 10**18], dtype=np.int64)).tolist()
[0, 3, 4, 1000000000]
>>> sdiv(np.array([-7, 7]), 2).tolist()
[-3, 3]
"""


import numpy as np
import taichi as ti


@ti.func
def ti_mix32(x):
    x ^= x >> ti.u32(16)
    x *= ti.u32(0x7FEB352D)
    x ^= x >> ti.u32(15)
    x *= ti.u32(0x846CA68B)
    x ^= x >> ti.u32(16)
    return x


def mix32(x: np.ndarray) -> np.ndarray:
    """:func:`ti_mix32` on a ``np.uint32`` array (products wrap modulo 2**32)."""
    x = x ^ (x >> np.uint32(16))
    x = x * np.uint32(0x7FEB352D)
    x = x ^ (x >> np.uint32(15))
    x = x * np.uint32(0x846CA68B)
    x = x ^ (x >> np.uint32(16))
    return x


@ti.func
def ti_hash32(key, step, cell):
    """A uniform 32-bit integer from (seed key, step, cell): the same on every backend."""
    return ti_mix32(ti.cast(cell, ti.u32) ^ ti_mix32(ti.cast(step, ti.u32) ^ key))


def hash32(key: int, step: int, cells: np.ndarray) -> np.ndarray:
    """:func:`ti_hash32` for every cell.

    Parameters
    ----------
    key : int
        The 32-bit :func:`ca_river.model.params.seed_key`.
    step : int
        The step index (cast to u32 as the kernel does).
    cells : numpy.ndarray of np.uint32
        The cells' linear indices ``i * ny + j`` (of the reflected field when the run is mirrored).

    Examples
    --------
    >>> x = hash32(23289700, 0, np.arange(4, dtype=np.uint32))
    >>> x.dtype, len(set(x.tolist()))
    (dtype('uint32'), 4)
    """
    s = mix32(np.array([int(step) & 0xFFFFFFFF], dtype=np.uint32) ^ np.uint32(key))
    return mix32(cells ^ s)


@ti.func
def ti_isqrt(x):
    """Exact integer square root of a non-negative i64 (float estimate, then corrected)."""
    x = ti.max(x, ti.i64(0))
    r = ti.cast(ti.sqrt(ti.cast(x, ti.f32)), ti.i64)
    while r * r > x:
        r -= 1
    while (r + 1) * (r + 1) <= x:
        r += 1
    return r


def isqrt(x: np.ndarray) -> np.ndarray:
    """Exact integer square root of an ``np.int64`` array (:func:`ti_isqrt`; negative x gives 0)."""
    x = np.maximum(np.asarray(x, dtype=np.int64), 0)
    r = np.sqrt(x.astype(np.float64)).astype(np.int64)
    while True:
        over = r * r > x
        if not over.any():
            break
        r = r - over
    while True:
        under = (r + 1) * (r + 1) <= x
        if not under.any():
            break
        r = r + under
    return r


@ti.func
def ti_sdiv(a, b):
    """Division rounding towards zero (b > 0), so that mirrored inputs give mirrored results."""
    q = a // b
    if a < 0:
        q = -((-a) // b)
    return q


def sdiv(a, b):
    """:func:`ti_sdiv` on arrays (b > 0)."""
    return np.where(a < 0, -((-a) // b), a // b)


@ti.func
def ti_rdiv(a, b):
    """Division rounding to the nearest integer, halves away from zero (b > 0): mirrored inputs give
    mirrored results, and a velocity divided every step loses nothing on average (rounded towards
    zero it lost up to one unit a step: a drag of dx / (4096 dt^2), fourfold at half the step)."""
    q = (a + b // 2) // b
    if a < 0:
        q = -((-a + b // 2) // b)
    return q


def rdiv(a, b):
    """:func:`ti_rdiv` on arrays (b > 0)."""
    return np.where(a < 0, -((-a + b // 2) // b), (a + b // 2) // b)


@ti.func
def ti_isqrt_near(x):
    """The integer nearest to the square root of a non-negative i64 (:func:`ti_isqrt` rounds down)."""
    r = ti_isqrt(x)
    if x - r * r > r:
        r += 1
    return r


def isqrt_near(x: np.ndarray) -> np.ndarray:
    """:func:`ti_isqrt_near` of an ``np.int64`` array."""
    x = np.maximum(np.asarray(x, dtype=np.int64), 0)
    r = isqrt(x)
    return r + (x - r * r > r)


@ti.func
def ti_dilute(v, m_old, m_new):
    """The velocity of a layer of ``m_old`` quanta once resting grains join it (``m_new`` in all):
    momentum is shared, v m_old / m_new."""
    return ti.cast(ti_rdiv(ti.i64(v) * m_old, ti.i64(m_new)), ti.i32)


def dilute(v, m_old, m_new):
    """:func:`ti_dilute` on arrays (``m_new`` > 0 where it matters; elsewhere pass 1)."""
    return rdiv(v * m_old, m_new)
