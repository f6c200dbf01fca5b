"""The ``seepdem`` command line.

Exit codes: 0 done; 1 a run-time error, or a validation case outside its tolerance; 2 bad
input (case file, arguments), with one line naming the key; 3 the run diverged (output so far and a checkpoint of the last sane state
kept); 130 interrupted by Ctrl-C / SIGTERM (checkpoint written: ``seepdem run --resume DIR``).
"""
from __future__ import annotations

import argparse
import sys
import warnings
from pathlib import Path

from . import __version__, _core
from .model import default_threads


def _info(_args) -> int:
    print(f"seepdem {__version__}")
    print(f"  OpenMP: {'yes' if _core.has_openmp else 'no'}")
    print(f"  threads: {default_threads()} (SEEPDEM_NUM_THREADS or OMP_NUM_THREADS to change)")
    print(f"  processors: {_core.num_procs()}")
    print("  GPU backend: not available (CPU only)")
    return 0


def _demo(args) -> int:
    from .demo import run_demo

    print(f"seepdem {__version__} demo: a 3-group broken-rock specimen settling under gravity")
    s = run_demo(Path(args.out), n=args.balls, steps=args.steps, threads=args.threads, quiet=args.quiet)
    print()
    print(f"{'balls':28s} {s['balls']}  ({', '.join(f'{k} {v}' for k, v in s['balls_per_group'].items())})")
    print(f"{'steps x dt':28s} {s['steps']} x 1e-6 s = {s['simulated_time_s']:.3f} s")
    print(f"{'bed height / porosity':28s} {s['bed_height_m'] * 1000:.1f} mm / {s['bed_porosity']:.3f}")
    print(f"{'contacts per ball':28s} {s['contacts_per_ball']:.2f}")
    print(f"{'walls vertical force / weight':28s} {s['wall_force_over_weight']:.4f} "
          f"(bottom wall {s['bottom_force_over_weight']:.4f})")
    print(f"{'speed':28s} {s['particle_steps_per_s']:.3e} particle-steps/s on {s['threads']} thread(s)")
    print(f"results in {args.out}/ (demo_timeseries.csv, demo_summary.json)")
    return 0


def _load(args):
    from .io.case import load_case

    case, warnings = load_case(args.case, overrides=args.set or ())
    return case, warnings


def _check(args) -> int:
    from .io.case import check_case, format_check

    case, warnings = _load(args)
    s = check_case(case, threads=args.threads)
    for w in warnings + s["warnings"]:
        print(f"seepdem: warning: {w}", file=sys.stderr)
    print(format_check(s))
    return 0


def _run(args) -> int:
    from .io.case import run_case
    from .io.runner import Diverged, Interrupted, resume_run

    try:
        if args.resume is not None:
            if args.case is not None or args.set:
                print("seepdem: error: --resume DIR continues the run saved in DIR: give no case file and no "
                      "--set", file=sys.stderr)
                return 2
            out = Path(args.resume)
            s = resume_run(out, threads=args.threads, quiet=args.quiet)
        else:
            if args.case is None:
                print("seepdem: error: run: give a case file (or --resume DIR)", file=sys.stderr)
                return 2
            case, warnings = _load(args)
            for w in warnings:
                print(f"seepdem: warning: {w}", file=sys.stderr)
            out = Path(args.out) if args.out else Path(case["case"]["name"])
            if not args.quiet:
                print(f"seepdem {__version__}: running case {case['case']['name']!r} into {out}/")
            s = run_case(case, out, threads=args.threads, quiet=args.quiet)
    except Interrupted as exc:
        print(f"seepdem: {exc}", file=sys.stderr)
        return 130
    except Diverged as exc:
        print(f"seepdem: error: the run diverged: {exc}", file=sys.stderr)
        return 3
    if "validation" in s:
        res = s["validation"]
        print(res.line())
        if not args.quiet:
            print(f"results in {s['out_dir']}/: {', '.join(res.files)}")
        return 0 if res.passed else 1
    if not args.quiet:
        conv = "" if s["converged"] is None else (", equilibrium reached" if s["converged"]
                                                   else ", equilibrium NOT reached")
        print(f"done: {s['steps']} steps, {s['time']:.4g} s simulated in {s['wall_seconds']:.3g} s{conv}")
        if s.get("table"):
            print(s["table"])
        print(f"time series: {s['timeseries']} (+ .json sidecar)")
        if s["vtk"]:
            print(f"VTK frames for ParaView: {', '.join(s['vtk'])}")
        if s["plots"]:
            print(f"plots: {', '.join(s['plots'])}")
    return 0


def _sweep(args) -> int:
    from .io.runner import Interrupted
    from .sweep import parse_param, run_sweep

    if args.resume and args.fresh:
        print("seepdem: error: sweep: --resume and --fresh exclude each other (resume is the default)",
              file=sys.stderr)
        return 2
    params: dict[str, list[str]] = {}
    for text in args.param:
        key, values = parse_param(text)
        if key in params:
            print(f"seepdem: error: --param {key}: given twice; list all its values in one --param "
                  f"{key}=V1,V2,...", file=sys.stderr)
            return 2
        params[key] = values
    if args.out:
        out = Path(args.out)
    else:
        from .io.case import load_case
        out = Path(f"{load_case(args.case, overrides=args.set or ())[0]['case']['name']}-sweep")
    try:
        s = run_sweep(args.case, params, out, scheduler=args.scheduler, workers=args.workers,
                      threads_per_run=args.threads_per_run, resume=not args.fresh, quiet=args.quiet,
                      overrides=args.set or (), plots=not args.no_plots)
    except Interrupted:
        return 130
    if not args.quiet:
        print(f"summary: {s['summary_csv']}; record: {s['sweep_json']}")
        if s["plots"]:
            print(f"plots: {', '.join(s['plots'])}")
    return 1 if s["counts"]["failed"] or s["counts"]["pending"] else 0


def _show_warning(message, category, filename, lineno, file=None, line=None) -> None:
    print(f"seepdem: warning: {' '.join(str(message).split())} ({category.__name__})", file=sys.stderr)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="seepdem", description="CFD-DEM of seepage-driven particle migration")
    ap.add_argument("--version", action="version", version=f"seepdem {__version__}")
    sub = ap.add_subparsers(dest="command", required=True)
    sub.add_parser("info", help="version, build options, threads").set_defaults(func=_info)
    d = sub.add_parser("demo", help="settle a small broken-rock specimen and report")
    d.add_argument("--out", default="seepdem-demo", help="output folder (default: seepdem-demo)")
    d.add_argument("--balls", type=int, default=3000, help="number of balls (default 3000)")
    d.add_argument("--steps", type=int, default=300000, help="steps of 1e-6 s (default 300000)")
    d.add_argument("--threads", type=int, default=None)
    d.add_argument("--quiet", action="store_true")
    d.set_defaults(func=_demo)
    for name, func, text in (("check", _check, "validate a case file and print a summary"),
                             ("run", _run, "run a case file")):
        c = sub.add_parser(name, help=text)
        c.add_argument("case", nargs="?" if name == "run" else None, help="the case file (TOML)")
        c.add_argument("--set", action="append", metavar="KEY=VALUE",
                       help="override a key before validation, e.g. run.steps=1000 (repeatable)")
        c.add_argument("--threads", type=int, default=None, help="OpenMP threads")
        if name == "run":
            c.add_argument("--out", default=None, help="output folder (default: the case name)")
            c.add_argument("--quiet", action="store_true", help="no progress line or messages (for scripts)")
            c.add_argument("--resume", metavar="DIR", default=None,
                           help="continue the interrupted run whose output folder (and checkpoint) is DIR")
        c.set_defaults(func=func)
    sw = sub.add_parser("sweep", help="run a case for every combination of parameter values (Dask)",
                        description="Run CASE for the cartesian product of the --param values, in parallel on "
                                    "Dask; see docs/sweeps.md. Exit code 1 if any run failed.")
    sw.add_argument("case", help="the case file (TOML)")
    sw.add_argument("--param", action="append", required=True, metavar="KEY=V1,V2,...",
                    help="a swept key and its values, addressed as --set does, e.g. servos.0.stress=1e6,2e6,3e6 "
                         "(repeatable: the runs are every combination)")
    sw.add_argument("--set", action="append", metavar="KEY=VALUE",
                    help="override a key in every run, e.g. run.max_steps=5000 (repeatable)")
    sw.add_argument("--out", default=None, help="sweep folder (default: <case name>-sweep)")
    sw.add_argument("--scheduler", default=None, metavar="ADDRESS",
                    help="an existing Dask scheduler (tcp://host:8786 or a scheduler file .json), or "
                         "'synchronous' (in-process); default: a local cluster")
    sw.add_argument("--workers", type=int, default=None,
                    help="local cluster processes (default: cores // threads-per-run); 0: in-process")
    sw.add_argument("--threads-per-run", type=int, default=1, metavar="T", help="OpenMP threads of each run")
    sw.add_argument("--resume", action="store_true",
                    help="skip complete runs, resume checkpointed ones (the default; stated for scripts)")
    sw.add_argument("--fresh", action="store_true", help="run every combination from scratch")
    sw.add_argument("--no-plots", action="store_true", help="no comparison plots (plots/ of the sweep folder)")
    sw.add_argument("--quiet", action="store_true", help="no progress lines (failed runs are still reported)")
    sw.set_defaults(func=_sweep)
    args = ap.parse_args(argv)
    if getattr(args, "threads", None) is not None and args.threads < 1:
        print(f"seepdem: error: --threads = {args.threads}: must be a whole number >= 1", file=sys.stderr)
        return 2
    from .io.case import CaseError
    try:
        with warnings.catch_warnings():
            warnings.showwarning = _show_warning          # one line per warning, like the case warnings
            return args.func(args)
    except CaseError as exc:
        where = f"{args.case}: " if getattr(args, "case", None) and not str(exc).startswith(str(args.case)) else ""
        print(f"seepdem: error: {where}{exc}", file=sys.stderr)
        return 2
    except (ValueError, KeyError, TypeError, FileNotFoundError) as exc:
        msg = " ".join(str(exc).split())
        print(f"seepdem: error: {msg}", file=sys.stderr)
        return 2
    except RuntimeError as exc:
        print(f"seepdem: error: {' '.join(str(exc).split())}", file=sys.stderr)
        return 1
    except KeyboardInterrupt:
        print("seepdem: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
