"""The report's figures: the experiments' own, beside the paper's analogues drawn from its text.

The paper's figures are not in its text (``targets.md``), so an analogue draws only the
lines and values the text gives: the laws of K7-K9, the slope step of K4, the transition
flux and reference piles of P5 and P7, the 7 cm x_ci of H2 and the roughness of H7.
"""

from __future__ import annotations

import io
import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

#: The paper's numbers the analogues are drawn with (from targets.md).
PAPER = {"rest_deg": 36.5, "stop_deg": 33.0, "theta_c_deg": 150.0, "delta_r_cm": 0.4, "f_star": 1.0,
         "continuous_r_cm": 5.5, "intermittent_r_cm": 8.5, "x_ci_cm": 7.0, "x_ci_fluxes": (0.125, 0.25)}


@dataclass
class Figure:
    """One figure of the report: the model's (a PNG) beside the paper's analogue (a PNG or None)."""

    key: str
    title: str
    model: bytes | None
    paper: bytes | None
    caption: str


def _png(fig) -> bytes:
    import matplotlib.pyplot as plt

    buf = io.BytesIO()
    fig.tight_layout()
    fig.savefig(buf, format="png", dpi=90)
    plt.close(fig)
    return buf.getvalue()


def _axes(size=(4.6, 3.4)):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt.subplots(figsize=size)


def paper_slope_vs_azimuth() -> bytes:
    """K3, K4: Phi1 in the low-slope zone up to theta_c behind the river, Phi0 beyond."""
    fig, ax = _axes()
    ax.step([0, PAPER["theta_c_deg"], 360], [PAPER["stop_deg"], PAPER["rest_deg"], PAPER["rest_deg"]], "k-",
            where="post")
    ax.set(xlim=(0, 360), ylim=(31, 38), xlabel="angle behind the river (deg)", ylabel="flank slope (deg)",
           title="paper (text): Phi1 = 33 up to theta_c = 150, then Phi0 = 36.5")
    ax.title.set_fontsize(8)
    return _png(fig)


def paper_omega(key: str) -> bytes:
    """K7 (``key = 'r'``) or K9 (``'t'``): the paper's laws at F = 0.25, 0.5, 1 cm^3/s, delta_r = 4 mm."""
    fig, ax = _axes()
    tan0, dr = math.tan(math.radians(PAPER["rest_deg"])), PAPER["delta_r_cm"]
    for flux in (0.25, 0.5, 1.0):
        if key == "r":
            x = np.linspace(2.0, 8.0, 50)
            ax.loglog(x, 2 * flux / (x ** 2 * dr * tan0), label=f"F = {flux:g}")
        else:
            x = np.linspace(50.0, 400.0, 50)
            ax.loglog(x, (math.pi / 3) ** (2 / 3) * 2 * flux ** (1 / 3) / (dr * tan0 ** (1 / 3)) * x ** (-2 / 3),
                      label=f"F = {flux:g}")
    ax.set(xlabel="foot radius r (cm)" if key == "r" else "time t (s)", ylabel="omega (rad/s)",
           title=("paper: omega = 2F/(r^2 dr tan Phi0)" if key == "r" else
                  "paper: omega ~ t^(-2/3)") + ", dr = 4 mm, Phi0 = 36.5")
    ax.title.set_fontsize(8)
    ax.legend(fontsize=7)
    return _png(fig)


def paper_phase_diagram() -> bytes:
    """P5, P7: no stable river above F about 1 cm^3/s; the reference piles' radii."""
    fig, ax = _axes()
    ax.axhline(PAPER["f_star"], color="k", ls="--", lw=1)
    ax.text(0.3, PAPER["f_star"] * 1.05, "F about 1: no stable river above", fontsize=7)
    for r, text in ((PAPER["continuous_r_cm"], "continuous pile"), (PAPER["intermittent_r_cm"], "intermittent pile")):
        ax.axvline(r, color="tab:blue" if "cont" in text else "tab:orange", lw=1.5)
        ax.text(r + 0.1, 0.3, text, rotation=90, fontsize=7)
    ax.set(xlim=(0, 10), ylim=(0, 2.5), xlabel="pile radius r (cm)", ylabel="flux F (cm^3/s)",
           title="paper (text): the lines the text gives of Fig. 1")
    ax.title.set_fontsize(8)
    return _png(fig)


def paper_hele_shaw() -> bytes:
    """H2-H4: x_ci about 7 cm at w = 4 mm (F as caption / text); the line rises with F, falls with w."""
    fig, ax = _axes()
    ax.plot([PAPER["x_ci_cm"]] * 2, PAPER["x_ci_fluxes"], "k-", lw=3, alpha=0.6, label="w = 4 mm (caption / text F)")
    ax.annotate("wider w: smaller x_ci", xy=(5.0, 0.4), xytext=(6.5, 0.4), fontsize=7,
                arrowprops=dict(arrowstyle="->"))
    ax.set(xlim=(0, 10), ylim=(0, 0.6), xlabel="x_ci (cm)", ylabel="flux F (cm^3/s)",
           title="paper (text): x_ci about 7 cm at w = 4 mm; rises with F")
    ax.title.set_fontsize(8)
    ax.legend(fontsize=7)
    return _png(fig)


def paper_roughness() -> bytes:
    """H7: rms elevation over 12 mm windows from about 0.1 mm at the top to about 0.3 mm at the foot."""
    fig, ax = _axes()
    ax.plot([0, 1], [0.1, 0.3], "k-")
    ax.set(xlim=(0, 1), ylim=(0, 0.4), xlabel="position along the heap (0 top, 1 foot)", ylabel="rms elevation (mm)",
           title="paper (text): 0.1 mm near the top to 0.3 mm near the foot")
    ax.title.set_fontsize(8)
    return _png(fig)


def model_roughness(profiles: list[tuple[str, list[float]]]) -> bytes | None:
    """H7 on the model: rms elevation per 12 mm window against position along each heap (None without heaps)."""
    if not profiles:
        return None
    fig, ax = _axes()
    for label, rough in profiles:
        ax.plot(np.linspace(0, 1, len(rough)), rough, "o-", ms=3, label=label)
    ax.set(xlabel="position along the heap (0 top, 1 foot)", ylabel="rms elevation (mm)",
           title="model: rms elevation over 12 mm windows, last snapshot")
    ax.title.set_fontsize(8)
    ax.legend(fontsize=6)
    return _png(fig)


def _read(path: Path | None) -> bytes | None:
    return Path(path).read_bytes() if path is not None and Path(path).is_file() else None


def _spatiotemporal(hs) -> Path | None:
    """The spatio-temporal diagram of a w = 4 mm heap: from a kept run folder, else one the folder holds."""
    if hs is None:
        return None
    for row in hs.rows():
        run = hs.run_of(row)
        if run is not None and math.isclose(row["gap_cm"], 0.4) and run.spatiotemporal_png_path.is_file():
            return run.spatiotemporal_png_path
    found = sorted(hs.source.folder.glob("spatiotemporal_w4mm*.png")) or sorted(hs.source.folder.glob("spatio*.png"))
    return found[0] if found else None


def collect(evidence: dict, roughness: list[tuple[str, list[float]]]) -> dict[str, Figure]:
    """Every figure the rows refer to, by key; a model figure an experiment did not draw is None."""
    kin, pd, hs, conv = (evidence.get(n) for n in ("kinematics", "phase-diagram", "hele-shaw", "convergence"))
    fig = lambda out, name: _read(out.figure(name)) if out else None   # noqa: E731
    return {
        "phase_diagram": Figure("phase_diagram", "Phase diagram (the paper's Fig. 1)", fig(pd, "phase_diagram.png"),
                                paper_phase_diagram(), "Each run a strip coloured by regime along its radius; R1, R2, "
                                "R3 join the per-flux means."),
        "top_views": Figure("top_views", "Continuous and intermittent piles (the paper's Fig. 2)",
                            fig(pd, "top_views.png"), None, "A snapshot in a continuous and one in an intermittent "
                            "stretch (phase-diagram experiment); the paper's reference piles are in the phase "
                            "diagram's analogue."),
        "slope_vs_azimuth": Figure("slope_vs_azimuth", "Slope against azimuth in the river's frame (Fig. 3)",
                                   fig(kin, "slope_vs_azimuth.png"), paper_slope_vs_azimuth(),
                                   "Flank slope between 0.3 R and 0.8 R against the angle behind the river."),
        "crater": Figure("crater", "The crater's crest in the river's frame (K6)", fig(kin, "crater.png"), None,
                         "Crest height above the centre against the angle behind the river."),
        "omega_vs_radius": Figure("omega_vs_radius", "omega against r (Fig. 6)", fig(kin, "omega_vs_radius.png"),
                                  paper_omega("r"), "Measured windows, the mass-balance law with the measured "
                                  "delta_r and Phi0, and slope -2."),
        "omega_vs_time": Figure("omega_vs_time", "omega against t (Fig. 7)", fig(kin, "omega_vs_time.png"),
                                paper_omega("t"), "Measured windows and slope -2/3."),
        "spatiotemporal": Figure("spatiotemporal", "Spatio-temporal diagram of the Hele-Shaw heap's foot (Fig. 9)",
                                 _read(_spatiotemporal(hs)), None, "The surface against the front plate at every "
                                 "sample; x_ci marked. The paper's text gives no values of its Fig. 9 to draw."),
        "hele_shaw": Figure("hele_shaw", "x_ci against F and w (Fig. 10)", fig(hs, "hele_shaw.png"),
                            paper_hele_shaw(), "One line per gap (seed means, seeds as dots); the paper's point."),
        "hele_shaw_height": Figure("hele_shaw_height", "x_ci against the feeding height H (H8)",
                                   fig(evidence.get("hele-shaw-height"), "hele_shaw_height.png"), None,
                                   "w = 4 mm, one line per flux (seed means, seeds as dots), the fitted exponent "
                                   "and the H^(1/2) law; x_ci against F is Fig. 10's."),
        "roughness": Figure("roughness", "Surface roughness of the Hele-Shaw heap (Fig. 11)",
                            model_roughness(roughness), paper_roughness(),
                            "rms elevation about a straight line in 12 mm windows, w = 4 mm heaps."),
        "segregation": Figure("segregation", "Two grain sizes on the Hele-Shaw heap (H6, H7)",
                              fig(evidence.get("segregation"), "segregation.png"), None,
                              "Surface coarse share, layering before and after x_ci and roughness of the heaps "
                              "of one size and of two (segregation experiment); the paper's text gives no values "
                              "of its strata to draw."),
        "error_vs_runtime": Figure("error_vs_runtime", "Error against run time (convergence experiment)",
                                   fig(conv, "error_vs_runtime.png"), None,
                                   "Each quantity's error against the finest cell, against the run's wall time."),
    }
