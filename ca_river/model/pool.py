"""Compiled engines kept for the next engine of the same scene.

Taichi compiles a kernel of a ``data_oriented`` object once per object: a new engine
compiles its step again (tens of seconds on two cores) even when an engine of the same
scene compiled it a moment ago, and Taichi's on-disk cache only helps a later process that
creates its engines in the same order (the cache names a kernel by its place in that
order). An engine built for a scene whose compiled constants equal those of an engine that
is gone takes over that engine's core (its fields and compiled kernels), reset to the new
scene's start; its first step then costs a launch, not a compile.

The pool holds the cores of engines that have been freed, a few in all; a core belongs to
at most one live engine at a time.
"""

from __future__ import annotations

from collections import OrderedDict
from collections.abc import Callable, Hashable

#: Idle cores kept at most, and their lattice cells at most in all (a core holds about
#: 100 bytes of fields per cell: 2**20 cells are about 100 MB).
MAX_IDLE = 64
MAX_IDLE_CELLS = 1 << 20


class CorePool:
    """Idle cores by compile key, the oldest dropped (and destroyed) beyond ``max_idle`` cores
    or ``max_cells`` cells.

    A core is any object with a ``key`` attribute, a ``cells`` count and a ``destroy()`` method.

    Examples
    --------
    >>> class Core:
    ...     def __init__(self, key): self.key, self.cells = key, 100
    ...     def destroy(self): pass
    >>> pool = CorePool()
    >>> made = pool.take("scene A", lambda: Core("scene A"))     # none idle: made
    >>> pool.give(made)
    >>> pool.take("scene B", lambda: Core("scene B")) is made      # another scene: a new one
    False
    >>> pool.take("scene A", lambda: Core("scene A")) is made      # the same scene: reused
    True
    """

    def __init__(self, max_idle: int = MAX_IDLE, max_cells: int = MAX_IDLE_CELLS):
        self.max_idle, self.max_cells = max_idle, max_cells
        self.generation = 0      # counts Taichi runtimes: a core of an older one is dead
        self._idle: OrderedDict[int, object] = OrderedDict()

    def take(self, key: Hashable, make: Callable[[], object]):
        """An idle core of ``key``, or a new one from ``make()``."""
        for ident, core in self._idle.items():
            if core.key == key:
                del self._idle[ident]
                return core
        core = make()
        core.generation = self.generation
        return core

    def give(self, core) -> None:
        """Keep ``core`` for the next engine of its key (unless its runtime is gone)."""
        if getattr(core, "generation", None) != self.generation:
            return
        self._idle[id(core)] = core
        while self._idle and (len(self._idle) > self.max_idle
                              or sum(c.cells for c in self._idle.values()) > self.max_cells):
            _, oldest = self._idle.popitem(last=False)
            oldest.destroy()

    def forget(self) -> None:
        """Drop every idle core without destroying it (after ``ti.init`` their fields are gone)."""
        self._idle.clear()
        self.generation += 1


#: The process's pool (one Taichi runtime per process).
POOL = CorePool()
