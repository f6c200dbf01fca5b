"""The README's demo: deposit a small broken-rock specimen under gravity and report.

Three radius groups (1, 2, 3 mm) in solid-volume fractions 10/20/70 % (the goaf study's
grading, scaled down) start on a jittered lattice in a 100 x 100 x 100 mm box, fall under
gravity (contact dashpots only), then settle with PFC's local damping.  At equilibrium the
walls carry the specimen's weight (the bottom most of it, the side walls the share that
friction arches onto them); the run prints a summary and writes a CSV time series.
"""
from __future__ import annotations

import csv
import json
import time
from pathlib import Path

import numpy as np

from .contact import LinearContact
from .model import Model

GROUPS = (("small", 0.001, 0.10), ("medium", 0.002, 0.20), ("big", 0.003, 0.70))


def lattice_specimen(lo, hi, n_target, rng):
    """Balls on a jittered cubic lattice (no overlaps) with radii drawn so that the groups'
    solid-volume fractions match GROUPS."""
    lo, hi = np.asarray(lo, float), np.asarray(hi, float)
    rmax = max(r for _, r, _ in GROUPS)
    # number fractions from volume fractions: n_k ~ f_k / r_k^3
    w = np.array([f / r**3 for _, r, f in GROUPS])
    p = w / w.sum()
    names = rng.choice(len(GROUPS), size=n_target, p=p)
    spacing = 2 * rmax * 1.05
    counts = np.floor((hi - lo - 2 * rmax) / spacing).astype(int) + 1
    grid = np.stack(np.meshgrid(*[np.arange(c) for c in counts], indexing="ij"), -1).reshape(-1, 3)
    if n_target > len(grid):
        raise ValueError(f"balls = {n_target}: the demo box holds at most {len(grid)}")
    grid = grid[np.lexsort((grid[:, 0], grid[:, 1], grid[:, 2]))][:n_target]
    radii = np.array([GROUPS[k][1] for k in names[: len(grid)]])
    slack = 0.5 * spacing - radii
    pos = lo + rmax + grid * spacing + rng.uniform(-1, 1, (len(grid), 3)) * slack[:, None] * 0.9
    return pos, radii, names[: len(grid)]


def slab_solid_volume(z, r, a, b):
    """Solid volume of spheres (centres z, radii r) between the planes z = a and z = b [m^3]:
    the integral of pi (r^2 - s^2) ds over the part of [-r, r] inside the slab."""
    s1 = np.clip(a - z, -r, r)
    s2 = np.clip(b - z, -r, r)
    prim = lambda s: np.pi * (r**2 * s - s**3 / 3.0)
    return float(np.sum(prim(s2) - prim(s1)))


def run_demo(out: Path, n: int = 3000, steps: int = 300000, threads: int | None = None, quiet=False) -> dict:
    if n < 1:
        raise ValueError(f"balls = {n}: must be at least 1")
    if steps < 5000:
        raise ValueError(f"steps = {steps}: must be at least 5000")
    out.mkdir(parents=True, exist_ok=True)
    rng = np.random.default_rng(2024)
    lo, hi = np.zeros(3), np.array([0.1, 0.1, 0.1])
    pos, rad, gidx = lattice_specimen(lo, hi, n, rng)
    m = Model(threads=threads, skin=5e-4)
    for k, (name, _, _) in enumerate(GROUPS):
        sel = gidx == k
        m.add_balls(pos[sel], rad[sel], 2600.0, group=name)
    m.add_box_walls(lo, hi)
    m.set_contact(LinearContact(kn=1e6, ks=0.5e6, friction=0.5, damping_normal=0.2155))
    m.gravity = (0, 0, -9.81)
    m.dt = 1e-6
    weight = float(np.sum(m.balls.mass)) * 9.81
    rows = []
    t0 = time.perf_counter()
    chunk = 5000
    for k in range(steps // chunk):
        if k == (2 * steps // 3) // chunk:
            m.local_damping = 0.7          # the fall is over: damp to equilibrium
        m.cycle(chunk)
        rows.append({"time_s": m.time, "kinetic_energy_J": m.kinetic_energy(),
                     "bottom_force_over_weight": -m.walls["zmin"].force[2] / weight,
                     "wall_force_over_weight": -sum(w.force[2] for w in m.walls.values()) / weight,
                     "mean_height_m": float(np.mean(m.balls.position[:, 2]))})
        if not quiet:
            r = rows[-1]
            print(f"  t = {r['time_s']:.4f} s  KE = {r['kinetic_energy_J']:.3e} J  "
                  f"bottom/weight = {r['bottom_force_over_weight']:.3f}", flush=True)
    wall_s = time.perf_counter() - t0
    csv_path = out / "demo_timeseries.csv"
    tmp = csv_path.with_suffix(".csv.part")
    with tmp.open("w", newline="") as f:
        wr = csv.DictWriter(f, fieldnames=list(rows[0]))
        wr.writeheader()
        wr.writerows(rows)
    tmp.replace(csv_path)
    top = 2.0 * float(np.mean(m.balls.position[:, 2]))   # a uniform bed's mean height is half its top
    area = (hi[0] - lo[0]) * (hi[1] - lo[1])
    a, b = 0.25 * top, 0.75 * top                          # porosity of the bed's middle half
    solid = slab_solid_volume(m.balls.position[:, 2], m.balls.radius, a, b)
    c = m.contacts()
    summary = {
        "balls": len(m.balls),
        "balls_per_group": {name: int(np.sum(m.balls.group == m.group_index(name))) for name, _, _ in GROUPS},
        "steps": m.step, "simulated_time_s": m.time, "wall_time_s": wall_s,
        "particle_steps_per_s": len(m.balls) * m.step / wall_s, "threads": m.threads,
        "bed_height_m": top, "bed_porosity": 1.0 - solid / (area * (b - a)),
        "contacts_per_ball": 2.0 * float(np.sum(c["i2"] >= 0)) / len(m.balls),
        "bottom_force_over_weight": rows[-1]["bottom_force_over_weight"],
        "wall_force_over_weight": rows[-1]["wall_force_over_weight"],
    }
    (out / "demo_summary.json").write_text(json.dumps(summary, indent=1))
    return summary
