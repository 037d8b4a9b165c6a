"""Initial states other than an empty table: the imposed helicoid of stage 2.

Examples
--------
>>> from ca_river.model.scene import resolve_scene
>>> from ca_river.model.params import make_params
>>> scene = resolve_scene({"lattice": {"size_cm": 4.0}})
>>> st = helicoid_state(make_params(scene), scene, 1.5, 0.2, 0.0, 0.5, 0.1)
>>> sorted(st), int(st["static"].max()) > 0
(['mobile', 'static', 'vel_x', 'vel_y'], True)
"""

from __future__ import annotations

import math

import numpy as np


def helicoid_state(p, scene: dict, r0_cm: float, delta_r_cm: float, theta_s_rad: float,
                   crater_r_cm: float, crater_depth_cm: float) -> dict[str, np.ndarray]:
    """A cone at Phi0 whose foot radius rises by ``delta_r_cm`` per turn, with a crater at its apex.

    The foot radius is r_f(theta) = r0 + delta_r ((theta - theta_s) mod 2 pi) / 2 pi (cm),
    so the surface steps down by about delta_r tan Phi0 across theta_s going
    counter-clockwise; the crater (radius ``crater_r_cm``) has its floor ``crater_depth_cm``
    below the lowest point of its rim. The mass balance predicts that the step migrates
    towards +theta at omega = 2 F / (r^2 delta_r tan Phi0).

    Parameters
    ----------
    p : Params
        The scene's lattice constants (for ``nx``, ``dx_cm`` and ``q_cm``).
    scene : dict
        The resolved scene (for Phi0).
    r0_cm, delta_r_cm, theta_s_rad, crater_r_cm, crater_depth_cm : float
        The helicoid's geometry (cm, rad).

    Returns
    -------
    dict of str to numpy.ndarray
        A state for ``Engine.load_state``: the static height in quanta, nothing rolling.
    """
    n = p.nx
    c = (n - 1) / 2.0
    ii, jj = np.meshgrid(np.arange(n), np.arange(n), indexing="ij")
    x = (ii - c) * p.dx_cm
    y = (jj - c) * p.dx_cm
    r = np.hypot(x, y)
    turn = np.mod(np.arctan2(y, x) - theta_s_rad, 2 * math.pi) / (2 * math.pi)
    foot = r0_cm + delta_r_cm * turn
    tan0 = math.tan(math.radians(scene["material"]["rest_angle_deg"]))
    h = tan0 * np.maximum(foot - r, 0.0)
    rim_low = tan0 * (r0_cm - crater_r_cm)
    floor = rim_low - crater_depth_cm
    inside = r < crater_r_cm
    h = np.where(inside, np.minimum(h, floor + (rim_low - floor) * (r / crater_r_cm) ** 2), h)
    zero = np.zeros((n, n), dtype=np.int32)
    return {"static": np.rint(h / p.q_cm).astype(np.int32), "mobile": zero, "vel_x": zero.copy(), "vel_y": zero.copy()}
