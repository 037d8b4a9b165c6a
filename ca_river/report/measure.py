"""The checks of every target, measured from the experiments' outputs (:mod:`ca_river.report.evidence`).

:func:`measure` gives the :class:`~ca_river.report.targets.Check` list of one target. Each
measurement reads only what the experiments wrote (tables, side files, and the run folders
where the experiment's folder keeps them); a quantity they do not hold comes back as a
check without values and with the reason, never as a number from elsewhere.
"""

from __future__ import annotations

import math
import re

import numpy as np

from ca_river.report.targets import Check

NAN = math.nan
#: A run counts as intermittent for P7-P9 when this share of its samples is labelled intermittent.
INTERMITTENT_SHARE = 0.1


def _finite(v) -> bool:
    return isinstance(v, (int, float)) and math.isfinite(v)


def _kin(ev):
    out = ev.get("kinematics")
    return out.rows() if out else []


def _rivers(ev) -> list[dict]:
    return [r for r in _kin(ev) if _finite(r.get("direction")) and r["direction"] != 0]


def _no_river(ev) -> str:
    rows = _kin(ev)
    if not rows:
        return "the kinematics experiment has no rows"
    return f"none of the {len(rows)} piles formed a settled river"


def _column(rows, key) -> list[float]:
    return [r[key] for r in rows if _finite(r.get(key))]


def _k1(ev, scene):
    rows = _kin(ev)
    turned = [1.0 if _finite(r.get("turns_after_onset")) and r["direction"] != 0 and r["turns_after_onset"] >= 1 else 0.0
              for r in rows]
    rivers = [r for r in rows if r["direction"] != 0 and r["turns_after_onset"] >= 1]
    ways = [sum(r["direction"] > 0 for r in rivers), sum(r["direction"] < 0 for r in rivers)]
    return [Check("share of piles whose river settled and turned at least one turn one way", "appears by itself",
                  None, turned, "", "majority", reason=_no_river(ev)),
            Check("piles turning the rarer way (counter-clockwise / clockwise: "
                  f"{ways[0]} / {ways[1]})", "either way by chance", None,
                  [float(min(ways))] if len(rivers) >= 2 else [], "", "at_least_one",
                  reason="fewer than two piles with a river: the chance of the direction cannot be seen")]


def _k_column(key, what, paper, target, unit, tol):
    def measure(ev, scene):
        return [Check(what, paper, target, _column(_rivers(ev), key), unit, tol, reason=_no_river(ev))]
    return measure


def _k7(ev, scene):
    rivers, why = _rivers(ev), _no_river(ev)
    return [Check("log-log slope of omega against r", "-2", -2.0, _column(rivers, "omega_r_exponent"), "",
                  "omega_r_exponent", reason=why),
            Check("omega / (2F / (r^2 delta_r tan Phi0)), delta_r the measured jump at the foot (K5)", "1", 1.0,
                  _column(rivers, "omega_law_ratio"), "", "law_ratio", reason=why),
            Check("the same ratio with delta_r = the scene's run-out", "1", 1.0,
                  _column(rivers, "omega_law_ratio_runout"), "", "law_ratio", reason=why)]


def _pile_growth(ev) -> tuple[list, list, str, str]:
    """r(t) exponents and law ratios: the kinematics piles' own folders, else the convergence runs at dx 0.1 cm."""
    from ca_river.experiments.convergence import measure_pile

    kin = ev.get("kinematics")
    exps, ratios = [], []
    for row in _kin(ev):
        run = kin.run_of(row)
        if run is not None and row.get("boundary") == "bcii":
            try:
                m = measure_pile(run.path)
            except (OSError, ValueError, KeyError):
                continue
            exps.append(m["r_t_exponent"])
            ratios.append(m["r_law_ratio"])
    if exps:
        return exps, ratios, "the kinematics piles (last two thirds of each run)", "kinematics"
    conv = ev.get("convergence")
    if conv is None:
        return [], [], "the kinematics folder keeps no run folders and no convergence experiment was read", ""
    runs = {r["run"]: r for r in conv.rows("runs.csv")}
    default = [r for r in runs.values() if r["dx_cm"] == 0.1 and r["courant"] == 0.5]
    for run in default:
        for row in conv.rows("convergence.csv"):
            scene_name = run["scene"]
            if row["quantity"].startswith(f"{scene_name}:") and row["dx_cm"] == run["dx_cm"] and \
                    math.isclose(row["dt_s"], run["dt_s"]) and row["wall_s"] == run["wall_s"]:
                (exps if row["quantity"].endswith("r_t_exponent") else
                 ratios if row["quantity"].endswith("r_law_ratio") else []).append(row["value"])
    return exps, ratios, "the convergence runs at the default cell (0.1 cm) and Courant number (0.5)", "convergence"


def _k8(ev, scene):
    exps, ratios, where, source = _pile_growth(ev)
    return [Check(f"log-log slope of r against t ({where})", "1/3", 1 / 3, exps, "", "r_exponent", reason=where,
                  source=source),
            Check("r at the end / (3Ft / (pi tan Phi0))^(1/3)", "1", 1.0, ratios, "", "r_ratio", reason=where,
                  source=source)]


def _k10(ev, scene):
    kin = ev.get("kinematics")
    windows = kin.side.get("windows.json") if kin else None
    rates = []
    for index, row in enumerate(_kin(ev)):
        if row.get("boundary") == "bci" and windows and index < len(windows) and windows[index]:
            omega = [w for w in windows[index]["omega"] if _finite(w)]
            if omega:
                rates.append(float(np.median(omega)) / (2 * math.pi))
    if windows is None:
        why = "the kinematics folder keeps no windows.json (the omega windows); the report's own run writes it"
    else:
        why = "the BCI pile formed no settled river"
    return [Check("median revolution rate of the BCI pile after its river settled", "0.1 turns/s", 0.1, rates,
                  "turns/s", "rate", reason=why)]


def _phase(ev, table="phase_runs.csv"):
    """The phase diagram's run rows, each with its r1, r2, r3 from ``phase_diagram.csv`` (same flux and seed)."""
    out = ev.get("phase-diagram")
    if not out:
        return []
    lines = {(r["flux_cm3_s"], r["seed"]): r for r in out.rows("phase_diagram.csv")}
    if table == "phase_diagram.csv":
        return list(lines.values())
    return [{**r, **{k: lines.get((r["flux_cm3_s"], r["seed"]), {}).get(k, NAN) for k in ("r1_cm", "r2_cm", "r3_cm")}}
            for r in out.rows(table)]


def _p1(ev, scene):
    rows = _phase(ev)
    r1 = [f"F = {r['flux_cm3_s']:g}: {r['r1_cm']:.2f} cm" for r in rows if _finite(r.get("r1_cm"))]
    return [Check("runs whose river first came and went before it settled (an r1 exists); " + ("; ".join(r1) or
                  "none"), "unstable below r1", None, [float(len(r1))] if rows else [], "runs", "at_least_one",
                  reason="the phase diagram has no rows")]


def _p2(ev, scene):
    rows = [r for r in _phase(ev) if _finite(r.get("r1_cm")) and _finite(r.get("r2_cm"))]
    return [Check("width r2 - r1 of the stable-river band; " + "; ".join(
                  f"F = {r['flux_cm3_s']:g}: {r['r1_cm']:.2f}-{r['r2_cm']:.2f} cm" for r in rows),
                  "a band of one stable river", None, [r["r2_cm"] - r["r1_cm"] for r in rows], "cm", "positive",
                  reason="no run has both r1 and r2")]


def intermittent_trend(bands_text: str, from_cm: float) -> float:
    """Slope (per cm) of the intermittent share against radius over the 1 cm bands from ``from_cm`` out.

    >>> round(intermittent_trend("4-5:0.10 5-6:0.20 6-7:0.40", 4.2), 3)
    0.15
    >>> intermittent_trend("6-7:0.40", 4.2)
    nan
    """
    bands = [(float(lo), float(hi), float(s)) for lo, hi, s in re.findall(r"([\d.]+)-([\d.]+):([\d.]+)",
                                                                           str(bands_text))]
    pts = [((lo + hi) / 2, s) for lo, hi, s in bands if hi > from_cm]
    if len(pts) < 2:
        return NAN
    x, y = np.array(pts).T
    return float(np.polyfit(x, y, 1)[0])


def _p3(ev, scene):
    rows = [r for r in _phase(ev) if _finite(r.get("r2_cm"))]
    slopes = [intermittent_trend(r["intermittent_share_by_radius"], r["r2_cm"]) for r in rows]
    return [Check("slope of the intermittent share against radius beyond r2", "a growing share", None, slopes,
                  "per cm", "positive", reason="no run has an r2 with two bands of radius beyond it")]


def _largest_pile(ev) -> str:
    radii = _column(_phase(ev), "final_radius_cm")
    return f"the largest pile grew to r = {max(radii):.2f} cm" if radii else "the phase diagram has no rows"


def _p4(ev, scene):
    return [Check("r3, beyond which the pile is intermittent only", "exists", None,
                  _column(_phase(ev), "r3_cm"), "cm", "positive",
                  reason=f"no run reached r3 ({_largest_pile(ev)}; the paper's intermittent pile has r = 8.5 cm)")]


def _p5(ev, scene):
    rows = _phase(ev)
    high = [r for r in rows if r["flux_cm3_s"] > 1.0]
    low = [r for r in rows if r["flux_cm3_s"] < 1.0]
    return [Check("share of continuous samples at F above 1 cm^3/s (" +
                  ", ".join(sorted({f"{r['flux_cm3_s']:g}" for r in high})) + ")", "no stable river", None,
                  _column(high, "share_continuous"), "", "no_river_share",
                  reason="the plan has no flux above 1 cm^3/s"),
            Check("runs with a stable river (an r1) at F below 1 cm^3/s", "a stable river below", None,
                  [float(sum(_finite(r.get("r1_cm")) for r in low))] if low else [], "runs", "at_least_one",
                  reason="the plan has no flux below 1 cm^3/s"),
            Check("runs at F above 1 cm^3/s that turn intermittent with no stable river before (an r2, no r1)",
                  "the direct transition at R2", None,
                  [float(sum(_finite(r.get("r2_cm")) and not _finite(r.get("r1_cm")) for r in high))] if high else [],
                  "runs", "at_least_one", reason="the plan has no flux above 1 cm^3/s")]


def _p6(ev, scene):
    salt = scene["material"]["saltation_cm"]
    return [Check(f"r1 / the saltation distance ({salt:g} cm, the scene's material.saltation_cm)", "1 (R1 is where "
                  "the pile is as small as the saltation distance)", 1.0,
                  [r / salt for r in _column(_phase(ev), "r1_cm")], "", "saltation", reason="no run has an r1")]


def _band_distance(ev, radius_cm: float) -> tuple[list, str]:
    by_flux: dict[float, list] = {}
    for r in _phase(ev):
        if _finite(r.get("r1_cm")) and _finite(r.get("r2_cm")):
            d = 0.0 if r["r1_cm"] <= radius_cm <= r["r2_cm"] else min(abs(radius_cm - r["r1_cm"]),
                                                                      abs(radius_cm - r["r2_cm"]))
            by_flux.setdefault(r["flux_cm3_s"], []).append(d)
    if not by_flux:
        return [], ""
    flux = min(by_flux, key=lambda f: np.mean(by_flux[f]))
    return by_flux[flux], f" (closest at F = {flux:g})"


def _intermittent_runs(ev) -> list[dict]:
    return [r for r in _phase(ev) if _finite(r.get("share_intermittent"))
            and r["share_intermittent"] >= INTERMITTENT_SHARE]


def _p7(ev, scene):
    dist, at = _band_distance(ev, 5.5)
    r3 = _column(_phase(ev), "r3_cm")
    return [Check(f"distance of r = 5.5 cm from the model's stable-river band r1..r2{at}", "11 cm across: inside",
                  0.0, dist, "cm", "band_distance", reason="no run has both r1 and r2"),
            Check(f"width of the rough outer ring of the piles at least {100 * INTERMITTENT_SHARE:g} % intermittent",
                  "about 6 cm", 6.0, _column(_intermittent_runs(ev), "ring_width_cm"), "cm", "ring",
                  reason="no run was intermittent enough"),
            Check("8.5 cm - r3 (the intermittent pile lies beyond r3)", "17 cm across: beyond r3", None,
                  [8.5 - r for r in r3], "cm", "positive", reason=f"no run reached r3 ({_largest_pile(ev)})")]


def _p8(ev, scene):
    rows = [r for r in _intermittent_runs(ev) if _finite(r.get("outer_valley_slope_deg"))
            and _finite(r.get("outer_crest_slope_deg"))]
    why = "no intermittent run with valleys and crests on its outer flank"
    return [Check("valley slope, outer half of the flank", "37.1 +- 0.16 deg", 37.1,
                  _column(rows, "outer_valley_slope_deg"), "deg", "undulation", reason=why),
            Check("crest slope, outer half of the flank", "36.1 +- 0.20 deg", 36.1,
                  _column(rows, "outer_crest_slope_deg"), "deg", "undulation", reason=why),
            Check("valley minus crest", "1.0 deg", 1.0,
                  [r["outer_valley_slope_deg"] - r["outer_crest_slope_deg"] for r in rows], "deg", "undulation",
                  reason=why)]


def _p9(ev, scene):
    rows = [r for r in _phase(ev) if _finite(r.get("deltas")) and r["deltas"] >= 1]
    why = "no delta was found at the foot of any pile"
    runout = scene["material"]["runout_cm"]
    return [Check("slope of the deltas", "about 33 deg", 33.0, _column(rows, "delta_slope_deg"), "deg", "angle",
                  reason=why),
            Check("base of the deltas", "about delta_r = 0.4 cm", 0.4, _column(rows, "delta_base_cm"), "cm",
                  "runout", reason=why),
            Check(f"radial extent l / the formula's, with the model's angles and base (run-out {runout:g} cm)",
                  "1", 1.0, [r["delta_l_cm"] / r["delta_l_predicted_cm"] for r in rows
                             if _finite(r.get("delta_l_predicted_cm")) and r["delta_l_predicted_cm"] > 0],
                  "", "delta_extent", reason=why)]


def _hs(ev) -> list[dict]:
    out = ev.get("hele-shaw")
    return out.rows() if out else []


def _h1(ev, scene):
    rows = _hs(ev)
    cut = [r for r in rows if _finite(r.get("x_ci_cm"))]
    why = "no heap turned intermittent"
    why_on = "the Hele-Shaw table has no x_on column (written before session 14)"
    return [Check("share of heaps whose foot turned from smooth growth to a ladder (an x_ci)", "smooth, then a "
                  "ladder", None, [1.0 if _finite(r.get("x_ci_cm")) else 0.0 for r in rows], "", "majority",
                  reason="the Hele-Shaw experiment has no rows"),
            Check("stall share of the foot after x_ci minus before", "a ladder after", None,
                  [r["stall_share_after"] - r["stall_share_before"] for r in cut
                   if _finite(r.get("stall_share_after")) and _finite(r.get("stall_share_before"))], "", "ladder",
                  reason=why),
            Check("share of samples with a stop-up front climbing after x_ci", "stop-up fronts climbing", None,
                  _column(cut, "stopup_share_after"), "", "positive", reason=why),
            Check("stall share of the foot during its smooth growth (before its first 0.4-s plateau, x_on)",
                  "smooth growth", None, _column(rows, "stall_share_below_on"), "", "smooth", reason=why_on),
            Check("share of samples with a stop-up front during the smooth growth", "no stop-up front", None,
                  _column(rows, "stopup_share_below_on"), "", "smooth_fronts", reason=why_on)]


def _xci(rows, gap, flux) -> list[float]:
    return [r["x_ci_cm"] for r in rows if math.isclose(r["gap_cm"], gap) and math.isclose(r["flux_cm3_s"], flux)
            and _finite(r.get("x_ci_cm"))]


def _h2(ev, scene):
    rows = _hs(ev)
    caption = _xci(rows, 0.4, 0.125)
    side = f" (at the caption's F = 0.125: {np.mean(caption):.2f} cm, not judged)" if caption else ""
    return [Check(f"x_ci at w = 4 mm, F = 0.25 cm^3/s{side}", "about 7 cm", 7.0, _xci(rows, 0.4, 0.25), "cm",
                  "length", reason="no heap at w = 4 mm and F = 0.25 cm^3/s turned intermittent")]


def _slopes(rows, along: str, fixed: str, fixed_value: float) -> list[float]:
    """Per seed, the slope of x_ci against ``along`` at ``fixed`` = ``fixed_value`` (two values at least)."""
    out = []
    for seed in sorted({r["seed"] for r in rows}):
        pts = [(r[along], r["x_ci_cm"]) for r in rows if r["seed"] == seed and math.isclose(r[fixed], fixed_value)
               and _finite(r.get("x_ci_cm"))]
        if len({p[0] for p in pts}) >= 2:
            x, y = np.array(pts).T
            out.append(float(np.polyfit(x, y, 1)[0]))
    return out


def _h3(ev, scene):
    rows = _hs(ev)
    return [Check(f"slope of x_ci against F at w = {10 * g:g} mm", "rises with F", None,
                  _slopes(rows, "flux_cm3_s", "gap_cm", g), "cm per cm^3/s", "positive",
                  reason="fewer than two fluxes with an x_ci") for g in sorted({r["gap_cm"] for r in rows})]


def _h4(ev, scene):
    rows = _hs(ev)
    return [Check(f"slope of x_ci against w at F = {f:g} cm^3/s", "falls with w", None,
                  _slopes(rows, "gap_cm", "flux_cm3_s", f), "cm per cm", "negative",
                  reason="fewer than two gaps with an x_ci") for f in sorted({r["flux_cm3_s"] for r in rows})]


def _h5(ev, scene):
    r2: dict[float, list] = {}
    for r in _phase(ev, "phase_diagram.csv"):
        if _finite(r.get("r2_cm")):
            r2.setdefault(r["flux_cm3_s"], []).append(r["r2_cm"])
    ratios, where = [], []
    for flux, values in sorted(r2.items()):
        xs = _xci(_hs(ev), 1.2, flux)
        ratios += [x / float(np.mean(values)) for x in xs]
        where += [f"F = {flux:g}"] if xs else []
    r3 = _column(_phase(ev, "phase_diagram.csv"), "r3_cm")
    note = "" if r3 else "; the model has no R3 line to compare with"
    return [Check(f"x_ci at w = 12 mm / the sandpile's r2 at the same F ({', '.join(where) or 'no common F'}){note}",
                  "1 (on the line)", 1.0, ratios, "", "lines",
                  reason="no flux has both a sandpile r2 and a w = 12 mm x_ci", source="hele-shaw phase-diagram")]


def _two_size_heaps(ev) -> list[dict]:
    out = ev.get("segregation")
    return [r for r in (out.rows() if out else []) if _finite(r.get("coarse_share")) and r["coarse_share"] > 0]


def _no_segregation(ev, missing: str) -> str:
    """Why a two-size check has no values: no segregation experiment, or ``missing`` in its table."""
    if ev.get("segregation") is None:
        return "the segregation experiment (two grain sizes) is not in a --fast report"
    return missing


def _h6(ev, scene):
    heaps = [r for r in _two_size_heaps(ev) if _finite(r.get("strat_std_before")) and _finite(r.get("strat_std_after"))
             and r["strat_std_after"] > 0]
    return [Check("layering of the two-size heaps before x_ci / after (rms of the coarse share down each column)",
                  "strata only once intermittent", None, [r["strat_std_before"] / r["strat_std_after"] for r in heaps],
                  "", "strata_contrast", source="segregation",
                  reason=_no_segregation(ev, "no two-size heap turned intermittent (no x_ci to split its "
                                             "layering at)"))]


def window_roughness_mm(profile_cm: np.ndarray, dx_cm: float, window_cm: float = 1.2) -> list[float]:
    """The rms elevation (mm) about a straight line in each window of ``window_cm`` along a surface profile.

    Windows are laid from the first cell on, the last partial window left out.

    >>> x = np.arange(48) * 0.1
    >>> [round(v, 3) for v in window_roughness_mm(2.0 - 0.7 * x + 0.01 * np.sin(2 * np.pi * x / 0.4), 0.1)]
    [0.069, 0.069, 0.069, 0.069]
    """
    n = max(3, int(round(window_cm / dx_cm)))
    out = []
    for start in range(0, len(profile_cm) - n + 1, n):
        y = np.asarray(profile_cm[start:start + n], float)
        x = np.arange(n) * dx_cm
        residual = y - np.polyval(np.polyfit(x, y, 1), x)
        out.append(float(np.sqrt(np.mean(residual ** 2)) * 10.0))
    return out


def heap_roughness(run) -> list[float]:
    """rms elevation (mm) per 12 mm window of a Hele-Shaw heap's last surface against the front plate
    (what the camera saw), from the heap's top (its highest cell: the slope begins there, the pour
    lies between it and the wall) down to where the surface falls below the 0.5 cm reading line."""
    last = run.last_snapshot()
    surface = np.asarray(last["static_cm"], float)[:, 0]
    top = int(np.argmax(surface))
    heap = np.nonzero(surface > 0.5)[0]
    if heap.size < 6 or heap[-1] <= top:
        return []
    return window_roughness_mm(surface[top: heap[-1] + 1], float(last["dx_cm"]))


def roughness_profiles(ev) -> list[tuple[str, list[float]]]:
    """``(label, windows)`` of every kept w = 4 mm heap with at least two 12 mm windows."""
    hs = ev.get("hele-shaw")
    out = []
    for row in _hs(ev):
        run = hs.run_of(row)
        if run is not None and math.isclose(row["gap_cm"], 0.4):
            rough = heap_roughness(run)
            if len(rough) >= 2:
                out.append((f"F = {row['flux_cm3_s']:g}, seed {row['seed']:g}", rough))
    return out


def _h7(ev, scene):
    profiles = roughness_profiles(ev)
    hs = ev.get("hele-shaw")
    kept = hs is not None and any(hs.run_of(r) is not None for r in _hs(ev))
    why = ("the heaps at w = 4 mm are shorter than two 12 mm windows above the reading line" if kept else
           "the Hele-Shaw folder keeps no snapshots (a committed folder keeps its table only)")
    heaps = _two_size_heaps(ev)
    no_heap = _no_segregation(ev, "no two-size heap has a roughness near the top and the foot")
    return [Check("rms elevation over 12 mm near the top (w = 4 mm heaps, last snapshot)", "about 0.1 mm", 0.1,
                  [p[1][0] for p in profiles], "mm", "roughness", reason=why),
            Check("rms elevation over 12 mm near the foot", "about 0.3 mm", 0.3, [p[1][-1] for p in profiles], "mm",
                  "roughness", reason=why),
            Check("the same near the foot, heaps of two grain sizes (segregation experiment)", "about 0.3 mm", 0.3,
                  _column(heaps, "rough_foot_mm"), "mm", "roughness", reason=no_heap,
                  source="segregation"),
            Check("foot / top of the two-size heaps' rms", "about 3 (0.3 mm / 0.1 mm)", 3.0,
                  [r["rough_foot_mm"] / r["rough_top_mm"] for r in heaps
                   if _finite(r.get("rough_foot_mm")) and _finite(r.get("rough_top_mm")) and r["rough_top_mm"] > 0],
                  "", "roughness", reason=no_heap, source="segregation")]


def _linear_in_flux(rows, key: str) -> list[float]:
    """R^2 of a straight line through ``key`` against F at w = 4 mm, one per seed with three fluxes."""
    fits = []
    for seed in sorted({r["seed"] for r in rows}):
        pts = [(r["flux_cm3_s"], r[key]) for r in rows if r["seed"] == seed and math.isclose(r["gap_cm"], 0.4)
               and _finite(r.get(key))]
        if len({p[0] for p in pts}) >= 3:
            x, y = np.array(pts).T
            residual = y - np.polyval(np.polyfit(x, y, 1), x)
            fits.append(float(1.0 - residual.var() / y.var()) if y.var() > 0 else NAN)
    return fits


def _h8(ev, scene):
    from ca_river.experiments.hele_shaw_experiment import height_exponents

    rows, height_rows = _hs(ev), _hs_height(ev)
    why_height = ("the feeding-height experiment is not in a --fast report" if ev.get("hele-shaw-height") is None
                  else "no heap of the feeding-height experiment has the length at two heights")
    return [Check("R^2 of a straight line through x_ci(F) at w = 4 mm", "linear in F", None,
                  _linear_in_flux(rows, "x_ci_cm"), "", "linear",
                  reason="fewer than three fluxes with an x_ci at w = 4 mm"),
            Check("the same through x_on(F), where the smooth growth ends", "linear in F", None,
                  _linear_in_flux(rows, "x_on_cm"), "", "linear",
                  reason="fewer than three fluxes with an x_on at w = 4 mm (or a table written before session 14)"),
            Check("exponent b of x_ci ~ H^b at w = 4 mm (H = 1-4 cm, per flux, seeds pooled)", "as sqrt(H)", 0.5,
                  list(height_exponents(height_rows).values()), "", "height_exponent", reason=why_height,
                  source="hele-shaw-height"),
            Check("the same for x_on", "as sqrt(H)", 0.5, list(height_exponents(height_rows, "x_on_cm").values()), "",
                  "height_exponent", reason=why_height, source="hele-shaw-height")]


def _hs_height(ev) -> list[dict]:
    out = ev.get("hele-shaw-height")
    return [r for r in out.rows() if math.isclose(r["gap_cm"], 0.4)] if out else []


def _screw_left_out(row) -> str:
    """Why a pile with a river has no screw fit (from its own columns), or ``""`` where it has one."""
    from ca_river.observe.river import SCREW_MIN_POINTS

    if _finite(row.get("screw_slope_cm_rad")):
        return "" if _finite(row.get("screw_ratio")) else "no rise rate or angular velocity over the last turn"
    if not _finite(row.get("theta_c_deg")):
        return "no crest, so no sector"
    if not _finite(row.get("screw_points")):
        return "no screw fit in the table"
    return (f"{row.get('screw_points', 0):g} entries in theta_c = {row['theta_c_deg']:.0f} < theta < 360 deg "
            f"(a line needs {SCREW_MIN_POINTS})")


def _k6(ev, scene):
    rivers, why = _rivers(ev), _no_river(ev)
    if rivers and not any("screw_ratio" in r for r in rivers):
        return [Check("the crater's screw, d(delta h)/d(theta) = -h'/omega", "the screw law", None, [], "",
                      "screw_ratio", reason="the kinematics table has no screw columns (written before K6 was "
                                            "measured): re-run the experiment")]
    fitted = [r for r in rivers if _finite(r.get("screw_ratio"))]
    left = [f"F = {r['flux_cm3_s']:g}, seed {r['seed']:g}, {r['boundary']}: {_screw_left_out(r)}" for r in rivers
            if _screw_left_out(r)]
    left_text = f"; left out: {'; '.join(left)}" if left and fitted else ""
    if rivers and not fitted:
        why = "no pile with a river has a screw fit: " + "; ".join(left)
    r2 = _column(fitted, "screw_r2")
    quality = f", the fits' median R^2 {np.median(r2):.2f}" if r2 else ""
    return [Check("share of the crest's 5-deg entries above the centre over theta_c < theta < 360 deg",
                  "the crest slightly above the centre there", None, _column(rivers, "crest_share_above_centre"),
                  "", "crest_cover", reason=why),
            Check(f"the crest's azimuthal slope d(delta h)/d(theta) over theta_c < theta < 360 deg (least "
                  f"squares{quality}{left_text})", "negative: the crest falls behind the river", None,
                  _column(fitted, "screw_slope_cm_rad"), "cm/rad", "negative", reason=why),
            Check("that slope / (-h'/omega), h' the pile's top rising and omega the river turning over its last "
                  "turn", "1", 1.0, _column(fitted, "screw_ratio"), "", "screw_ratio", reason=why)]


MEASURES = {
    "K1": _k1,
    "K2": _k_column("far_slope_deg", "slope far from the river (median over the far sector)", "36.5 deg", 36.5,
                    "deg", "angle"),
    "K3": _k_column("river_slope_deg", "slope in the river's sector", "33 deg", 33.0, "deg", "angle"),
    "K4": _k_column("theta_c_deg", "theta_c, where the crater's crest begins behind the river", "150 deg", 150.0,
                    "deg", "theta_c"),
    "K5": _k_column("delta_r_cm", "the helicoid's jump at the foot while the river runs", "0.4 cm", 0.4, "cm",
                    "runout"),
    "K6": _k6, "K7": _k7, "K8": _k8,
    "K9": _k_column("omega_t_exponent", "log-log slope of omega against t", "-2/3", -2 / 3, "", "omega_t_exponent"),
    "K10": _k10, "P1": _p1, "P2": _p2, "P3": _p3, "P4": _p4, "P5": _p5, "P6": _p6, "P7": _p7, "P8": _p8,
    "P9": _p9, "H1": _h1, "H2": _h2, "H3": _h3, "H4": _h4, "H5": _h5, "H6": _h6, "H7": _h7, "H8": _h8,
}


def measure(target_id: str, evidence: dict, scene: dict) -> list[Check]:
    """The checks of one target from the experiments' outputs (``evidence``: experiment name to
    :class:`~ca_river.report.evidence.Outputs`) and the model's scene defaults."""
    return MEASURES[target_id](evidence, scene)
