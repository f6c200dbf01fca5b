#!/usr/bin/env python3
"""seepdem against LIGGGHTS 3.8 on the shared benchmark specimens, in one sitting, with ratios.

For every round and every specimen this runs, one after the other (nothing else on the cores):
  - LIGGGHTS with --ranks MPI ranks (benchmarks/liggghts_reference.py),
  - seepdem with --threads threads, once per contact model of --models
    (benchmarks/bench_core.py: linear; rrlinear adds PFC rolling resistance) and per skin of
    --skins: the decks' 0.5 mm ("deck", the same inputs as LIGGGHTS) and seepdem's automatic
    skin ("auto", Model.skin; LIGGGHTS keeps the decks' skin),
  - with --scaling, also LIGGGHTS with 1 rank and seepdem linear with 1 thread (each skin).
Each run is its own process (windows A and B of --nsteps steps after --nwarm, as the LIGGGHTS
decks).  Alternating the codes round by round spreads the host's drift over both.  The table
gives per code the median particle-steps/s over every window of every round, then the ratios
against the targets of the performance issue: seepdem / LIGGGHTS (dense beds >= 3x, the loose
goaf >= 1.5x), rrlinear against linear (at most 25 % slower) and the 1 -> 2 thread speed-up
(aim >= 1.8x).  Beside the medians it gives the best window of each code and their ratio: on a
shared virtual machine the host slows the vCPUs at times, for whole windows, and a run whose
threads or ranks meet at every step loses all of such a window (a plain OpenMP loop over the
arrays, no seepdem in it, has been measured here at 1.7x on 2 threads in one minute and below
1x in the next); the best window is each code on the machine when nothing else holds it.

Before each run the sitting takes the one-way latency of a cache line handed between CPUs 0 and
1 (seepdem._core.core_latency_ns, about 20 ms): some 50 ns while the host keeps the two vCPUs
on cores that share a cache, 200-250 ns while it has them on different dies.  Threads that share
memory pay for the second (seepdem's force pass reads its neighbours across the thread blocks
where the other thread writes them); separate processes, as LIGGGHTS' MPI ranks, do not.  The
table then gives the medians again for the runs taken at each kind of placement (near: below
NEAR_NS), each against LIGGGHTS' median over all its windows (its ranks share no memory, and
its speed does not follow the placement).

    python benchmarks/side_by_side.py                          # three specimens, 2 rounds
    python benchmarks/side_by_side.py goaf_settled --rounds 3 --scaling --json sitting.json

Needs the Debian packages liggghts and openmpi-bin (apt-get install liggghts openmpi-bin).
"""
from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

HERE = Path(__file__).resolve().parent
DEFAULT_BENCH_DIR = HERE.parents[0].parent / "shared" / "bench"
SPECIMENS = ["goaf_settled", "mono_settled", "goaf"]
# seepdem / LIGGGHTS (2 ranks) asked for by the performance issue
TARGET = {"goaf_settled": 3.0, "mono_settled": 3.0, "goaf": 1.5}
ROLLING_MAX = 1.25   # rrlinear at most 25 % slower than linear
THREADS_AIM = 1.8
NEAR_NS = 100.0      # a cross-core latency below this: the two vCPUs share a cache


def cross_core_ns() -> float:
    """The one-way latency [ns] of a cache line between CPUs 0 and 1 now (NaN: not measurable)."""
    try:
        from seepdem import _core
        return float(_core.core_latency_ns(0, 1, 50000))
    except (ImportError, ValueError):   # (one CPU, or CPU 0 or 1 not ours)
        return float("nan")


def _run(cmd: list[str], what: str) -> None:
    r = subprocess.run(cmd, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    if r.returncode != 0:
        raise RuntimeError(f"{what} failed (exit {r.returncode}): {' '.join(cmd)}\n{r.stdout[-3000:]}")


def liggghts(name: str, ranks: int, a, tmp: Path) -> list[float]:
    out = tmp / f"lg_{name}_{ranks}.json"
    _run([sys.executable, str(HERE / "liggghts_reference.py"), name, "--ranks", str(ranks),
          "--nwarm", str(a.nwarm), "--nsteps", str(a.nsteps), "--bench-dir", str(a.bench_dir),
          "--json", str(out)], f"LIGGGHTS {name} ({ranks} ranks)")
    return [r["particle_steps_per_s"] for r in json.loads(out.read_text())[name]["runs"]]


def seepdem(name: str, threads: int, model: str, a, tmp: Path, skin: str = "deck") -> tuple[list[float], dict]:
    out = tmp / f"sd_{name}_{threads}_{model}_{skin}.json"
    _run([sys.executable, str(HERE / "bench_core.py"), name, "--threads", str(threads), "--model", model,
          *(["--skin", "auto"] if skin == "auto" else []),   # (deck: bench_core's default, the decks' skin)
          "--nwarm", str(a.nwarm), "--nsteps", str(a.nsteps), "--bench-dir", str(a.bench_dir),
          "--json", str(out)], f"seepdem {name} ({threads} threads, {model}, skin {skin})")
    res = json.loads(out.read_text())[name]
    return [r["pps"] for r in res["runs"]], res


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0],
                                 formatter_class=argparse.RawDescriptionHelpFormatter,
                                 epilog=__doc__.split("\n", 1)[1])
    ap.add_argument("specimens", nargs="*", default=SPECIMENS)
    ap.add_argument("--bench-dir", type=Path, default=DEFAULT_BENCH_DIR)
    ap.add_argument("--rounds", type=int, default=2, help="times each run is repeated, alternating (default 2)")
    ap.add_argument("--ranks", type=int, default=2, help="LIGGGHTS MPI ranks (default 2)")
    ap.add_argument("--threads", type=int, default=2, help="seepdem threads (default 2)")
    ap.add_argument("--models", default="linear,rrlinear", help="seepdem contact models, comma-separated "
                    "(linear, rrlinear, pbond; default linear,rrlinear)")
    ap.add_argument("--skins", default="deck,auto", help="seepdem skins, comma-separated: deck (0.5 mm, as the "
                    "LIGGGHTS decks) and auto (the automatic skin); default deck,auto")
    ap.add_argument("--scaling", action="store_true", help="also 1 LIGGGHTS rank and 1 seepdem thread (linear)")
    ap.add_argument("--nwarm", type=int, default=500)
    ap.add_argument("--nsteps", type=int, default=3000)
    ap.add_argument("--json", type=Path)
    a = ap.parse_args(argv)
    models = [m.strip() for m in a.models.split(",") if m.strip()]
    bad = [m for m in models if m not in ("linear", "rrlinear", "pbond")]
    if bad or not models:
        ap.error(f"--models {a.models!r}: a comma-separated list of linear, rrlinear, pbond")
    skins = [k.strip() for k in a.skins.split(",") if k.strip()]
    if not skins or any(k not in ("deck", "auto") for k in skins):
        ap.error(f"--skins {a.skins!r}: a comma-separated list of deck, auto")
    if a.rounds < 1 or a.ranks < 1 or a.threads < 1 or a.nsteps < 1 or a.nwarm < 0:
        ap.error("need --rounds, --ranks, --threads, --nsteps >= 1 and --nwarm >= 0")
    a.bench_dir = a.bench_dir.resolve()
    missing = [n for n in a.specimens if not (a.bench_dir / f"{n}.txt").is_file()]
    if missing:
        ap.error(f"specimen(s) {' '.join(missing)} not found in {a.bench_dir} (use --bench-dir)")

    # what runs, per specimen: (label, callable)
    runs = [(f"LIGGGHTS {a.ranks}r", lambda n, t: liggghts(n, a.ranks, a, t))]
    tag = {"deck": "", "auto": " auto"}   # run labels: "seepdem 2t linear", "seepdem 2t linear auto"
    runs += [(f"seepdem {a.threads}t {m}{tag[k]}", lambda n, t, m=m, k=k: seepdem(n, a.threads, m, a, t, k)[0])
             for k in skins for m in models]
    if a.scaling:
        runs += [("LIGGGHTS 1r", lambda n, t: liggghts(n, 1, a, t))]
        runs += [(f"seepdem 1t linear{tag[k]}", lambda n, t, k=k: seepdem(n, 1, "linear", a, t, k)[0]) for k in skins]
    pps: dict[str, dict[str, list[float]]] = {n: {lab: [] for lab, _ in runs} for n in a.specimens}
    lat: dict[str, dict[str, list[float]]] = {n: {lab: [] for lab, _ in runs} for n in a.specimens}
    print(f"{'round':>5s} {'specimen':14s} {'run':27s} {'p-steps/s (A, B)':>24s} {'core-core ns':>12s}", flush=True)
    with tempfile.TemporaryDirectory(prefix="side_by_side_") as td:
        tmp = Path(td)
        for k in range(a.rounds):
            for name in a.specimens:
                for lab, fn in runs:
                    ns = cross_core_ns()
                    vals = fn(name, tmp)
                    pps[name][lab] += vals
                    lat[name][lab] += [ns] * len(vals)
                    print(f"{k + 1:5d} {name:14s} {lab:27s} {', '.join(f'{v:.3e}' for v in vals):>24s} {ns:12.0f}",
                          flush=True)

    med = {n: {lab: statistics.median(v) for lab, v in d.items()} for n, d in pps.items()}
    best = {n: {lab: max(v) for lab, v in d.items()} for n, d in pps.items()}
    lg = f"LIGGGHTS {a.ranks}r"
    print(f"\nmedians over {a.rounds} round(s), windows A and B ({time.strftime('%Y-%m-%d %H:%M')}, "
          f"{os.cpu_count()} CPUs)")
    print(f"{'specimen':14s} {'run':27s} {'p-steps/s':>10s} {'/ LIGGGHTS':>10s} {'target':>7s}"
          f" {'best':>10s} {'/ LIGGGHTS':>10s}")
    summary = {}
    for name in a.specimens:
        s = {"pps": med[name], "best": best[name], "ratio": {}, "ratio_best": {}}
        for lab, _ in runs:
            ratio = med[name][lab] / med[name][lg]
            rbest = best[name][lab] / best[name][lg]
            tgt = ""
            for k in skins:
                if lab == f"seepdem {a.threads}t linear{tag[k]}":
                    tgt = f">= {TARGET.get(name, 1.0):.1f}"
                    s["ratio"][f"seepdem / LIGGGHTS{tag[k]}"] = ratio
                    s["ratio_best"][f"seepdem / LIGGGHTS{tag[k]}"] = rbest
            print(f"{name:14s} {lab:27s} {med[name][lab]:10.3e} {ratio:10.2f} {tgt:>7s}"
                  f" {best[name][lab]:10.3e} {rbest:10.2f}")
        for k in skins:
            lin = f"seepdem {a.threads}t linear{tag[k]}"
            if lin not in med[name]:
                continue
            for m in models:
                if m != "linear":
                    slow = med[name][lin] / med[name][f"seepdem {a.threads}t {m}{tag[k]}"]
                    s["ratio"][f"{m} slowdown{tag[k]}"] = slow
                    print(f"{name:14s} {m + ' / linear time' + tag[k]:27s} {slow:10.2f}x {'':10s} "
                          f"{'<= %.2f' % ROLLING_MAX if m == 'rrlinear' else '':>7s}")
            if a.scaling:
                sp = med[name][lin] / med[name][f"seepdem 1t linear{tag[k]}"]
                lsp = med[name][lg] / med[name]["LIGGGHTS 1r"]
                bsp = best[name][lin] / best[name][f"seepdem 1t linear{tag[k]}"]
                blsp = best[name][lg] / best[name]["LIGGGHTS 1r"]
                s["ratio"][f"seepdem threads speed-up{tag[k]}"] = sp
                s["ratio"]["LIGGGHTS ranks speed-up"] = lsp
                s["ratio_best"][f"seepdem threads speed-up{tag[k]}"] = bsp
                s["ratio_best"]["LIGGGHTS ranks speed-up"] = blsp
                print(f"{name:14s} {'1 -> %d threads' % a.threads + tag[k]:27s} {sp:10.2f}x {'':10s} "
                      f"{'>= %.1f' % THREADS_AIM:>7s}   (LIGGGHTS 1 -> {a.ranks} ranks {lsp:.2f}x; "
                      f"best windows {bsp:.2f}x, LIGGGHTS {blsp:.2f}x)")
        summary[name] = s
    # the same medians, split by where the host had the vCPUs when each run started
    print(f"\nby placement (cross-core latency before the run: near < {NEAR_NS:.0f} ns <= far; "
          f"ratios to LIGGGHTS' median over all windows)")
    print(f"{'specimen':14s} {'run':27s} {'near':>10s} {'/ LIGGGHTS':>10s} {'runs':>5s} {'far':>10s} {'/ LIGGGHTS':>10s} {'runs':>5s}")
    for name in a.specimens:
        split = {}
        for lab, _ in runs:
            v, ns = pps[name][lab], lat[name][lab]
            split[lab] = {"near": [x for x, q in zip(v, ns) if q < NEAR_NS],
                          "far": [x for x, q in zip(v, ns) if q >= NEAR_NS]}
        cells, out = [], {}
        for lab, _ in runs:
            row = []
            for where in ("near", "far"):
                got = split[lab][where]
                m = statistics.median(got) if got else float("nan")
                r = m / med[name][lg] if got else float("nan")
                out.setdefault(where, {})[lab] = {"pps": m, "ratio": r, "windows": len(got)}
                row += [f"{m:10.3e}", f"{r:10.2f}", f"{len(got) // 2:5d}"]
            cells.append(f"{name:14s} {lab:27s} " + " ".join(row))
        print("\n".join(cells))
        summary[name]["by_placement"] = out
    if a.json:
        a.json.write_text(json.dumps({"specimens": summary, "runs": pps, "core_latency_ns": lat,
                                      "rounds": a.rounds, "nsteps": a.nsteps,
                                      "nwarm": a.nwarm, "time": time.strftime("%Y-%m-%dT%H:%M:%S")}, indent=1))
        print(f"wrote {a.json}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
