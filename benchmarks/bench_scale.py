#!/usr/bin/env python3
"""Memory and cost per particle-step of a dense, gob-graded bed at two sizes (20k and 2M).

The bed: radii 1 .. 10 mm (ratio 10) from a gob-like grading curve (diameters 2, 3, 5, 8, 12,
20 mm passing 0, 10, 25, 45, 65, 100 % by mass; uniform by number inside every sieve
interval), porosity 0.40, density 2600 kg/m^3.

How it is built (quickly, without settling hours under gravity):

1. one tile of about 20,000 balls is generated once by ``seepdem.generate`` (PFC radius
   expansion in a 0.124 m cube, relaxed with frictionless springs until the largest overlap
   is below 2 % of a radius: about 20 s; that leaves the balls just apart), then settled in
   its box with the run's contact model at dt = 2e-6 s under 50 g: 8000 steps with local
   damping 0.3, then 3000 with 0.7 (about a minute); cached in ``--cache`` (npz).  The
   cache keeps positions, not shear springs: a run starts without them, and in its first
   hundred steps the bed gives a little (3.6 contacts a ball at the start, 2.2 after 100
   steps, in the tile and in the tiled beds alike), which the ``--nwarm`` steps absorb.  The runs keep
   the 50 g: the stress of a bed about 6 m deep.  (Under 1 g the linear springs of the
   benchmark, kn = 1e6 N/m, carry the weight of a 1 mm ball at an overlap of 1e-10 m, and
   a settled bed keeps only about 0.2 contacts per ball: not representative of a dense bed.)
2. a bed of N balls is t = round(N / tile) copies of the tile side by side in one layer of
   nx x ny tiles (nx ny = t, as square as t allows), with six box walls around it.  Every
   other column of copies is mirrored in x and every other row in y, so that two copies that
   meet are mirror images across their common face: a ball that pressed into the tile's
   wall there by delta now overlaps its own image by 2 delta, and the walls are twice as
   stiff as the ball-ball springs (``set_contacts``), so the normal forces across the faces
   start as the walls held them, and every column of the bed carries the load of the tile.  The 20k bed is one tile:
   both beds have the same grading, porosity and local structure, and the ratio of their
   costs shows what the size alone does (memory traffic, caches, sorting).

The run is the benchmark contact of bench_core.py (linear spring kn = 1e6, ks = 0.5e6 N/m,
friction 0.5, normal damping ratio 0.2155), gravity, dt = 1e-6 s, the Model's default skin
(automatic, starting from half the smallest radius), ``--nwarm`` untimed steps (the first neighbour build, the first
spatial sort and the first touches), then ``--nsteps`` timed steps.

Every bed runs in a subprocess of its own, so that the peak resident set size (VmHWM from
/proc/self/status, read after the timed steps and before the contact list is made for the
contact count) belongs to that bed alone.  It includes the interpreter (with numpy and seepdem
about 32 MiB before the bed: the summary also gives the peak above that), the input arrays and
the transients of the neighbour builds and of one spatial sort (made after the timed steps: a
run sorts every 20 builds, past the timed window).  Beds of several sizes are run interleaved
(``--repeat`` rounds of all sizes), so that a loaded machine slows them alike.  Printed per
run: particle-steps per second, ball-ball contacts and neighbour pairs per particle, engine
bytes per particle by part (``Model.memory_bytes`` / the engine's ``memory``), VmHWM / N,
the MiB the process held in transparent huge pages after the timed steps (the engine's arrays
of 4 MB or more ask for them, cpp/seepdem/memory.hpp: ``SEEPDEM_HUGE_PAGES=0`` in the
environment runs without); and the cost ratio (time per particle-step, medians over all runs) of the largest bed to the
smallest, with the time of a particle-step by part (neighbour builds, the force pass with its
walls and barrier waits, the law of motion, the rest) and each part's ratio.  A small bed's
timed window is a fraction of a second, so in every round a bed runs in as many fresh
processes as its windows need to add up to ``--min-particle-steps`` (2e7: four runs of the 20k
bed, one of the 2M bed).  With ``--scaling`` every run is followed by the same
bed with one thread, and the 1 -> ``--threads`` speed-up of each size (medians) is printed.

    python benchmarks/bench_scale.py                        # 20k and 2M, 2 rounds
    python benchmarks/bench_scale.py --n 20000 --repeat 1 --json out.json
    python benchmarks/bench_scale.py --repeat 1 --scaling   # and each size with 1 thread
"""
from __future__ import annotations

import argparse
import json
import math
import os
import statistics
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

import seepdem

SIZES = [2e-3, 3e-3, 5e-3, 8e-3, 12e-3, 20e-3]      # sieve apertures = diameters [m]
PASSING = [0, 10, 25, 45, 65, 100]                  # percent passing by mass
POROSITY = 0.40
TILE_SIDE = 0.124                                   # [m]: about 20,400 balls per tile
DENSITY = 2600.0
GRAVITY = 50 * 9.81                                 # [m/s^2]


def make_tile(cache: Path, threads: int) -> tuple[np.ndarray, np.ndarray, dict]:
    """The generated tile (positions, radii, facts), from the cache if it is there."""
    if cache.exists():
        d = np.load(cache)
        return d["pos"], d["r"], json.loads(str(d["info"]))
    from seepdem import generate as G
    groups = G.grading_curve(SIZES, PASSING)
    t0 = time.perf_counter()
    sp = G.generate(G.Box((0.0, 0.0, 0.0), (TILE_SIDE,) * 3), groups, POROSITY, seed=1, method="expansion",
                    relax_steps=4000, max_overlap=0.02, threads=threads)
    gen_s = time.perf_counter() - t0
    m = seepdem.Model(threads=threads)
    m.add_balls(sp.positions, sp.radii, density=DENSITY, group="bed")
    m.add_box_walls((0.0, 0.0, 0.0), (TILE_SIDE,) * 3)
    set_contacts(m)
    m.dt = 2e-6
    m.allow_large_timestep = True   # within the critical time step of the 1 mm balls (3.3e-6 s)
    m.local_damping = 0.3
    m.gravity = (0.0, 0.0, -GRAVITY)
    m.cycle(8000)
    m.local_damping = 0.7
    m.cycle(3000)
    order = m.index_of(np.arange(len(sp)))
    pos = np.array(m.balls.position[order])
    rad = np.array(m.balls.radius[order])
    top = float(np.max(pos[:, 2] + rad))
    info = {"generate_s": gen_s, "compact_s": time.perf_counter() - t0 - gen_s, "balls": len(sp),
            "generated_porosity": sp.report.porosity, "relax_steps": sp.report.relax_steps,
            "max_overlap_ratio": sp.report.max_overlap_ratio, "side": TILE_SIDE, "height": top,
            "porosity_below_top": 1.0 - float(np.sum(4 / 3 * np.pi * rad**3)) / (TILE_SIDE**2 * top)}
    cache.parent.mkdir(parents=True, exist_ok=True)
    np.savez(cache, pos=pos, r=rad, info=json.dumps(info))
    return pos, rad, info


def contact_model(kn: float = 1e6, friction: float = 0.5) -> seepdem.ContactModel:
    """bench_core.py's linear model (kn = 1e6 N/m, ks = kn / 2, friction 0.5)."""
    return seepdem.ContactModel(normal=seepdem.Linear(kn=kn, ks=0.5 * kn), damping=seepdem.Viscous(0.2155, 0.0),
                                tangential=seepdem.LinearSpring(friction))


def set_contacts(m, friction: float = 0.5) -> None:
    """bench_core.py's model between balls; twice as stiff against the walls, so that a ball
    pressed into a tile's side wall by delta pushes with the force that a ball and its mirror
    image, overlapping by 2 delta, push each other with in the tiled bed: the faces where
    copies meet start in the balance the walls held."""
    m.set_contact(contact_model(friction=friction))
    m.set_contact(contact_model(2e6, friction), between=("bed", "wall"))


def tiling(t: int) -> tuple[int, int, int]:
    """t = nx * ny (one layer), nx >= ny as close as possible."""
    ny = max(d for d in range(1, int(np.sqrt(t)) + 1) if t % d == 0)
    return t // ny, ny, 1


def bed(n_target: int, tile_pos: np.ndarray, tile_r: np.ndarray):
    """Positions and radii of round(n_target / tile) copies of the tile, mirrored in x in
    every other column and in y in every other row: each copy is the mirror image of its
    neighbour across the face they share."""
    t = max(1, round(n_target / len(tile_r)))
    nx, ny, nz = tiling(t)
    m = len(tile_r)
    pos = np.empty((t * m, 3))
    rad = np.empty(t * m)
    k = 0
    for ix in range(nx):
        for iy in range(ny):
            for iz in range(nz):
                p = pos[k * m:(k + 1) * m]
                p[:] = tile_pos
                for a, flip in ((0, ix % 2), (1, iy % 2)):
                    if flip:
                        p[:, a] = TILE_SIDE - p[:, a]
                p += np.array([TILE_SIDE * ix, TILE_SIDE * iy, 0.0])
                rad[k * m:(k + 1) * m] = tile_r
                k += 1
    return pos, rad, (nx, ny, nz)


def all_cores() -> None:
    """In a child before it starts: the cores this process had when it imported seepdem.  libgomp
    (OMP_PROC_BIND=true, seepdem's default) pins the importing thread to one core, and a child
    inherits that mask: before 2026-12-18 both threads of every bed ran on one core here."""
    cpus = getattr(seepdem, "_START_CPUS", None) or range(os.cpu_count() or 1)
    os.sched_setaffinity(0, cpus)


def vm_status() -> dict:
    out = {}
    for line in Path("/proc/self/status").read_text().splitlines():
        key, _, val = line.partition(":")
        if key in ("VmHWM", "VmRSS"):
            out[key] = int(val.split()[0]) * 1024
    return out


def huge_page_bytes() -> int:
    """The process's memory in transparent huge pages now (AnonHugePages; 0 where unknown)."""
    try:
        for line in Path("/proc/self/smaps_rollup").read_text().splitlines():
            if line.startswith("AnonHugePages:"):
                return int(line.split()[1]) * 1024
    except OSError:
        pass
    return 0


def run_one(n_target: int, threads: int, nwarm: int, nsteps: int, cache: Path) -> dict:
    start = vm_status().get("VmRSS", 0)   # the interpreter with numpy and seepdem, before the bed
    tile_pos, tile_r, info = make_tile(cache, threads)
    pos, rad, tiles = bed(n_target, tile_pos, tile_r)
    n = len(rad)
    lo = np.zeros(3)
    hi = TILE_SIDE * np.array([tiles[0], tiles[1], 1.0])
    t0 = time.perf_counter()
    m = seepdem.Model(threads=threads)
    m.add_balls(pos, rad, density=DENSITY, group="bed")
    del pos, rad
    m.add_box_walls(lo, hi)
    set_contacts(m)
    m.gravity = (0.0, 0.0, -GRAVITY)
    m.dt = 1e-6
    m.cycle(nwarm)
    setup = time.perf_counter() - t0
    s0 = m.stats()
    t1 = time.perf_counter()
    m.cycle(nsteps)
    wall = time.perf_counter() - t1
    s1 = m.stats()
    huge = huge_page_bytes()
    e = m._engine
    mem = {k: v / n for k, v in e.memory.items()}
    engine_bytes = m.memory_bytes()   # (the run's, before the sort below)
    # one spatial sort, as a run makes every Model.sort_interval builds (20: about every 1,000
    # steps of this bed, past the timed window), so that the peak covers its transients too
    e.sort_now()
    vm = vm_status()   # before contacts(): its records (about 180 bytes a contact) are output, not the run
    records = getattr(e, "num_history_records", -1)   # -1: a seepdem without it (comparisons)
    c = m.contacts()
    bb = int(np.sum(c["i2"] >= 0))
    bw = int(np.sum(c["i2"] < 0))
    del c
    return {"n": n, "tiles": tiles, "threads": threads, "nwarm": nwarm, "nsteps": nsteps, "seconds": wall,
            "setup_s": setup, "particle_steps_per_s": n * nsteps / wall,
            "contacts_per_particle": 2.0 * bb / n, "wall_contacts_per_particle": bw / n,
            "pairs_per_particle": s1["pairs"] / n, "history_records_per_particle": records / n,
            "builds": s1["builds"] - s0["builds"], "build_s": s1["build"] - s0["build"],
            "force_s": s1["force"] - s0["force"], "integrate_s": s1["integrate"] - s0["integrate"],
            "bytes_per_particle": engine_bytes / n, "memory_per_particle": mem,
            "vm_hwm_per_particle": vm.get("VmHWM", 0) / n, "vm_rss_per_particle": vm.get("VmRSS", 0) / n,
            "vm_hwm_bytes": vm.get("VmHWM", 0), "vm_start_bytes": start,
            "vm_hwm_above_start_per_particle": (vm.get("VmHWM", 0) - start) / n,
            "huge_page_bytes": huge, "huge_pages_asked": seepdem._core.huge_pages(), "tile": info}


def report(r: dict, threads: int) -> None:
    """One run's line of the table."""
    if 0 < r.get("cores", 0) < threads:
        print(f"warning: the run had {r['cores']} core(s) for {threads} threads", flush=True)
    parts = " ".join(f"{k} {v:.1f}" for k, v in r["memory_per_particle"].items() if v > 0.05)
    print(f"{r['n']:9d} {'x'.join(map(str, r['tiles'])):>8s} {r['particle_steps_per_s']:10.3e} "
          f"{r['contacts_per_particle']:10.2f} {r['pairs_per_particle']:8.2f} {r['builds']:6d} "
          f"{r['bytes_per_particle']:8.1f} {r['vm_hwm_per_particle']:7.1f} {r.get('huge_page_bytes', 0) / 2**20:7.0f}  "
          f"{parts}", flush=True)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--n", type=int, nargs="+", default=[20_000, 2_000_000],
                    help="bed sizes (balls), e.g. --n 20000 200000 2000000")
    ap.add_argument("--threads", type=int, default=seepdem.default_threads())
    ap.add_argument("--nwarm", type=int, default=100)
    ap.add_argument("--nsteps", type=int, default=300)
    ap.add_argument("--repeat", type=int, default=2, help="rounds over all sizes, interleaved")
    ap.add_argument("--min-particle-steps", type=float, default=2e7,
                    help="per round, a bed runs (in fresh processes) until its timed windows add up to this "
                         "many particle-steps: a small bed's window alone is a fraction of a second")
    ap.add_argument("--cache", type=Path, default=Path("/tmp/seepdem_bench_scale_tile.npz"))
    ap.add_argument("--scaling", action="store_true",
                    help="also run every bed with 1 thread (interleaved) and print the 1 -> --threads speed-up")
    ap.add_argument("--json", type=Path)
    ap.add_argument("--single", action="store_true", help=argparse.SUPPRESS)   # one bed, JSON on stdout
    a = ap.parse_args(argv)
    if a.repeat < 1 or a.nsteps < 1 or a.nwarm < 0 or a.threads < 1:
        ap.error("need --repeat >= 1, --nsteps >= 1, --nwarm >= 0, --threads >= 1")
    if a.scaling and a.threads == 1:
        ap.error("--scaling compares 1 thread with --threads: give --threads 2 or more")
    if a.single:
        r = run_one(a.n[0], a.threads, a.nwarm, a.nsteps, a.cache)
        r["cores"] = len(getattr(seepdem, "_START_CPUS", ()))   # the cores its OpenMP runtime found
        print(json.dumps(r))
        return 0
    make_tile(a.cache, a.threads)   # once, before any timing
    print(f"seepdem {seepdem.__version__}, {a.threads} thread(s), OpenMP {seepdem._core.has_openmp}, "
          f"grading {SIZES[0] * 500:g}..{SIZES[-1] * 500:g} mm radii, porosity {POROSITY}, gravity {GRAVITY:g} m/s^2")
    print(f"{'N':>9s} {'tiles':>8s} {'p-steps/s':>10s} {'contacts/p':>10s} {'pairs/p':>8s} {'builds':>6s} "
          f"{'bytes/p':>8s} {'HWM/p':>7s} {'hugeMiB':>7s}  by part (bytes/p)")
    runs = []
    thread_counts = [a.threads, 1] if a.scaling else [a.threads]
    for _ in range(a.repeat):
        for n in a.n:
            for _ in range(max(1, math.ceil(a.min_particle_steps / (n * a.nsteps)))):
                for th in thread_counts:   # (with --scaling: 1 thread right after, in the same minutes)
                    cmd = [sys.executable, __file__, "--single", "--n", str(n), "--threads", str(th),
                           "--nwarm", str(a.nwarm), "--nsteps", str(a.nsteps), "--cache", str(a.cache)]
                    r = json.loads(subprocess.run(cmd, check=True, capture_output=True, text=True,
                                                  preexec_fn=all_cores).stdout)
                    runs.append(r)
                    if th != a.threads:
                        print(f"{'':9s} {'1 thread':>8s} {r['particle_steps_per_s']:10.3e}", flush=True)
                    else:
                        report(r, a.threads)
    by_n, one = {}, {}
    for r in runs:
        (by_n if r["threads"] == a.threads else one).setdefault(r["n"], []).append(r)
    summary = {n: {"particle_steps_per_s": statistics.median(x["particle_steps_per_s"] for x in rs),
                   "bytes_per_particle": max(x["bytes_per_particle"] for x in rs),
                   "vm_hwm_per_particle": max(x["vm_hwm_per_particle"] for x in rs),
                   "vm_hwm_above_start_per_particle": max(x["vm_hwm_above_start_per_particle"] for x in rs),
                   "vm_start_bytes": max(x["vm_start_bytes"] for x in rs)} for n, rs in by_n.items()}
    small, large = min(summary), max(summary)
    ratio = summary[small]["particle_steps_per_s"] / summary[large]["particle_steps_per_s"]
    for n, s in summary.items():
        print(f"{n:9d} median {s['particle_steps_per_s']:10.3e} p-steps/s, {s['bytes_per_particle']:.1f} engine "
              f"bytes/p, peak RSS {s['vm_hwm_per_particle']:.1f} bytes/p ({s['vm_hwm_above_start_per_particle']:.1f} "
              f"above the {s['vm_start_bytes'] / 2**20:.0f} MiB the process held before the bed)")
    if large != small:
        print(f"cost per particle-step, N = {large} vs N = {small}: {ratio:.2f} x")
    # where the time of a particle-step goes (medians of the engine's timers; the force pass
    # includes the walls and its threads' barrier waits), and each part's ratio
    parts = {}
    for n, rs in by_n.items():
        per = lambda key: statistics.median(x[key] / (x["n"] * x["nsteps"]) for x in rs) * 1e9
        tot = statistics.median(x["seconds"] / (x["n"] * x["nsteps"]) for x in rs) * 1e9
        b, f, i = per("build_s"), per("force_s"), per("integrate_s")
        parts[n] = {"build": b, "force": f, "integrate": i, "rest": max(tot - b - f - i, 0.0), "total": tot}
    for n, p in parts.items():
        print(f"{n:9d} ns a particle-step: " + ", ".join(f"{k} {v:.1f}" for k, v in p.items()))
    if large != small:
        print("ratio by part: " + ", ".join(f"{k} {parts[large][k] / parts[small][k]:.2f}"
                                           for k in parts[small] if parts[small][k] > 0))
    speedup = {}
    for n, rs in one.items():   # (--scaling) medians of the same rounds
        s1 = statistics.median(x["particle_steps_per_s"] for x in rs)
        speedup[n] = summary[n]["particle_steps_per_s"] / s1
        print(f"{n:9d} 1 thread {s1:10.3e} p-steps/s: 1 -> {a.threads} threads {speedup[n]:.2f} x")
    if a.json:
        a.json.write_text(json.dumps({"runs": runs, "summary": {str(k): v for k, v in summary.items()},
                                      "cost_ratio": ratio if large != small else None,
                                      "ns_per_particle_step": {str(k): v for k, v in parts.items()},
                                      "speedup": {str(k): v for k, v in speedup.items()} or None}, indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())
