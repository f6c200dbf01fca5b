"""The ``seepdem`` command line."""
from __future__ import annotations

import argparse
import sys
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
    args = ap.parse_args(argv)
    try:
        return args.func(args)
    except (ValueError, KeyError, TypeError) as exc:
        print(f"seepdem: error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("seepdem: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
