"""Grain floor (issue 14, mechanism M1 of ``shared/reference/intermittency.md``): a layer
thinner than about one grain is single grains, not a flow, and is trapped by the bed's
roughness below its dynamic angle (Pouliquen 1999; Quartier et al. 2000).

With ``material.h_min_cm`` = h_min > 0, a rolling layer of m quanta, out of flight, settles
at any speed (up to the Phi0 capacity, as :mod:`~.settling` deposits) where

    m < h_min  and  min(b, s) <= tan Phi0,

b the bed's and s the free surface's steepest drop (the survey's ``steepest`` and
``surface``). h_stop(s) = c (tan Phi0 - s)/(s - tan Phi1) of :mod:`~.settling` goes to zero
at Phi0; this floor keeps it at h_min there. (A version on the pile, ``rules.film_cm``,
was measured negative in session 4; this is its test on the Hele-Shaw strip.) Without
``h_min_cm`` (0, the default) nothing of it is compiled.
"""


import numpy as np
import taichi as ti


@ti.func
def ti_trapped(p: ti.template(), mc, surface, steepest, rest):
    """Whether a landed layer of ``mc`` quanta is single grains caught by the bed."""
    return mc < ti.static(p.h_min_quanta) and ti.min(surface, steepest) <= rest


def trapped(p, m, surface, steepest, rest):
    """:func:`ti_trapped` for every cell."""
    return (m < p.h_min_quanta) & (np.minimum(surface, steepest) <= rest)
