"""Boundaries: which neighbours mass cannot enter, and where it leaves the lattice.

``boundary.kind`` picks one of:

- ``bcii`` (open table): off the lattice is open; what is sent there is outflow.
- ``bci`` (closed cylinder): cells outside ``boundary.radius_cm`` are wall (a mask field,
  compiled only for this boundary); off the lattice is closed.
- ``box``: off the lattice is closed.
- ``hele_shaw``: off the lattice is closed except beyond the far end (i >= nx, between
  the plates), which is open and counts outflow; the lattice resolves the gap
  ``boundary.gap_cm`` across, and the funnel pours a line across it at
  ``boundary.pour_at_cm`` from the side wall.

A wall cell keeps whatever it holds and sends nothing; a blocked neighbour gets no share
and does not count in the stencils.
"""


import numpy as np
import taichi as ti

#: Padding of the reference's lattice copies: the 16-neighbour stencil reaches two cells.
PAD = 2


@ti.func
def ti_inside(eng: ti.template(), i, j):
    return 0 <= i < eng.kp.nx and 0 <= j < eng.kp.ny


@ti.func
def ti_is_wall(eng: ti.template(), i, j):
    """A cell mass cannot enter: a cylinder wall, or off the lattice on a closed boundary."""
    blocked = False
    if not ti_inside(eng, i, j):
        if ti.static(eng.open_far_end):
            blocked = not (i >= eng.kp.nx and 0 <= j < eng.kp.ny)
        elif ti.static(not eng.open_edge):
            blocked = True
    else:
        if ti.static(eng.use_wall):
            blocked = eng.wall[i, j] != 0
    return blocked


class Masks:
    """The reference's padded boundary masks: neighbour (di, dj) of every cell is one slice away.

    Attributes
    ----------
    own_wall : numpy.ndarray of bool
        The lattice's wall cells.
    blocked : numpy.ndarray of bool
        Padded by :data:`PAD`: cells mass cannot enter (:func:`ti_is_wall`).
    outside : numpy.ndarray of bool
        Padded: cells off the lattice (what is sent there is outflow where it is not blocked).
    """

    def __init__(self, p):
        shape = (p.nx, p.ny)
        self.shape = shape
        self.own_wall = (np.asarray(p.wall) != 0) if p.wall is not None else np.zeros(shape, dtype=bool)
        pad = ((PAD, PAD), (PAD, PAD))
        self.blocked = np.pad(self.own_wall, pad, constant_values=p.boundary != "bcii")
        if p.boundary == "hele_shaw":   # only the far end, between the plates, is open
            self.blocked[PAD + p.nx:, PAD:PAD + p.ny] = False
        self.outside = np.pad(np.zeros(shape, dtype=bool), pad, constant_values=True)

    def nb(self, padded: np.ndarray, di: int, dj: int) -> np.ndarray:
        """The value at neighbour ``(i + di, j + dj)`` of every cell, from a padded array."""
        nx, ny = self.shape
        return padded[PAD + di:PAD + di + nx, PAD + dj:PAD + dj + ny]

    def open_to(self, di: int, dj: int) -> np.ndarray:
        """Where neighbour (di, dj) can receive mass (:func:`ti_is_wall` is False)."""
        return ~self.nb(self.blocked, di, dj)


def pad(a: np.ndarray, fill=0) -> np.ndarray:
    """``a`` padded by :data:`PAD` cells of ``fill`` (off the lattice: empty)."""
    return np.pad(a, ((PAD, PAD), (PAD, PAD)), constant_values=fill)
