"""The ``ca-river`` command line.

Exit status: 0 done; 2 bad input (one sentence on stderr, nothing already written is
lost); 1 an internal error (a bug: please report the traceback).
"""

from __future__ import annotations

import argparse
import math
import os
import sys
from pathlib import Path

from ca_river import __version__
from ca_river.errors import SceneError


def _scene_list() -> str:
    """The built-in scenes, one line each (for ``run --help``)."""
    from ca_river import data

    try:
        return "\n".join(f"  {name:12s} {_description('scenes', name)}" for name in data.names("scenes"))
    except Exception:   # help must show even where the package data cannot be read
        return "  (see: ca-river scenes)"


#: Each experiment's one-line summary, running time, example and options (``experiment NAME --help``).
EXPERIMENT_HELP = {
    "stability": ("The stability table: the model, its ablations, every boundary and each numeric key at the "
                  "ends of its range (alone and in pairs), each run briefly or refused; a column per invariant "
                  "and the pile's flank and outflow checks per case (stability.csv).",
                  "Running time: about 20-40 minutes on 2 busy cores (98 cases, mostly kernel compilation; 2 minutes with the kernels cached); --fast "
                  "leaves out the 8192^2 lattice. A case is ok, refused (exit 2 in a run), failed (stopped by the "
                  "run-time speed-cap check, exit 3) or wrong; exits 1 if any case is wrong.",
                  "ca-river experiment stability --fast", ("fast", "threads")),
    "kinematics": ("The revolving river against the paper's laws: piles at several fluxes and seeds (and one "
                   "cylinder); direction, turns after onset, omega against r and t, the mass-balance ratio, "
                   "slopes, theta_c and the crest's screw against -h'/omega over the last turn (kinematics.csv and "
                   "figures).",
                   "Running time: the default set (3 fluxes x 2 seeds + 1 cylinder, 200 s each) took about 11 "
                   "minutes on 2 cores (docs/model.md); --fast: 2 fluxes, 1 seed, 120 s.",
                   "ca-river experiment kinematics --fluxes 0.5 --seeds 1 --duration 120",
                   ("fast", "workers", "fluxes_kinematics", "seeds", "duration_kinematics")),
    "hele-shaw": ("The Hele-Shaw cell: heaps at several fluxes F and gaps w; x_ci from the foot's stall share "
                  "(hele_shaw.csv, hele_shaw.png, spatio-temporal diagrams).",
                  "Running time: the default 3 gaps x 3 fluxes x 2 seeds of 300 s take about 15 minutes on 2 "
                  "cores (20-80 s a heap); --fast: 8 cm cells, 20 s, under a minute.",
                  "ca-river experiment hele-shaw --fluxes 0.125,0.25 --gaps 0.4 --seeds 1",
                  ("fast", "executor", "workers", "scheduler", "resume", "fluxes_hele_shaw", "gaps", "heights",
                   "seeds", "duration_hele_shaw", "phase_diagram")),
    "phase-diagram": ("The regime map: piles grown at several fluxes through the continuous and intermittent "
                      "regimes; r1, r2, r3 per flux (phase_diagram.csv, phase_diagram.png).",
                      "Running time: the full plan (F = 0.5, 1, 1.5, 2 cm^3/s x seeds 3, 4, each pile grown to "
                      "500 cm^3, r = 8.6 cm, on a 22 cm table) took 33 minutes on 2 cores in session 11 (its piles "
                      "5-13 minutes each on one core, docs/model.md); --fast: 3 cm piles of 4 s, about a minute.",
                      "ca-river experiment phase-diagram --fast",
                      ("fast", "executor", "workers")),
    "convergence": ("Error against run time: a pile and the river at several cell sizes and time steps; an "
                    "order per quantity, read only where its errors stand above the seed scatter (convergence.csv, orders.csv, "
                    "error_vs_runtime.png).",
                    "Running time: about 20 minutes on one core (finished runs in --out are reused); --fast: the pile only at three cell sizes, a few "
                    "minutes.",
                    "ca-river experiment convergence --fast",
                    ("fast", "threads")),
    "segregation": ("Two grain sizes on the Hele-Shaw heap (issue 18): one size and two (per coarse share); x_ci, "
                    "the coarse share against the distance from the side wall, the roughness ramp and "
                    "stratification before and after x_ci (segregation.csv, segregation.png).",
                    "Running time: six 150 s heaps (one size and two coarse shares, seeds 1 and 2) on a 12 cm "
                    "cell, one thread each, about 1.5-3 minutes a heap on a busy 2-core machine; --fast: one seed, "
                    "30 s heaps on a 6 cm cell. --pile: the open pile instead (the river scene on a 22 cm table, "
                    "1000 s per pile to r of about 8.7 cm, seed 3; 15-25 minutes a pile on one thread; r1, r2, r3, "
                    "the regime shares by radius and the coarse share against the distance from the apex, "
                    "segregation_pile.csv, segregation_pile.png); --pile --fast: 20 s piles on a 5 cm table.",
                    "ca-river experiment segregation --shares 0.15,0.3",
                    ("fast", "threads", "shares", "seeds", "duration_segregation", "pile")),
}

#: The options the experiments share (argparse flags and keywords), by name.
EXPERIMENT_OPTIONS = {
    "fast": (("--fast",), dict(action="store_true", help="the small, quick version")),
    "executor": (("--executor",), dict(choices=("local", "dask"), default="local",
                                       help="the sweep's executor (dask: pip install '.[cluster]')")),
    "workers": (("--workers",), dict(type=int, default=None, metavar="N",
                                     help="runs at once (default: one per core)")),
    "scheduler": (("--scheduler",), dict(default=None, metavar="ADDRESS", help="an existing dask scheduler")),
    "resume": (("--resume",), dict(action="store_true", help="continue an interrupted sweep")),
    "fluxes_kinematics": (("--fluxes",), dict(default=None, metavar="LIST",
                                              help="fluxes F in cm^3/s, comma-separated (default 0.25,0.5,1)")),
    "fluxes_hele_shaw": (("--fluxes",), dict(default=None, metavar="LIST",
                                             help="fluxes F in cm^3/s, comma-separated (default 0.125,0.25,0.5)")),
    "gaps": (("--gaps",), dict(default=None, metavar="LIST",
                               help="plate gaps w in cm, comma-separated (default 0.4,0.8,1.2)")),
    "heights": (("--heights",), dict(default=None, metavar="LIST",
                                     help="feeding heights H above the heap's top in cm (source.drop_height_cm), "
                                          "comma-separated (default: the scene's one height; target H8)")),
    "seeds": (("--seeds",), dict(default=None, metavar="LIST", help="seeds, comma-separated (default 1,2; segregation --pile: 3)")),
    "duration_kinematics": (("--duration",), dict(type=float, default=None, metavar="S",
                                                  help="simulated seconds per pile (default 200)")),
    "duration_hele_shaw": (("--duration",), dict(type=float, default=None, metavar="S",
                                                 help="simulated seconds per heap (default 300)")),
    "phase_diagram": (("--phase-diagram",), dict(type=Path, default=None, metavar="CSV",
                                                 help="a phase_diagram.csv whose r2 and r3 lines are overlaid")),
    "shares": (("--shares",), dict(default=None, metavar="LIST",
                                   help="coarse shares of the poured sand, comma-separated (default 0.15,0.3)")),
    "duration_segregation": (("--duration",), dict(type=float, default=None, metavar="S",
                                                   help="simulated seconds per heap (default 150) or pile "
                                                        "(default 1000)")),
    "pile": (("--pile",), dict(action="store_true", help="grow the open pile instead of the Hele-Shaw heap "
                                                          "(one with one size and one per coarse share)")),
    "threads": (("--threads",), dict(type=int, default=None, metavar="N",
                                     help="CPU threads of each run (default 1, so wall times compare)")),
}


def _add_experiment_parsers(sub, fmt) -> None:
    """``experiment`` and one subparser per experiment, with its own options (:data:`EXPERIMENT_HELP`)."""
    exp = sub.add_parser("experiment", help="run a named experiment (ca-river experiment NAME --help)",
                         formatter_class=fmt,
                         description="Run one of the experiments behind docs/model.md and write its tables and "
                                     "figures into --out. Each has its own options: ca-river experiment NAME --help.",
                         epilog="examples:\n  ca-river experiment stability --fast\n"
                                "  ca-river experiment kinematics --fluxes 0.5 --seeds 1 --duration 120")
    names = exp.add_subparsers(dest="name", metavar="NAME", required=True, help="which experiment")
    for name, (summary, timing, example, options) in EXPERIMENT_HELP.items():
        one = names.add_parser(name, help=summary, formatter_class=fmt, description=f"{summary}\n\n{timing}",
                               epilog=f"example:\n  {example}")
        one.add_argument("--out", type=Path, default=None, metavar="DIR", help=f"output folder (default: runs/{name})")
        for option in options:
            flags, kwargs = EXPERIMENT_OPTIONS[option]
            one.add_argument(*flags, **kwargs)


def _add_report_parser(sub, fmt) -> None:
    """``report``: every target of the paper against the model, with the experiments behind it."""
    rep = sub.add_parser("report", help="the model against every target of the paper (report.html, report.md)",
                         formatter_class=fmt,
                         description="Run (or reuse) the experiments the comparison needs and write DIR/report.html "
                                     "(self-contained) and DIR/report.md: one row per target of targets.md with the "
                                     "paper's value, the model's median with its spread over runs, a verdict from the "
                                     "tolerance table of ca_river/report/targets.py, the figure and the command.\n\n"
                                     "Running time: --fast about 5 minutes on 2 busy cores; the full report runs four "
                                     "experiments, about 1.5 hours on 2 cores, unless --reuse finds them.",
                         epilog="examples:\n  ca-river report --out runs/report --fast\n"
                                "  ca-river report --out docs/report --reuse docs   # from the committed experiments")
    rep.add_argument("--out", type=Path, required=True, metavar="DIR", help="the report's folder")
    rep.add_argument("--fast", action="store_true", help="small scenes, a few minutes; every row says it is a fast run")
    rep.add_argument("--workers", type=int, default=None, metavar="N", help="runs at once in each experiment")
    rep.add_argument("--executor", choices=("local", "dask"), default="local",
                     help="the sweeps' executor (dask: pip install '.[cluster]')")
    rep.add_argument("--resume", action="store_true", help="continue the unfinished experiments in DIR/experiments")
    rep.add_argument("--reuse", type=Path, default=None, metavar="FOLDER",
                     help="read experiment folders FOLDER/NAME first, read-only, where they hold the plan "
                          "(e.g. docs)")


def _parser() -> argparse.ArgumentParser:
    fmt = argparse.RawDescriptionHelpFormatter
    ap = argparse.ArgumentParser(prog="ca-river", formatter_class=fmt,
                                 description="Revolving-river sandpile simulator (Taichi cellular automaton).",
                                 epilog="examples:\n  ca-river run --gif            # the default scene, 60 s, with a GIF\n"
                                        "  ca-river run river --gif      # the revolving river of the README\n"
                                        "  ca-river COMMAND --help       # the options of one command")
    ap.add_argument("-V", "--version", action="version", version=f"ca-river {__version__}")
    sub = ap.add_subparsers(dest="command", metavar="COMMAND")

    run = sub.add_parser("run", help="run a scene (default: the built-in BCII scene)", formatter_class=fmt,
                         description="Run a scene and write its outputs (scene.toml, summary.json, "
                                     "timeseries.csv, snapshots/) into --out.",
                         epilog=f"built-in scenes:\n{_scene_list()}\n\nexamples:\n"
                                "  ca-river run river --gif\n"
                                "  ca-river run bci --out runs/cylinder --set source.flux_cm3_s=0.25 --set run.duration_s=120\n"
                                "  ca-river run --resume runs/cylinder      # continue an interrupted run")
    run.add_argument("scene", nargs="?", default=None,
                     help="a built-in scene name (listed below) or a TOML file (default: bcii)")
    run.add_argument("--out", type=Path, default=None, metavar="DIR",
                     help="output folder (default: runs/SCENE)")
    run.add_argument("--set", dest="sets", action="append", default=[], metavar="KEY=VALUE",
                     help="override a scene key, e.g. --set source.flux_cm3_s=0.25 (repeatable; keys: ca-river keys)")
    run.add_argument("--gif", action="store_true", help="render frames/*.png and pile.gif")
    run.add_argument("--threads", type=int, default=None, metavar="N",
                     help="CPU threads (default: all cores; more than the cores is clamped to them)")
    run.add_argument("--arch", choices=("cpu", "vulkan", "cuda", "auto"), default="cpu",
                     help="Taichi backend (default: cpu; auto: the first of cuda, vulkan, cpu that works)")
    run.add_argument("--force", action="store_true", help="overwrite a complete or unfinished run in --out")
    run.add_argument("--resume", type=Path, default=None, metavar="DIR",
                     help="continue the unfinished run in DIR from its newest checkpoint (no SCENE, --set or --out)")
    run.add_argument("--quiet", action="store_true", help="no progress lines on stderr")

    sweep = sub.add_parser("sweep", help="run the cartesian product of a sweep file's values, one run folder each",
                           formatter_class=fmt,
                           description="Run every point of a sweep file (a base scene, fixed overrides and lists "
                                       "of values) in its own folder OUT/runs/NNNN; OUT/results.csv gains a row "
                                       "per finished point.",
                           epilog="example:\n  ca-river sweep experiments/flux.toml --out runs/flux --workers 2")
    sweep.add_argument("file", type=Path, metavar="FILE",
                       help="a sweep file (TOML: scene = NAME, [set] fixed keys, [values] lists to sweep)")
    sweep.add_argument("--out", type=Path, required=True, metavar="DIR",
                       help="the sweep's folder: runs/NNNN per point and results.csv")
    sweep.add_argument("--executor", choices=("local", "dask"), default="local",
                       help="local processes (default) or dask.distributed (pip install '.[cluster]')")
    sweep.add_argument("--workers", type=int, default=None, metavar="N", help="points run at once (default: one per core)")
    sweep.add_argument("--scheduler", default=None, metavar="ADDRESS", help="an existing dask scheduler")
    sweep.add_argument("--resume", action="store_true", help="skip finished points, continue unfinished ones")
    sweep.add_argument("--force", action="store_true", help="start an existing sweep folder over")
    sweep.add_argument("--quiet", action="store_true", help="no progress lines on stderr")

    _add_experiment_parsers(sub, fmt)
    _add_report_parser(sub, fmt)

    sub.add_parser("scenes", help="list the built-in scenes", formatter_class=fmt,
                   epilog="example:\n  ca-river scenes")
    keys = sub.add_parser("keys", help="list every scene key with its default, unit and meaning", formatter_class=fmt,
                          epilog="examples:\n  ca-river keys | grep source.\n  ca-river keys --markdown")
    keys.add_argument("--markdown", action="store_true", help="as the Markdown table the README carries")
    sub.add_parser("presets", help="list the rule presets: the model's ablations (rules/)", formatter_class=fmt,
                   epilog="example:\n  ca-river presets; ca-river run --set rules.preset=no_memory")
    bench = sub.add_parser("bench", help="cell-updates per second against the numpy reference and the memory bandwidth",
                           formatter_class=fmt, epilog="example:\n  ca-river bench --sizes 256,1024 --json bench.json")
    bench.add_argument("--json", type=Path, default=None, metavar="FILE", help="also write the table as JSON rows")
    bench.add_argument("--arch", choices=("cpu", "vulkan", "cuda", "auto"), default="cpu",
                       help="Taichi backend to measure (default: cpu)")
    bench.add_argument("--threads", type=int, default=None, metavar="N",
                       help="CPU threads (default: all cores; more than the cores is clamped to them)")
    bench.add_argument("--sizes", default="256,1024,4096,8192", help="lattice sides, comma-separated")
    bench.add_argument("--parallel-sizes", default="128,256",
                       help="lattice sides of the parallel-efficiency rows (CPU; '' for none), comma-separated")
    render = sub.add_parser("render", help="redraw frames and pile.gif of a run from its snapshots", formatter_class=fmt,
                            epilog="example:\n  ca-river render runs/river")
    render.add_argument("run_dir", type=Path, metavar="RUN_DIR",
                        help="a run folder (it holds snapshots/snap_*.npz); frames/ and pile.gif are written there")
    return ap


def main(argv: list[str] | None = None) -> int:
    os.environ.setdefault("TI_SKIP_VERSION_CHECK", "ON")
    os.environ.setdefault("ENABLE_TAICHI_HEADER_PRINT", "False")   # Taichi's banner is noise here; summary.json has its version
    parser = _parser()
    args = parser.parse_args(argv)
    if args.command is None:            # a plain `ca-river`: the help, not an error
        parser.print_help()
        return 0
    try:
        status = _dispatch(args)
        sys.stdout.flush()
        return status
    except BrokenPipeError:
        # the reader went away (`ca-river keys | head`): stop quietly, as a filter does
        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, sys.stdout.fileno())
        return 0
    except SceneError as exc:
        print(f"ca-river: error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("ca-river: interrupted.", file=sys.stderr)
        return 130


def _dispatch(args) -> int:
    workers = getattr(args, "workers", None)   # sweep and the experiments that run several piles
    if workers is not None and workers < 1:
        raise SceneError(f"--workers must be at least 1, not {workers}.")
    if args.command == "experiment":
        status = EXPERIMENTS[args.name](args)
        if status == 0:   # what the folder holds was measured on this code's rules
            from ca_river.model.generation import write_record
            write_record(_experiment_out(args))
        return status
    return COMMANDS[args.command](args)


def _check_threads(args) -> None:
    """Refuse a thread count below 1; clamp one beyond the machine's cores to them, with a notice
    (Taichi starts every thread it is given: 100000 of them hang the start for minutes)."""
    if args.threads is None:
        return
    if args.threads < 1:
        raise SceneError(f"--threads must be at least 1, not {args.threads}.")
    cores = os.cpu_count() or 1
    if args.threads > cores:
        print(f"ca-river: notice: --threads {args.threads} is more than this machine's {cores} cores; "
              f"using {cores}.", file=sys.stderr)
        args.threads = cores


def _experiment_out(args) -> Path:
    return args.out or Path("runs") / args.name


# --------------------------------------------------------------------------- commands

def _scenes(args) -> int:
    from ca_river import data

    for name in data.names("scenes"):
        print(f"{name:16s} {_description('scenes', name)}")
    return 0


def _presets(args) -> int:
    from ca_river import data

    print(f"{'none':16s} The model itself: every rule key at its default (the default preset).")
    for name in data.names("rules"):
        print(f"{name:16s} {_description('rules', name)}")
    return 0


def _keys(args) -> int:
    from ca_river.model.scene import describe_keys

    if args.markdown:
        print("| key | default | unit | meaning |\n| --- | --- | --- | --- |")
    for name, default, unit, meaning in describe_keys():
        if args.markdown:
            print(f"| `{name}` | {default} | {unit} | {meaning} |")
        else:
            print(f"{name:28s} {default!s:>10} {unit:8s} {meaning}")
    return 0


def _sweep(args) -> int:
    from ca_river.running.sweep import load_sweep, run_sweep

    rows = run_sweep(load_sweep(args.file), args.out, executor=args.executor, workers=args.workers,
                     scheduler=args.scheduler, resume=args.resume, force=args.force, progress=not args.quiet)
    failed = [r for r in rows if r["status"] != "complete"]
    print(f"{args.out}: {len(rows) - len(failed)} of {len(rows)} points complete; results in {args.out / 'results.csv'}")
    return 1 if failed else 0


def _bench(args) -> int:
    from ca_river.experiments.bench import main_bench

    _check_threads(args)

    sizes = _bench_sizes(args.sizes, "--sizes")
    parallel = _bench_sizes(args.parallel_sizes, "--parallel-sizes") if args.parallel_sizes.strip() else ()
    return main_bench(args.json, args.arch, args.threads, sizes, parallel)


def _bench_sizes(text: str, option: str) -> tuple[int, ...]:
    try:
        sizes = tuple(int(x) for x in text.split(","))
    except ValueError:
        raise SceneError(f"{option} must be comma-separated whole numbers, not {text!r}.") from None
    if any(n < 16 or n > 16384 for n in sizes):
        raise SceneError(f"{option} must lie between 16 and 16384 cells a side.")
    return sizes


def _render(args) -> int:
    from ca_river.running.render import render_run

    print(render_run(args.run_dir))
    return 0


def _run(args) -> int:
    from ca_river.model.scene import load_scene
    from ca_river.running.invariants import InvariantViolation
    from ca_river.running.runner import RunInterrupted, resume_run, run_scene

    _check_threads(args)
    try:
        if args.resume is not None:
            if args.scene is not None or args.sets or args.out:
                given = ", ".join(x for x, on in ((f"the scene {args.scene!r}", args.scene is not None),
                                                  ("--set", bool(args.sets)), ("--out", args.out is not None)) if on)
                raise SceneError(f"--resume continues the run in {args.resume} with its own scene.toml: "
                                 f"it takes no scene, --set or --out (given: {given}).")
            out = args.resume
            summary = resume_run(out, arch=args.arch, threads=args.threads, gif=args.gif, progress=not args.quiet)
        else:
            scene, name = load_scene(args.scene or "bcii", args.sets)
            out = args.out or Path("runs") / name
            summary = run_scene(scene, out, arch=args.arch, threads=args.threads, gif=args.gif,
                                force=args.force, progress=not args.quiet)
    except RunInterrupted as stop:
        print(f"ca-river: interrupted; checkpoint written, continue with: ca-river run --resume {out}", file=sys.stderr)
        return stop.exit_status
    except InvariantViolation as bad:
        print(f"ca-river: run failed: {bad.message} (checkpoint and summary.json in {out})", file=sys.stderr)
        return bad.exit_status
    except OSError as exc:
        raise SceneError(f"writing to {out} failed: {exc.strerror or exc}; the last checkpoint is intact.") from None
    except RuntimeError as exc:
        if "Dispatch error" in str(exc) or "not_supported" in str(exc):
            raise SceneError(f"the {args.arch} device refused this lattice (too many cells for one dispatch); "
                             "use a smaller lattice or --arch cpu.") from None
        raise
    _print_run(out, summary)
    return 0


def _print_run(out: Path, summary: dict) -> None:
    """The run's warnings on stderr, then one line of what it did."""
    for warning in summary.get("errors", {}).get("warnings", []):
        print(f"ca-river: warning: {warning}", file=sys.stderr)
    mass = summary["mass"]
    print(f"{out}: {summary['steps']} steps, {summary['sim_time_s']:.1f} s simulated in {summary['wall_s']:.1f} s on {summary['arch']}; "
          f"radius {summary['final']['radius_cm']:.2f} cm; mass injected {mass['injected_cm3']:.3f} cm^3, "
          f"on lattice {mass['on_lattice_cm3']:.3f}, outflow {mass['outflow_cm3']:.3f}, residual {mass['residual_cm3']:g}")


# --------------------------------------------------------------------------- experiments

def _phase_diagram(args) -> int:
    from ca_river.experiments.phase_diagram import FAST, FULL, run_phase_diagram

    out = _experiment_out(args)
    rows = run_phase_diagram(out, FAST if args.fast else FULL, executor=args.executor, workers=args.workers)
    fmt = lambda v: "-" if not math.isfinite(v) else f"{v:.2f}"  # noqa: E731
    for r in rows:
        print(f"F={r['flux_cm3_s']:g} seed {r['seed']}: r1 {fmt(r['r1_cm'])}, r2 {fmt(r['r2_cm'])}, "
              f"r3 {fmt(r['r3_cm'])} cm")
    print((out / "top_views.txt").read_text().strip())
    print(f"{out / 'phase_diagram.csv'}, {out / 'phase_diagram.png'}")
    return 0


def _kinematics(args) -> int:
    from ca_river.experiments.kinematics import run_kinematics

    out = _experiment_out(args)
    fluxes = parse_list(args.fluxes, "--fluxes", float) if args.fluxes else \
        ((0.25, 0.5) if args.fast else (0.25, 0.5, 1.0))
    seeds = parse_list(args.seeds, "--seeds", int) if args.seeds else ((1,) if args.fast else (1, 2))
    duration = args.duration if args.duration is not None else (120.0 if args.fast else 200.0)
    if duration <= 0 or min(fluxes) <= 0:
        raise SceneError("--duration and every flux of --fluxes must be positive.")
    rows = run_kinematics(out, fluxes=fluxes, seeds=seeds, duration_s=duration, workers=args.workers)
    for r in rows:
        print(f"F={r['flux_cm3_s']:g} seed {r['seed']} {r['boundary']}: direction {r['direction']:+d}, "
              f"{r['turns_after_onset']:.1f} turns after the river settled at r = {r['onset_radius_cm']:.2f} cm, "
              f"omega ~ r^{r['omega_r_exponent']:.2f}, t^{r['omega_t_exponent']:.2f}, "
              f"law ratio {r['omega_law_ratio']:.2f} (with delta_r = run-out: {r['omega_law_ratio_runout']:.2f}), "
              f"river {r['river_slope_deg']:.1f} vs far {r['far_slope_deg']:.1f} deg")
    print(f"{out / 'kinematics.csv'}")
    return 0


def _convergence(args) -> int:
    from ca_river.experiments.convergence import plan, report, run_convergence
    from ca_river.running.runner import check_out_dir

    _check_threads(args)
    out = _experiment_out(args)
    check_out_dir(out, force=True)
    result = run_convergence(out, plan(fast=args.fast), threads=args.threads or 1)
    print(report(result))
    print(f"{out / 'convergence.csv'}")
    return 0


def _stability(args) -> int:
    from ca_river.experiments.stability import run_stability
    from ca_river.running.runner import check_out_dir

    out = _experiment_out(args)
    check_out_dir(out, force=True)
    _check_threads(args)
    rows = run_stability(out, include_slow=not args.fast, threads=args.threads or 1)
    bad = [r["case"] for r in rows if r["outcome"] not in ("ok", "refused", "failed")]   # failed: stopped with its sentence
    counts = {k: sum(r["outcome"] == k for r in rows) for k in ("ok", "refused", "failed")}
    print(f"{out / 'stability.csv'}: {len(rows)} cases, {counts['ok']} ok, {counts['refused']} refused, "
          f"{counts['failed']} failed with their sentence, {len(bad)} wrong" + (f": {', '.join(bad)}" if bad else ""))
    return 1 if bad else 0


def parse_list(text: str, name: str, kind=float) -> tuple:
    """A comma-separated list of numbers from the command line; one sentence when it is not."""
    try:
        values = tuple(kind(v) for v in text.split(",") if v.strip())
    except ValueError:
        raise SceneError(f"{name} must be comma-separated numbers, not {text!r}.") from None
    if not values:
        raise SceneError(f"{name} must list at least one value.")
    return values


def _hele_shaw(args) -> int:
    from ca_river.experiments.hele_shaw_experiment import run_hele_shaw

    out = _experiment_out(args)
    fast = args.fast
    fluxes = parse_list(args.fluxes, "--fluxes") if args.fluxes else ((0.25, 1.0) if fast else (0.125, 0.25, 0.5))
    gaps = parse_list(args.gaps, "--gaps") if args.gaps else ((0.4, 1.2) if fast else (0.4, 0.8, 1.2))
    seeds = parse_list(args.seeds, "--seeds", int) if args.seeds else ((1,) if fast else (1, 2))
    heights = parse_list(args.heights, "--heights") if args.heights else None
    duration = args.duration if args.duration is not None else (20.0 if fast else 300.0)
    if duration <= 0:
        raise SceneError(f"--duration must be positive, not {duration:g}.")
    rows = run_hele_shaw(out, fluxes=fluxes, gaps=gaps, seeds=seeds, heights=heights, duration_s=duration,
                         size_cm=8.0 if fast else 22.0, executor=args.executor, workers=args.workers,
                         scheduler=args.scheduler, resume=args.resume, phase_diagram=args.phase_diagram,
                         progress=not args.fast)
    for r in rows:
        x = f"x_ci = {r['x_ci_cm']:.2f} cm" if r["x_ci_cm"] != "" else "no transition"
        print(f"w = {r['gap_cm']:g} cm, F = {r['flux_cm3_s']:g} cm^3/s, H = {r['drop_height_cm']:g} cm, "
              f"seed {r['seed']}: {x}")
    if heights is not None and len(heights) > 1:
        from ca_river.experiments.hele_shaw_experiment import height_exponents

        for (gap, flux), b in height_exponents(rows).items():
            print(f"w = {gap:g} cm, F = {flux:g} cm^3/s: x_ci ~ H^{b:.2f} (target H8: H^0.5)")
    print(out / "hele_shaw.csv")
    return 0


def _report(args) -> int:
    from ca_river.report.build import build_report

    html_path, md_path = build_report(args.out, fast=args.fast, workers=args.workers, executor=args.executor,
                                      resume=args.resume, reuse=args.reuse)
    print(f"{html_path}\n{md_path}")


def _segregation(args) -> int:
    from ca_river.experiments.segregation import run_segregation

    _check_threads(args)
    shares = parse_list(args.shares, "--shares") if args.shares else (0.15, 0.3)
    if any(not 0.0 < s <= 1.0 for s in shares):
        raise SceneError(f"--shares must lie in (0, 1], not {args.shares}.")
    if args.pile:
        return _segregation_pile(args, shares)
    duration = args.duration if args.duration is not None else (30.0 if args.fast else 150.0)
    if duration <= 0:
        raise SceneError(f"--duration must be positive, not {duration:g}.")
    out = _experiment_out(args)
    seeds = parse_list(args.seeds, "--seeds", int) if args.seeds else ((1,) if args.fast else (1, 2))
    rows = run_segregation(out, shares=shares, duration_s=duration, size_cm=6.0 if args.fast else 12.0,
                           seeds=seeds, threads=args.threads or 1, progress=not args.fast)
    for r in rows:
        x_ci = r.get("x_ci_cm")
        x = f"x_ci = {x_ci:.2f} cm" if x_ci is not None and math.isfinite(x_ci) else "no transition"
        print(f"{r['case']}, seed {r['seed']}: {x}")
    print(out / "segregation.csv")
    return 0


def _segregation_pile(args, shares) -> int:
    """``experiment segregation --pile``: the open pile with one size and two, per coarse share."""
    from ca_river.experiments.segregation_pile import run_segregation_pile

    duration = args.duration if args.duration is not None else (20.0 if args.fast else 1000.0)
    if duration <= 0:
        raise SceneError(f"--duration must be positive, not {duration:g}.")
    out = _experiment_out(args)
    seeds = parse_list(args.seeds, "--seeds", int) if args.seeds else (3,)
    rows = run_segregation_pile(out, shares=shares, duration_s=duration, size_cm=5.0 if args.fast else 22.0,
                                snapshot_every_s=1.0 if args.fast else 5.0, seeds=seeds,
                                threads=args.threads or 1, progress=not args.fast)
    for r in rows:
        radii = ", ".join(f"{k} = {r[k + '_cm']:.2f} cm" if math.isfinite(r[k + "_cm"]) else f"no {k}"
                          for k in ("r1", "r2", "r3"))
        print(f"{r['case']}, seed {r['seed']}: r = {r['final_radius_cm']:.2f} cm, {radii}")
    print(out / "segregation_pile.csv")
    return 0


def _description(kind: str, name: str) -> str:
    from ca_river import data
    from ca_river.model.scene import read_toml

    try:
        return str(read_toml(data.find(kind, name)).get("description", ""))
    except SceneError:
        return "(unreadable)"



#: The handler of each command, and of each experiment (``ca-river experiment NAME``).
COMMANDS = {"run": _run, "sweep": _sweep, "scenes": _scenes, "presets": _presets, "keys": _keys,
            "bench": _bench, "render": _render, "report": _report}
EXPERIMENTS = {"stability": _stability, "kinematics": _kinematics, "hele-shaw": _hele_shaw,
               "phase-diagram": _phase_diagram, "convergence": _convergence, "segregation": _segregation}


if __name__ == "__main__":
    sys.exit(main())
