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

#: Idle cores kept in all (each holds one lattice's fields).
MAX_IDLE = 6


class CorePool:
    """Idle cores by compile key, the oldest dropped (and destroyed) beyond ``max_idle``.

    A core is any object with a ``key`` attribute and a ``destroy()`` method.

    Examples
    --------
    >>> class Core:
    ...     def __init__(self, key): self.key = key
    ...     def destroy(self): pass
    >>> pool = CorePool()
    >>> made = pool.take("scene A", lambda: Core("scene A"))     # none idle: made
    >>> pool.give(made)
    >>> pool.take("scene B", lambda: Core("scene B")) is made      # another scene: a new one
    False
    >>> pool.take("scene A", lambda: Core("scene A")) is made      # the same scene: reused
    True
    """

    def __init__(self, max_idle: int = MAX_IDLE):
        self.max_idle = max_idle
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
        while len(self._idle) > self.max_idle:
            _, oldest = self._idle.popitem(last=False)
            oldest.destroy()

    def forget(self) -> None:
        """Drop every idle core without destroying it (after ``ti.init`` their fields are gone)."""
        self._idle.clear()
        self.generation += 1


#: The process's pool (one Taichi runtime per process).
POOL = CorePool()
