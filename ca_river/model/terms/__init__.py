"""The rule terms of one step, one module each, each a Taichi ``ti.func`` (``ti_*``) beside
its numpy twin (the same name without the prefix). :class:`ca_river.model.engine.Engine` and
:class:`ca_river.model.reference.ReferenceStepper` compose them in the order of
:data:`TERMS`; a term, or a part of one, that a scene does not enable is not compiled.

Examples
--------
>>> [t.name for t in TERMS if t.step_pass == 1]
['survey', 'failure', 'settling', 'deposition', 'erosion']
>>> TERMS_BY_NAME["erosion"].keys
('rules.erosion_per_s', 'rules.thick_cm')
"""

from dataclasses import dataclass


@dataclass(frozen=True)
class Term:
    """One rule term: its module, the pass of the step it acts in, and the scene keys it reads.

    Attributes
    ----------
    name : str
        The module in ``ca_river.model.terms``.
    step_pass : int
        1 exchange, 2 motion, 3 gather, 4 source; 0: consulted by every pass (plumbing).
    keys : tuple of str
        The scene keys that enable or set it (dotted names of :data:`ca_river.model.scene.SCHEMA`).
    kernel_only : bool
        A numerical device of the kernel with no numpy twin (it changes no bit).
    """

    name: str
    step_pass: int
    keys: tuple[str, ...] = ()
    kernel_only: bool = False


TERMS: tuple[Term, ...] = (
    Term("survey", 1),
    Term("failure", 1, ("material.rest_angle_deg", "rules.relax_deg", "rules.quenched_noise_deg", "rules.failure_time_s")),
    Term("settling", 1, ("material.stop_angle_deg", "material.stop_speed_cm_s", "rules.rest_static",
                         "rules.thin_layer", "material.h_stop_cm", "rules.thick_cm")),
    Term("deposition", 1, ("rules.deposition_per_s", "rules.deposition_deficit", "rules.deposition_confined",
                           "rules.deposition_side_cm", "rules.thick_cm")),
    Term("erosion", 1, ("rules.erosion_per_s", "rules.thick_cm")),
    Term("transport", 2, ("rules.directional", "rules.inertia", "rules.flow_exponent", "rules.heading_time_s")),
    Term("gravity", 2, ("rules.vector_gravity",)),
    Term("friction", 2, ("rules.thin_friction", "material.h_stop_cm", "boundary.wall_friction",
                         "material.runout_cm")),
    Term("rounding", 2, ("rules.random", "run.mirror", "run.seed")),
    # grains.two_sizes: the coarse quanta of pass 1's exchange are settled at the start of pass 2
    # (with pass 1's settling thresholds), then travel with the shares (2), the gather (3), the source (4)
    Term("species", 2, ("grains.two_sizes", "grains.coarse_share", "grains.size_ratio", "grains.coarse_size_cm",
                        "grains.coarse_on_fine_deg", "grains.fine_on_coarse_deg", "grains.coarse_on_coarse_deg",
                        "grains.sieve_cm")),
    Term("gather", 3, ("rules.saltation",)),
    Term("source", 4, ("source.flux_cm3_s", "source.pour_s", "source.jet_radius_cm", "source.drop_height_cm",
                       "material.restitution", "material.saltation_cm", "rules.saltation",
                       "rules.impact_zone")),
    Term("boundaries", 0, ("boundary.kind", "boundary.radius_cm", "boundary.gap_cm", "boundary.pour_at_cm")),
    Term("intmath", 0),
    Term("blocks", 0, ("numerics.skip_frozen",), kernel_only=True),
)

TERMS_BY_NAME = {t.name: t for t in TERMS}
