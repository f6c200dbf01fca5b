#!/usr/bin/env python3
"""Instruction counts of the per-step fluid force, by callgrind: a measure of the coupling's
kernel cost that does not depend on the machine's load (wall times on a shared machine do).

For each variant (DEM alone, then each closure) a fresh process builds bench_core.py's goaf_settled
model on one thread, runs 3 steps, fixes every ball (so that the contact work and the neighbour
list are the same in every variant: no rebuilds), then

    DEM alone: cycle(1 + steps)
    coupled:   Coupling.run(1) (deposit, solve, push: outside Engine::cycle) and cycle(steps)

with callgrind collecting only inside Engine::cycle. The kernel share is

    (I_coupled - I_dem) / I_dem

over the same 3 + 1 + steps cycles. It includes the one force re-evaluation that pushing new
fields causes per solve (the real cost at N = steps + 1). The porosity deposit and the flow solve
are not in Engine::cycle: bench_coupling.py times them.

    python benchmarks/coupling_instructions.py                       # all variants, 99 steps
    python benchmarks/coupling_instructions.py --variants dem di_felice
    python benchmarks/coupling_instructions.py --one di_felice 99    # the measured process itself

Needs valgrind; about a minute per variant.
"""
from __future__ import annotations

import argparse
import subprocess
import sys
import tempfile
import warnings
from pathlib import Path

HERE = Path(__file__).resolve().parent
VARIANTS = ["dem", "di_felice", "gidaspow", "koch_hill", "beetstra", "momentum"]


def one(variant: str, steps: int, bench_dir: Path) -> None:
    sys.path.insert(0, str(HERE))
    import bench_core
    from seepdem.coupling import Coupling
    from seepdem.fluid import Pressure, make_grid

    warnings.simplefilter("ignore")
    meta, pos, rad = bench_core.load(bench_dir, "goaf_settled")
    m = bench_core.build(meta, pos, rad, 1)
    m.cycle(3)
    m.fix(m.balls.id)
    if variant == "dem":
        m.cycle(1)
    else:
        grid = make_grid(meta["box_lo"], meta["box_hi"], cell_size=0.05)
        kw = dict(closure="momentum") if variant == "momentum" else dict(closure="drag", drag=variant)
        Coupling(m, grid, {"xmin": Pressure(500.0), "xmax": Pressure(0.0)}, warn=False, **kw).run(1)
    m.cycle(steps)


def count(variant: str, steps: int, bench_dir: Path) -> int:
    with tempfile.TemporaryDirectory() as tmp:
        out = Path(tmp) / "callgrind.out"
        subprocess.run(["valgrind", "--tool=callgrind", f"--callgrind-out-file={out}",
                        "--toggle-collect=*Engine::cycle*", sys.executable, __file__, "--one", variant, str(steps),
                        "--bench-dir", str(bench_dir)], check=True, capture_output=True)
        for line in out.read_text().splitlines():
            if line.startswith("summary:"):
                return int(line.split()[1])
    raise RuntimeError(f"no summary line in the callgrind output of {variant}")


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--variants", nargs="+", default=VARIANTS, choices=VARIANTS)
    ap.add_argument("--steps", type=int, default=99)
    ap.add_argument("--bench-dir", type=Path, default=HERE.parent.parent / "shared" / "bench")
    ap.add_argument("--one", nargs=2, metavar=("VARIANT", "STEPS"), help=argparse.SUPPRESS)
    a = ap.parse_args(argv)
    if a.one:
        one(a.one[0], int(a.one[1]), a.bench_dir)
        return 0
    variants = ["dem"] + [v for v in a.variants if v != "dem"]
    counts = {}
    for v in variants:
        counts[v] = count(v, a.steps, a.bench_dir)
        extra = "" if v == "dem" else f"   +{100 * (counts[v] - counts['dem']) / counts['dem']:5.1f} %"
        print(f"{v:<10} {counts[v] / 1e6:10.1f} M instructions in Engine::cycle{extra}", flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
