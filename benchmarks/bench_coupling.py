#!/usr/bin/env python3
"""Cost of the two-way fluid coupling against the DEM alone, on a shared benchmark specimen.

The DEM set-up is bench_core.py's (linear spring, dt = 1e-6 s, six box walls, gravity). The
fluid grid covers the box with cells of 0.05 m (goaf_settled: 4 x 2 x 2), water flows along x
under a 500 Pa drop (xmin -> xmax), porosity is deposited every M steps and the flow re-solved
every N steps (default M = N = 100), forces every step. Per closure ("drag" with each drag law,
"momentum") it prints:

    dem      ms/step of the DEM alone (no fluid), measured in the same sitting
    coupled  ms/step of the coupled run (everything: cycling + deposit + solve + push)
    share    (coupled - dem) / dem  [%], the fluid coupling's cost relative to the DEM
    kernel   (cycling time of the coupled run - dem) / dem [%]: the per-step fluid force
    deposit  porosity deposit + medium per step / dem [%]
    solve    flow solve + field push per step / dem [%]

Runs alternate DEM-alone and coupled windows and report medians (or, with ``--stat min``, the
minimum, closer to an unloaded machine) over ``--repeat`` windows: the machine may be shared, so
single wall-time figures are noisy. benchmarks/coupling_instructions.py gives the kernel share as
callgrind instruction counts, which do not depend on the load.

    python benchmarks/bench_coupling.py                         # all closures, 2 threads
    python benchmarks/bench_coupling.py --closures di_felice momentum --repeat 7 --steps 500
"""
from __future__ import annotations

import argparse
import json
import statistics
import sys
import time
import warnings
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
import bench_core  # noqa: E402

from seepdem.coupling import Coupling  # noqa: E402
from seepdem.fluid import Pressure, make_grid  # noqa: E402

CLOSURES = ["di_felice", "gidaspow", "koch_hill", "beetstra", "momentum"]


def coupling_for(model, meta, closure: str, every: int, porosity_every: int) -> Coupling:
    grid = make_grid(meta["box_lo"], meta["box_hi"], cell_size=0.05)
    kw = dict(closure="momentum") if closure == "momentum" else dict(closure="drag", drag=closure)
    return Coupling(model, grid, {"xmin": Pressure(500.0), "xmax": Pressure(0.0)}, solve_every=every,
                    porosity_every=porosity_every, warn=False, **kw)


def measure(bench_dir: Path, name: str, closures, threads: int, nwarm: int, steps: int, repeat: int,
            every: int, porosity_every: int, stat=statistics.median) -> dict:
    meta, pos, rad = bench_core.load(bench_dir, name)
    dem_model = bench_core.build(meta, pos, rad, threads)
    dem_model.cycle(nwarm)
    models = {}
    for cl in closures:
        m = bench_core.build(meta, pos, rad, threads)
        m.cycle(nwarm)
        models[cl] = (m, coupling_for(m, meta, cl, every, porosity_every))
        models[cl][1].run(every)          # first deposit and solve happen outside the windows
    dem, rows = [], {cl: [] for cl in closures}
    for _ in range(repeat):
        t0 = time.perf_counter()
        dem_model.cycle(steps)
        dem.append((time.perf_counter() - t0) / steps)
        for cl in closures:
            m, c = models[cl]
            before = dict(c.timers)
            t0 = time.perf_counter()
            c.run(steps)
            wall = time.perf_counter() - t0
            d = {k: c.timers[k] - before[k] for k in before}
            rows[cl].append({"coupled": wall / steps, "cycle": d["dem"] / steps, "deposit": d["porosity"] / steps,
                             "solve": (d["solve"] + d["push"]) / steps})
    dem_ms = stat(dem) * 1e3
    out = {"specimen": name, "balls": len(rad), "threads": threads, "steps": steps, "repeat": repeat,
           "solve_every": every, "porosity_every": porosity_every, "dem_ms": dem_ms, "closures": {}}
    for cl in closures:
        med = {k: stat([r[k] for r in rows[cl]]) * 1e3 for k in rows[cl][0]}
        out["closures"][cl] = {
            "coupled_ms": med["coupled"], "share_pct": 100 * (med["coupled"] - dem_ms) / dem_ms,
            "kernel_pct": 100 * (med["cycle"] - dem_ms) / dem_ms, "deposit_pct": 100 * med["deposit"] / dem_ms,
            "solve_pct": 100 * med["solve"] / dem_ms, "deposit_ms_each": med["deposit"] * porosity_every,
            "solve_ms_each": med["solve"] * every}
    return out


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("specimen", nargs="?", default="goaf_settled")
    ap.add_argument("--bench-dir", type=Path, default=bench_core.DEFAULT_BENCH_DIR)
    ap.add_argument("--closures", nargs="+", default=CLOSURES, choices=CLOSURES)
    ap.add_argument("--threads", type=int, default=2)
    ap.add_argument("--warm", type=int, default=200)
    ap.add_argument("--steps", type=int, default=500, help="steps per timed window")
    ap.add_argument("--repeat", type=int, default=5, help="windows per variant (medians reported)")
    ap.add_argument("--every", type=int, default=100, help="N: steps between flow solves")
    ap.add_argument("--porosity-every", type=int, default=100, help="M: steps between porosity deposits")
    ap.add_argument("--stat", choices=["median", "min"], default="median", help="statistic over the windows")
    ap.add_argument("--json", type=Path)
    a = ap.parse_args(argv)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        res = measure(a.bench_dir, a.specimen, a.closures, a.threads, a.warm, a.steps, a.repeat, a.every,
                      a.porosity_every, statistics.median if a.stat == "median" else min)
    print(f"{res['specimen']}: {res['balls']} balls, {a.threads} threads, M = {a.porosity_every}, N = {a.every}, "
          f"{a.stat} of {a.repeat} windows of {a.steps} steps")
    print(f"DEM alone: {res['dem_ms']:.3f} ms/step")
    print(f"{'closure':<10} {'coupled':>9} {'share':>7} {'kernel':>7} {'deposit':>8} {'solve':>7} "
          f"{'ms/deposit':>11} {'ms/solve':>9}")
    for cl, r in res["closures"].items():
        print(f"{cl:<10} {r['coupled_ms']:>7.3f}ms {r['share_pct']:>6.1f}% {r['kernel_pct']:>6.1f}% "
              f"{r['deposit_pct']:>7.1f}% {r['solve_pct']:>6.1f}% {r['deposit_ms_each']:>11.2f} "
              f"{r['solve_ms_each']:>9.2f}")
    if a.json:
        a.json.write_text(json.dumps(res, indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())
