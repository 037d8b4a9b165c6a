"""What a compiled core depends on, and what its kernels read of a scene.

A scene's :class:`~ca_river.model.params.Params` splits three ways for the kernels:

- compiled in (:func:`compile_key`): the lattice's shape, the rule flags, the boundary, the
  jet's size; and, of each run-time constant, only whether it is zero (a term that a zero
  switches off is not compiled);
- read at run time (:data:`RUN_TIME`): the rules' integer constants (angles, speeds, the
  thin-layer scale, the erosion rate, ...), each an i64 0-D field of the core, written when a
  scene starts, so scenes that differ only in them share one compiled core;
- host only (:data:`HOST_ONLY`): the funnel's schedule, the physical scales, and the seed and
  the mirror (read from their own fields).

Kernel code sees a :class:`KernelParams` (``eng.kp``): ``kp.nx`` is a Python value, and
``kp.stop_slope[None]`` reads a run-time constant.
"""

import dataclasses

import numpy as np
import taichi as ti

from ca_river.model.params import Params

#: The integer constants the kernels read from fields at run time (all i64: a 4-byte 0-D field
#: beside i64 ones corrupted the state on the software Vulkan device).
RUN_TIME = ("rest_slope", "stop_slope", "relax_drop", "h_stop_quanta", "vmax", "stop_speed",
            "gravity_gain", "inertia_slope", "heading_keep_q16", "failure_skip_q16", "friction", "flight_steps", "erosion_q16",
            "stir_quanta", "stir_until",
            "thick_quanta", "deposition_q16", "deposition_side_quanta", "wall_friction_slope", "gap_quanta", "coarse_q16", "active_quanta",
            "sieve_quanta", "h_stop_extra", "shift_cf", "shift_fc", "shift_cc")

#: Params the kernels do not read at all (the funnel's schedule, the physical scales, the jet's
#: host-side speed, and the seed and the mirror, which they read from fields).
HOST_ONLY = frozenset({"seed", "mirror", "dx_cm", "q_cm", "dt_s", "quanta_volume_cm3", "inject_rate",
                       "pour_steps", "vmax_cm_s", "salt_speed_cm_s", "salt_speed"})


def _kernel_scalars(p: Params):
    """(name, value) of every scalar of ``p`` the kernels see, compiled or run time (not host only)."""
    for f in dataclasses.fields(p):
        value = getattr(p, f.name)
        if f.name not in HOST_ONLY and not isinstance(value, np.ndarray):
            yield f.name, value


def compile_key(p: Params) -> tuple:
    """Everything of ``p`` that the kernels compile in: the flags, the shapes, which host arrays
    exist, and which run-time constants are non-zero. Two scenes of one key run on one core.

    Examples
    --------
    >>> from ca_river.model.scene import resolve_scene
    >>> from ca_river.model.params import make_params
    >>> steep, gentle = (make_params(resolve_scene({"material": {"stop_angle_deg": a}})) for a in (31.0, 28.0))
    >>> compile_key(steep) == compile_key(gentle)
    True
    """
    scalars = [(name, value != 0) if name in RUN_TIME else (name, value) for name, value in _kernel_scalars(p)]
    return tuple(scalars) + (("jet_cells", len(p.jet_cells)), ("jet_weight_total", p.jet_weight_total))


class KernelParams:
    """A scene's constants as the kernels see them: compiled ones as Python values, run-time ones
    as i64 0-D fields placed in ``builder`` (read ``kp.NAME[None]``; :meth:`write` sets them).

    Parameters
    ----------
    params : Params
        Any scene of the core's compile key (its compiled values are the same for all of them).
    builder : taichi FieldsBuilder
        The core's field tree.
    """

    def __init__(self, params: Params, builder):
        self._nonzero = {}
        for name, value in _kernel_scalars(params):
            if name in RUN_TIME:
                field = ti.field(ti.i64)
                builder.place(field)
                setattr(self, name, field)
                self._nonzero[name] = value != 0
            else:
                setattr(self, name, value)
        self.jet_weight_total = params.jet_weight_total

    def on(self, name: str) -> bool:
        """Whether run-time constant ``name`` is non-zero (compiled in: zero switches its term off)."""
        return self._nonzero[name]

    def write(self, params: Params) -> None:
        """Set the run-time constants to ``params``' (a scene of the same compile key)."""
        for name in RUN_TIME:
            getattr(self, name)[None] = int(getattr(params, name))
