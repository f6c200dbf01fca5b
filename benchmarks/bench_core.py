#!/usr/bin/env python3
"""Throughput of the seepdem DEM core on the shared benchmark specimens.

Same inputs as the LIGGGHTS decks (shared/bench/README.md): linear spring kn = 1e6 N/m,
ks = 0.5e6 N/m, friction 0.5 (ball-ball and ball-wall), normal damping ratio 0.2155
(restitution 0.5), no shear dashpot, density 2600 kg/m^3, gravity 9.81 m/s^2 along -z,
dt = 1e-6 s, six box walls, skin 0.5 mm (`--skin auto`: seepdem's automatic skin instead,
see Model.skin).  For each specimen: nwarm untimed steps, then
`nsteps` timed steps (twice: windows A and B, as the LIGGGHTS decks), printing
particle-steps per second, ball-ball contacts per particle, engine bytes per particle and the
share of the threads' time spent waiting at the barrier after the force pass's blocks (wait%:
the imbalance of the threads' parts; 0 with one thread), and that wait by thread (the share of
each thread's time: one thread that always waits points at a partition, or a core, slower for
the other).

    python benchmarks/bench_core.py                      # all three, all cores
    python benchmarks/bench_core.py goaf_settled --threads 1 --json out.json
    python benchmarks/bench_core.py --skin auto
"""
from __future__ import annotations

import argparse
import json
import resource
import statistics
import sys
import time
from pathlib import Path

import numpy as np

import seepdem

DEFAULT_BENCH_DIR = Path(__file__).resolve().parents[1].parent / "shared" / "bench"
SPECIMENS = ["goaf_settled", "mono_settled", "goaf"]


def load(bench_dir: Path, name: str):
    meta = json.loads((bench_dir / f"{name}.json").read_text())
    data = np.loadtxt(bench_dir / meta["file"])
    return meta, data[:, :3].copy(), data[:, 3].copy()


def contact_model(kind: str) -> seepdem.ContactModel:
    """The benchmark contact: LIGGGHTS's linear spring, optionally with PFC rolling resistance
    (rrlinear) or with a parallel bond slot (pbond: every contact bonded; strong bonds so that
    the physics stays that of the bed)."""
    base = dict(normal=seepdem.Linear(kn=1e6, ks=0.5e6), damping=seepdem.Viscous(0.2155, 0.0),
                tangential=seepdem.LinearSpring(0.5))
    if kind == "rrlinear":
        base["rolling"] = seepdem.RRLinear(0.3)
    elif kind == "pbond":
        base["bond"] = seepdem.ParallelBond(kn=1e9, ks=5e8, tensile_strength=1e12, cohesion=1e12, radius_multiplier=0.5)
    elif kind != "linear":
        raise ValueError(f"--model {kind!r}: one of linear, rrlinear, pbond")
    return seepdem.ContactModel(**base)


DECK_SKIN = 0.5e-3   # the LIGGGHTS decks' neighbour skin


def skin_arg(text: str) -> float | str:
    """--skin: a length [m] or 'auto'."""
    if text == "auto":
        return text
    try:
        v = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"--skin {text!r}: a length in metres > 0 or 'auto'") from None
    if not v > 0:
        raise argparse.ArgumentTypeError(f"--skin {text!r}: a length in metres > 0 or 'auto'")
    return v


def build(meta, pos, rad, threads: int, sort_interval: int | None = None, kind: str = "linear",
          skin: float | str = DECK_SKIN) -> seepdem.Model:
    m = seepdem.Model(threads=threads, skin=skin)
    if sort_interval is not None:
        m.sort_interval = sort_interval
    m.add_balls(pos, rad, density=2600.0)
    m.add_box_walls(meta["box_lo"], meta["box_hi"])
    m.set_contact(contact_model(kind))
    if kind == "pbond":
        m.bond(gap=0.0)
    m.gravity = (0.0, 0.0, -9.81)
    m.dt = 1e-6
    # the LIGGGHTS decks' time step; with the rolling or bond springs PFC's (conservative)
    # estimate falls just below it, while the run is stable
    m.allow_large_timestep = kind != "linear"
    return m


def run(bench_dir: Path, name: str, threads: int, nwarm: int, nsteps: int, repeat: int, kind: str = "linear",
        skin: float | str = DECK_SKIN) -> dict:
    meta, pos, rad = load(bench_dir, name)
    runs = []
    for _ in range(repeat):
        m = build(meta, pos, rad, threads, kind=kind, skin=skin)
        m.cycle(nwarm)
        for window in "AB":
            s0 = m.stats()
            t0 = time.perf_counter()
            m.cycle(nsteps)
            wall = time.perf_counter() - t0
            s1 = m.stats()
            c = m.contacts()
            bb = int(np.sum(c["i2"] >= 0))
            runs.append({
                "window": window, "seconds": wall, "pps": len(rad) * nsteps / wall,
                "contacts_per_particle": 2.0 * bb / len(rad),
                "pairs_per_particle": s1["pairs"] / len(rad),
                "builds": s1["builds"] - s0["builds"], "skin": m.skin,
                "build_s": s1["build"] - s0["build"], "force_s": s1["force"] - s0["force"],
                "integrate_s": s1["integrate"] - s0["integrate"],
                # the ball-wall candidates, a part of the force pass: the threads' time on them,
                # over the threads (their mean, so a share of the pass's wall-clock time)
                "walls_s": (s1.get("force_walls", 0.0) - s0.get("force_walls", 0.0)) / threads,
                # the threads' time at the barrier after their blocks, summed over the threads
                # (0 with one thread): the imbalance of the force pass
                "wait_s": s1["force_wait"] - s0["force_wait"],
                # the same by thread: one thread that always waits points at a partition (or a
                # core) slower for the other
                "wait_thread_s": [b - a for a, b in zip(s0["force_wait_thread"] or [0.0] * threads,
                                                        s1["force_wait_thread"])],
                "bytes_per_particle": m.memory_bytes() / len(rad),
            })
    pps = statistics.median(r["pps"] for r in runs)
    return {"specimen": name, "atoms": len(rad), "threads": threads, "nsteps": nsteps, "model": kind, "skin": skin,
            "particle_steps_per_s": pps, "runs": runs,
            "contacts_per_particle": statistics.median(r["contacts_per_particle"] for r in runs),
            "bytes_per_particle": max(r["bytes_per_particle"] for r in runs)}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("specimens", nargs="*", default=SPECIMENS)
    ap.add_argument("--bench-dir", type=Path, default=DEFAULT_BENCH_DIR)
    ap.add_argument("--threads", type=int, default=seepdem.default_threads())
    ap.add_argument("--nwarm", type=int, default=500)
    ap.add_argument("--nsteps", type=int, default=3000)
    ap.add_argument("--repeat", type=int, default=1)
    ap.add_argument("--model", default="linear", help="linear (default), rrlinear or pbond")
    ap.add_argument("--skin", type=skin_arg, default=DECK_SKIN,
                    help="neighbour skin [m] (default 5e-4, the decks') or 'auto'")
    ap.add_argument("--json", type=Path)
    a = ap.parse_args(argv)
    results = {}
    print(f"seepdem {seepdem.__version__}, {a.threads} thread(s), OpenMP {seepdem._core.has_openmp}, model {a.model}, "
          f"skin {a.skin}")
    print(f"{'specimen':14s} {'atoms':>7s} {'p-steps/s':>10s} {'contacts/p':>10s} {'pairs/p':>8s} "
          f"{'builds':>6s} {'skin':>8s} {'build%':>6s} {'force%':>6s} {'walls%':>6s} {'integ%':>6s} {'wait%':>6s} {'bytes/p':>8s} "
          f"{'wait% by thread':s}")
    for name in a.specimens:
        r = run(a.bench_dir, name, a.threads, a.nwarm, a.nsteps, a.repeat, a.model, a.skin)
        results[name] = r
        for w in r["runs"]:
            tot = w["seconds"]
            print(f"{name + ' ' + w['window']:14s} {r['atoms']:7d} {w['pps']:10.3e} "
                  f"{w['contacts_per_particle']:10.2f} {w['pairs_per_particle']:8.2f} {w['builds']:6d} {w['skin']:8.2e} "
                  f"{100 * w['build_s'] / tot:6.1f} {100 * w['force_s'] / tot:6.1f} {100 * w['walls_s'] / tot:6.1f} "
                  f"{100 * w['integrate_s'] / tot:6.1f} {100 * w['wait_s'] / (a.threads * tot):6.1f} "
                  f"{w['bytes_per_particle']:8.1f} "
                  f"{'/'.join(f'{100 * q / tot:.1f}' for q in w['wait_thread_s']) or '-'}")
        print(f"{name + ' median':14s} {r['atoms']:7d} {r['particle_steps_per_s']:10.3e}")
    print(f"peak RSS of this process: {resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024:.1f} MiB")
    if a.json:
        a.json.write_text(json.dumps(results, indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())
