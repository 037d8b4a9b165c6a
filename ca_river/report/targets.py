"""The paper's targets, the one table of tolerances, and the verdict of a measured check.

Every row of ``targets.md`` (K1-K10, P1-P9, H1-H8) is a :class:`Target` of :data:`TARGETS`.
A target's measurement (:mod:`ca_river.report.measure`) gives one or more :class:`Check`
objects; each names a tolerance of :data:`TOLERANCES`, and :func:`verdict` compares the
measured number with the paper's through it. Nothing else decides a verdict.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

MET, MISSED, NOT_MEASURABLE = "met", "missed", "not measurable"


@dataclass(frozen=True)
class Tolerance:
    """How close a measured value must come to the paper's.

    Parameters
    ----------
    kind : str
        ``abs``: ``|value - target| <= amount``; ``rel``: ``|value / target - 1| <= amount``;
        ``min``: ``value >= amount``; ``max``: ``value <= amount``; ``gt``: ``value > amount``;
        ``lt``: ``value < amount``.
    amount : float
        The allowed distance, or the bound.
    source : str
        Where the number comes from (the paper's own scatter, a disagreement of the paper
        with itself, or a choice made here, said as such).
    """

    kind: str
    amount: float
    source: str

    def describe(self, unit: str = "") -> str:
        """The tolerance in words, e.g. ``'within 1 deg'`` or ``'at least 0.5'``."""
        words = {"abs": f"within {self.amount:g} {unit}".strip(), "rel": f"within {100 * self.amount:g} %",
                 "min": f"at least {self.amount:g}", "max": f"at most {self.amount:g}",
                 "gt": f"above {self.amount:g}", "lt": f"below {self.amount:g}"}
        return words[self.kind]


#: The tolerances of every verdict, in one place, each with its source.
TOLERANCES = {
    "angle": Tolerance("abs", 1.0, "twice the paper's own disagreement on Phi0 (36.5 deg measured, 36 deg in its "
                                   "model section)"),
    "theta_c": Tolerance("abs", 30.0, "chosen here: 20 % of 150 deg; the paper gives no error bar and its two "
                                      "readings of the zone (150 deg, 28 cm of circumference) disagree by 2x"),
    "runout": Tolerance("rel", 0.25, "chosen here: 1 mm (5 grains of 200 um) of the paper's 4 mm, given without "
                                     "an error bar"),
    "omega_r_exponent": Tolerance("abs", 0.3, "chosen here: 15 % of the law's exponent -2 (the paper shows its data "
                                              "on the law without a fit error)"),
    "omega_t_exponent": Tolerance("abs", 0.1, "chosen here: 15 % of the law's exponent -2/3"),
    "law_ratio": Tolerance("rel", 0.3, "chosen here: delta_r is known to 25 % (K5) and tan Phi0 to 3 %"),
    "screw_ratio": Tolerance("rel", 0.3, "chosen here: as K7's ratio to its law (30 %); the paper states the "
                                         "screw law without measuring it"),
    "crest_cover": Tolerance("min", 0.9, "chosen here: the paper's crest over the whole sector theta_c < theta < "
                                         "360 deg, read as at least 90 % of its 5-deg entries above the centre"),
    "r_exponent": Tolerance("abs", 0.02, "chosen here: 6 % of 1/3, ten times the model's seed scatter "
                                         "(docs/convergence/seed_scatter.csv)"),
    "r_ratio": Tolerance("rel", 0.05, "chosen here: the cone's volume with Phi0 known to 0.5 deg (3 % in tan)"),
    "rate": Tolerance("rel", 0.5, "the paper's one significant figure (0.1 turns/s: 0.05 to 0.15)"),
    "majority": Tolerance("min", 0.5, "chosen here: most piles (the paper saw the river in every pile large "
                                      "enough)"),
    "at_least_one": Tolerance("min", 1.0, "the paper's qualitative statement: it happens at all"),
    "positive": Tolerance("gt", 0.0, "the paper's qualitative statement: the sign"),
    "negative": Tolerance("lt", 0.0, "the paper's qualitative statement: the sign"),
    "no_river_share": Tolerance("max", 0.05, "chosen here: a continuous share under 5 % of the samples is no "
                                             "stable river"),
    "band_distance": Tolerance("abs", 0.5, "the paper's pile diameter read to 1 cm (11 cm): 0.5 cm in radius"),
    "ring": Tolerance("rel", 0.25, "chosen here: the paper's 'about 6 cm' read to 1.5 cm"),
    "undulation": Tolerance("abs", 0.6, "three times the paper's largest stated error (0.20 deg)"),
    "delta_extent": Tolerance("rel", 0.25, "chosen here, as for delta_r (the formula carries delta_r's 25 %)"),
    "saltation": Tolerance("rel", 0.5, "chosen here: the paper says R1 is where the pile is as small as the "
                                       "saltation distance, no more precisely"),
    "ladder": Tolerance("min", 0.2, "chosen here: the foot stalls in at least 20 % more of the samples after x_ci "
                                    "than before (a ladder, not noise)"),
    "smooth": Tolerance("max", 0.1, "chosen here: 'smooth growth' read as the foot stalling in at most one in ten "
                                    "0.1-s intervals"),
    "smooth_fronts": Tolerance("max", 0.05, "chosen here: a stop-up front in at most one in twenty samples of "
                                            "the smooth growth"),
    "length": Tolerance("rel", 0.2, "the paper's two readings of the same diagram's line of pixels (12 and 15 cm) "
                                    "are 20 % apart"),
    "lines": Tolerance("rel", 0.25, "chosen here: 'lies on' read as within 25 %"),
    "roughness": Tolerance("rel", 0.5, "the paper's one significant figure (0.1 and 0.3 mm)"),
    "strata_contrast": Tolerance("max", 0.25, "chosen here: 'visible only once intermittent' read as strata "
                                              "before x_ci at most a quarter as strong as after"),
    "height_exponent": Tolerance("abs", 0.15, "issue 14's bound: b within 0.15 of 1/2"),
    "linear": Tolerance("min", 0.9, "chosen here: R^2 of a straight line through x_ci(F) of at least 0.9"),
}


@dataclass
class Check:
    """One measured comparison of a target.

    Parameters
    ----------
    what : str
        What is compared, in words.
    paper : str
        The paper's value as the report prints it.
    target : float or None
        The paper's number the tolerance is taken against (None for a bound: ``min``,
        ``max``, ``gt``, ``lt``).
    values : list of float
        The measured values, one per run or seed (their median is compared; the spread shown).
    unit : str
        Unit of the values.
    tolerance : str
        A key of :data:`TOLERANCES`.
    reason : str
        Why nothing could be measured (when ``values`` is empty).
    source : str
        The experiments (space-separated names) the values come from, where not the target's own.
    """

    what: str
    paper: str
    target: float | None
    values: list = field(default_factory=list)
    unit: str = ""
    tolerance: str = "positive"
    reason: str = ""
    source: str = ""

    @property
    def finite(self) -> list[float]:
        return [float(v) for v in self.values if v is not None and math.isfinite(float(v))]

    @property
    def value(self) -> float:
        """The median of the finite measured values (NaN when there are none): one wild run does not
        carry the verdict, as it would in a mean."""
        vals = self.finite
        return float(np.median(vals)) if vals else math.nan

    def spread(self) -> str:
        """The spread over runs: ``'n = 1'`` or ``'range a..b, n = k'``."""
        vals = self.finite
        if len(vals) < 2:
            return f"n = {len(vals)}"
        return f"range {min(vals):.3g}..{max(vals):.3g}, n = {len(vals)}"


def verdict(check: Check) -> tuple[str, str]:
    """``(verdict, words)`` of one check, from its median value and its tolerance only.

    Examples
    --------
    >>> verdict(Check("x_ci", "7 cm", 7.0, [4.4, 5.3], "cm", "length"))
    ('missed', 'missed by 2.15 cm (31 % from 7; tolerance within 20 %)')
    >>> verdict(Check("slope", "36.5 deg", 36.5, [36.0, 36.2], "deg", "angle"))[0]
    'met'
    >>> verdict(Check("r3", "exists", None, [], "cm", "at_least_one", reason="no pile reached it"))
    ('not measurable', 'not measurable: no pile reached it')
    """
    tol = TOLERANCES[check.tolerance]
    value = check.value
    if not math.isfinite(value):
        return NOT_MEASURABLE, f"not measurable: {check.reason or 'no value'}"
    unit = f" {check.unit}" if check.unit else ""
    if tol.kind in ("abs", "rel"):
        off = value - check.target
        rel = abs(off / check.target) if check.target else math.inf
        ok = abs(off) <= tol.amount if tol.kind == "abs" else rel <= tol.amount
        rel_text = f"{100 * rel:.0f} % from {check.target:g}; " if check.target else ""
        words = f"{abs(off):.3g}{unit} ({rel_text}tolerance {tol.describe(check.unit)})"
        return (MET, f"met: off by {words}") if ok else (MISSED, f"missed by {words}")
    ok = {"min": value >= tol.amount, "max": value <= tol.amount,
          "gt": value > tol.amount, "lt": value < tol.amount}[tol.kind]
    words = f"{value:.3g}{unit} (needs {tol.describe()})"
    return (MET, f"met: {words}") if ok else (MISSED, f"missed: {words}")


def row_verdict(checks: list[Check]) -> str:
    """A target's verdict: missed if any check missed, met if the rest met, else not measurable.

    >>> row_verdict([Check("a", "", None, [1], tolerance="positive"), Check("b", "", None, [])])
    'met'
    """
    verdicts = [verdict(c)[0] for c in checks]
    if MISSED in verdicts:
        return MISSED
    return MET if MET in verdicts else NOT_MEASURABLE


@dataclass(frozen=True)
class Target:
    """One row of ``targets.md``.

    Parameters
    ----------
    id : str
        Its number there (K1, P5, H8, ...).
    observable : str
        What is observed.
    paper : str
        The paper's value, as ``targets.md`` gives it.
    experiment : str
        The experiment whose outputs measure it (a key of :data:`ca_river.report.plan.EXPERIMENTS`),
        or ``""`` where none can.
    figure : str
        The figure that shows it (a key of :func:`ca_river.report.figures.collect`), or ``""``.
    reading : str
        Where the paper disagrees with itself: which reading the row uses (else ``""``).
    """

    id: str
    observable: str
    paper: str
    experiment: str
    figure: str = ""
    reading: str = ""


#: One target per row of targets.md, in its order.
TARGETS = [
    Target("K1", "a single river from apex to base that revolves around the pile",
           "appears by itself; clockwise or counter-clockwise by chance", "kinematics", "omega_vs_time"),
    Target("K2", "slope far from the river (rest angle Phi0)", "about 36.5 deg (about 36 deg in the model section)",
           "kinematics", "slope_vs_azimuth", "36.5 deg, the measured value (not the model section's 36 deg)"),
    Target("K3", "slope inside the river (stop angle Phi1)", "about 33 deg", "kinematics", "slope_vs_azimuth"),
    Target("K4", "slope against azimuth in the river's frame", "low-slope zone about 150 deg wide behind the river "
           "(theta_c about 150 deg), then flat at Phi0", "kinematics", "slope_vs_azimuth",
           "150 deg of azimuth (not the 28 cm of circumference, which implies r = 10.7 cm)"),
    Target("K5", "radius jump per passage delta_r (run-out on the flat floor)", "about 4 mm", "kinematics",
           "omega_vs_radius"),
    Target("K6", "crater at the apex", "crest slightly above the centre over theta_c < theta < 360 deg, "
           "screw-shaped: d(delta h)/d(theta) = -h'/omega", "kinematics", "crater"),
    Target("K7", "angular velocity against radius", "omega = 2F / (r^2 delta_r tan Phi0): log-log slope -2",
           "kinematics", "omega_vs_radius"),
    Target("K8", "radius against time", "r(t) = (3Ft / (pi tan Phi0))^(1/3)", "kinematics", "error_vs_runtime"),
    Target("K9", "angular velocity against time", "omega = (pi/3)^(2/3) 2F^(1/3) / (delta_r tan^(1/3) Phi0) "
           "t^(-2/3)", "kinematics", "omega_vs_time"),
    Target("K10", "revolution rate seen in one BCI pile", "about 0.1 turns/s (radius not given)", "kinematics",
           "omega_vs_time", "0.1 turns/s taken as it stands (it fits K7 only for a small pile, F about 0.8 "
           "cm^3/s at r = 3 cm): the model's BCI pile is compared with it directly"),
    Target("P1", "r < r1", "continuous rivers appear and disappear ('unstable')", "phase-diagram", "phase_diagram"),
    Target("P2", "r1 < r < r2", "one stable continuous river", "phase-diagram", "phase_diagram"),
    Target("P3", "r2 < r < r3", "continuous and intermittent episodes alternate; intermittent takes a growing "
           "share", "phase-diagram", "phase_diagram"),
    Target("P4", "r > r3", "intermittent only", "phase-diagram", "phase_diagram"),
    Target("P5", "F above about 1 cm^3/s", "no stable continuous river: direct transition unstable to "
           "intermittent at R2", "phase-diagram", "phase_diagram"),
    Target("P6", "below R1", "the pile is smaller than the saltation distance from the impact point, so no "
           "crater forms", "phase-diagram", "phase_diagram"),
    Target("P7", "reference piles", "continuous: 11 cm diameter; intermittent: 17 cm diameter, smooth inner disc "
           "and an undulating outer ring about 6 cm wide", "phase-diagram", "top_views",
           "the ring's 6 cm as given (P9's formula gives l = 3.4 cm, not 6 cm: P9 is checked on its own)"),
    Target("P8", "undulations (intermittent)", "valleys 37.1 +- 0.16 deg, crests 36.1 +- 0.20 deg",
           "phase-diagram", "top_views", "P8's measured angles (not P9's 33 deg deltas)"),
    Target("P9", "deltas at the base (intermittent)", "stop angle Phi1 about 33 deg, base about delta_r, radial "
           "extent from (l + delta_r) tan Phi1 = l tan Phi0", "phase-diagram", "top_views",
           "P9's formula with the model's own measured angles and base (not P7's 6 cm, not P8's 36-37 deg)"),
    Target("H1", "spatio-temporal diagram of the heap's foot", "smooth growth, then a ladder (avalanches down, "
           "stop-up fronts climbing)", "hele-shaw", "spatiotemporal"),
    Target("H2", "critical length x_ci at w = 4 mm", "about 7 cm (F = 0.125 cm^3/s in a caption, 0.25 cm^3/s in "
           "the text)", "hele-shaw", "hele_shaw", "the text's F = 0.25 cm^3/s (not the caption's 0.125)"),
    Target("H3", "x_ci against F", "the transition line rises with F: larger flux keeps the flow continuous "
           "longer", "hele-shaw", "hele_shaw"),
    Target("H4", "x_ci against w", "at fixed F, a wider cell turns intermittent at a smaller heap", "hele-shaw",
           "hele_shaw"),
    Target("H5", "revolving-river analogy", "the w = 12 mm line lies on the sandpile's R2/R3 lines", "hele-shaw",
           "hele_shaw", "the text's R2/R3 (not the caption's R1/R2)"),
    Target("H6", "stratification", "visible only once the heap is intermittent", "segregation", "segregation"),
    Target("H7", "surface roughness (segregation hypothesis)", "rms elevation over 12 mm windows grows from "
           "about 0.1 mm near the top to about 0.3 mm near the foot", "hele-shaw", "roughness"),
    Target("H8", "feeding height held fixed above the apex (Alonso-Llanes et al. 2017)", "the critical size grows "
           "linearly with F and as the square root of the feeding height H", "hele-shaw", "hele_shaw_height"),
]
