#!/usr/bin/env python3
"""Timings of the laboratory and the fluid solver (printed, never asserted by tests):

- generation of the goaf study's specimen (0.2 x 0.1 x 0.1 m, radii 1/3/5 mm at 10/20/70 %,
  porosity 0.6; issue 4's target: under 10 s);
- the recorder's overhead with the goaf monitoring (10 layers x 9 porosity spheres, group
  displacements, the roof) sampled every 1,000 steps (target: at most 5 %);
- a 1,000,000-cell Darcy solve (issue 5's target: under 10 s).

    python benchmarks/bench_lab.py [--threads 2]
"""
from __future__ import annotations

import argparse
import sys
import time

import numpy as np

import seepdem
from seepdem import generate as G
from seepdem import measure as M
from seepdem.fluid import WATER, Pressure, Velocity, make_grid, make_medium, solve_flow


GOAF = [G.SizeGroup.fixed("small", 1e-3, 0.1), G.SizeGroup.fixed("medium", 3e-3, 0.2),
        G.SizeGroup.fixed("big", 5e-3, 0.7)]


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--threads", type=int, default=seepdem.default_threads())
    a = ap.parse_args(argv)
    box = G.Box((0, 0, 0), (0.2, 0.1, 0.1))
    t0 = time.perf_counter()
    spec = G.generate(box, GOAF, 0.6, seed=1)
    t_gen = time.perf_counter() - t0
    print(f"goaf specimen: {len(spec.radii)} spheres, porosity {spec.report.porosity:.4f}, generated in "
          f"{t_gen:.2f} s (target < 10 s)")
    m = seepdem.Model(threads=a.threads)
    spec.add_to(m, walls=True)
    m.set_contact(seepdem.LinearContact(kn=1e5, friction=0.5, damping_normal=0.2))
    m.gravity = (0, 0, -9.81)
    m.dt = 0.5 * m.critical_timestep()
    grid = M.region_grid(box.lo, box.hi, (3, 3, 10))
    disp = M.Displacements(m)
    rec = M.Recorder(m, interval=1000)
    rec.add("porosity", grid.porosity)
    rec.add("disp", lambda mm: disp.stats())
    rec.add("roof_z", lambda mm: mm.walls["zmax"].position[2])
    rec.cycle(10_000)
    print(f"recorder, goaf monitoring every 1,000 steps: sampling {rec.seconds_sampling:.3f} s, cycling "
          f"{rec.seconds_cycling:.2f} s, overhead {100 * rec.overhead:.2f} % (target <= 5 %)")
    g = make_grid([0, 0, 0], [1.0, 1.0, 1.0], shape=(100, 100, 100))
    med = make_medium(np.random.default_rng(0).uniform(0.3, 0.6, g.shape), 0.005)
    t0 = time.perf_counter()
    f = solve_flow(g, med, {"zmin": Velocity(1e-4), "zmax": Pressure(0.0)}, fluid=WATER)
    print(f"1e6-cell Darcy solve: {time.perf_counter() - t0:.2f} s, {f.linear_iterations} CG iterations, "
          f"residual {f.residual:.2g} (target < 10 s)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
