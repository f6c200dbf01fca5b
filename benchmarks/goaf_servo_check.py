#!/usr/bin/env python3
"""Issue 4's servo check on the goaf study's full specimen (METHOD.md: 0.2 x 0.1 x 0.1 m box,
radii 1/3/5 mm at 10/20/70 % of the solid, porosity 0.6, rrlinear contacts with E* = 25 GPa):
the roof servo brings the specimen to each stress in turn (default 1, 5, 15 MPa), and this
prints, per stress, the steps and simulated time to come within 1 % of the target, the
largest deviation over the next 10,000 steps (target: within 2 %), and the bulk porosity
between the walls (the study reports about 0.5 at 1 MPa).

    python benchmarks/goaf_servo_check.py [--stresses 1e6,5e6,15e6] [--threads 2] [--json out.json]

It builds the model from cases/goaf/goaf_small.toml scaled to the full box (the case API, so
the specimen and contacts are exactly what a case file gives), with the servo allowed to move
at up to --vmax m/s.  A long run: about 500 steps/s on 2 cores here.
"""
from __future__ import annotations

import argparse
import json
import sys
import time
import tomllib
from pathlib import Path

import numpy as np

from seepdem.io import case as C

ROOT = Path(__file__).resolve().parents[1]


def bulk_porosity(m) -> float:
    """1 - solid volume / volume between the walls (the roof where it stands now)."""
    w = m.walls
    lo = np.array([w["xmin"].position[0], w["ymin"].position[1], w["zmin"].position[2]])
    hi = np.array([w["xmax"].position[0], w["ymax"].position[1], w["zmax"].position[2]])
    vs = float(np.sum(4.0 / 3.0 * np.pi * m.balls.radius ** 3))
    return 1.0 - vs / float(np.prod(hi - lo))


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--stresses", default="1e6,5e6,15e6")
    ap.add_argument("--threads", type=int, default=2)
    ap.add_argument("--vmax", type=float, default=0.5, help="servo speed cap [m/s]")
    ap.add_argument("--max-steps", type=int, default=3_000_000, help="give up on a stress after this many steps")
    ap.add_argument("--hold", type=int, default=10_000)
    ap.add_argument("--json", type=Path)
    a = ap.parse_args(argv)
    raw = tomllib.loads((ROOT / "cases" / "goaf" / "goaf_small.toml").read_text())
    raw["specimen"]["hi"] = [0.2, 0.1, 0.1]
    raw.pop("measurements", None)
    raw["servos"][0]["max_velocity"] = a.vmax
    raw["run"] = {"steps": 1, "dt_factor": raw["run"].get("dt_factor", 0.5)}
    case, _ = C.resolve(raw)
    t0 = time.perf_counter()
    built = C.build_case(case, threads=a.threads)
    m = built.model
    roof = m.walls["zmax"]
    print(f"{len(m.balls)} balls, porosity {bulk_porosity(m):.4f}, dt {m.dt:.3g} s, built in "
          f"{time.perf_counter() - t0:.1f} s", flush=True)
    out = []
    for target in (float(s) for s in a.stresses.split(",")):
        roof.servo(target, area=roof.area or 0.2 * 0.1, max_velocity=a.vmax)
        s0, t_start = m.step, time.perf_counter()
        reached = None
        while m.step - s0 < a.max_steps:
            m.cycle(1000)
            err = abs(roof.stress - target) / target
            if err < 0.01:
                reached = m.step - s0
                break
            if (m.step - s0) % 50_000 == 0:
                print(f"  {target:.3g} Pa: step {m.step - s0}, stress {roof.stress:.4g} Pa, roof z "
                      f"{roof.position[2]:.5f} m", flush=True)
        if reached is None:
            print(f"{target:.3g} Pa: NOT within 1 % after {a.max_steps} steps (stress {roof.stress:.4g} Pa)")
            out.append({"stress": target, "reached_steps": None})
            break
        dev = 0.0
        for _ in range(a.hold // 100):
            m.cycle(100)
            dev = max(dev, abs(roof.stress - target) / target)
        r = {"stress": target, "reached_steps": reached, "reached_time": reached * m.dt,
             "hold_steps": a.hold, "max_deviation_in_hold": dev, "bulk_porosity": bulk_porosity(m),
             "roof_z": float(roof.position[2]), "wall_seconds": time.perf_counter() - t_start}
        out.append(r)
        print(f"{target:.3g} Pa: within 1 % after {reached} steps ({reached * m.dt:.4g} s); over the next "
              f"{a.hold} steps at most {100 * dev:.3f} % off; bulk porosity {r['bulk_porosity']:.4f}; "
              f"{r['wall_seconds']:.0f} s", flush=True)
    if a.json:
        a.json.write_text(json.dumps({"balls": len(m.balls), "dt": m.dt, "results": out}, indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())
