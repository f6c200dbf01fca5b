#!/usr/bin/env python3
"""Run time and particle-steps per second of every shipped case on this machine (issue 7's
report; printed, never asserted by tests).

Each case runs through ``seepdem run`` in a subprocess with its own output folder. Cases that
take hours (goaf_reservoir, goaf_field) run for a capped number of steps (``--cap``), which
gives their speed but not their full run time; the table says which. For a simulation case the
table shows the set-up time (specimen generation included), the cycling time, the steps, the
balls and the particle-steps per second of the cycling (balls x steps / cycling time), and,
at the run's end, the ball-ball contacts per ball, the engine's bytes per ball and the process's
peak resident set per ball (the run sidecar's ``performance``; the peak includes the interpreter,
the specimen's generation and, in a coupled case, the flow solver). For a validation case it
shows the wall time only.

    python benchmarks/case_times.py [--threads 2] [--cap 2000] [--only goaf_quick,inrush] [--json F]
    python benchmarks/case_times.py --only goaf_field --scaling   # and again with 1 thread

With ``--scaling`` every simulation case runs a second time with one thread, right after, and
the table adds the 1 -> ``--threads`` speed-up of its cycling (particle-steps per second).
"""
from __future__ import annotations

import argparse
import json
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
#: cases run for a capped number of steps (hours in full)
CAPPED = ("goaf_reservoir", "goaf_field")


def run_one(path: Path, out: Path, threads: int, cap: int) -> dict:
    args = [sys.executable, "-m", "seepdem.cli", "run", str(path), "--out", str(out), "--threads", str(threads),
            "--quiet"]
    capped = path.stem in CAPPED
    if capped:
        args += ["--set", f"run.steps={cap}", "--set", "output.vtk_interval=0", "--set", "output.checkpoint_interval=0"]
    t0 = time.perf_counter()
    r = subprocess.run(args, capture_output=True, text=True)
    wall = time.perf_counter() - t0
    row = {"case": str(path.relative_to(ROOT)), "wall_s": wall, "rc": r.returncode, "capped": capped}
    if "[validation]" in path.read_text():
        row["kind"] = "validation"
        return row
    sidecars = [p for p in out.glob("*.json") if p.name != "sweep.json"]
    if not sidecars:
        row["error"] = r.stderr.strip().splitlines()[-1] if r.stderr.strip() else "no sidecar"
        return row
    meta = json.loads(sidecars[0].read_text())
    cyc = meta["wall_seconds"]
    row.update(kind="simulation", balls=meta["balls"], steps=meta["steps"], setup_s=meta["setup_seconds"],
               cycling_s=cyc, pps=meta["balls"] * meta["steps"] / cyc if cyc > 0 else float("nan"),
               converged=meta.get("converged"))
    perf = meta.get("performance") or {}   # (the run's end: contacts, engine bytes, peak RSS per ball)
    row.update({k: perf.get(k) for k in ("contacts_per_ball", "pairs_per_ball", "engine_bytes_per_ball",
                                         "peak_rss_bytes", "peak_rss_bytes_per_ball")})
    return row


def _fig(v, fmt: str) -> str:
    return "-" if v is None else format(v, fmt)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--threads", type=int, default=2)
    ap.add_argument("--cap", type=int, default=2000, help="steps of the capped cases (default 2000)")
    ap.add_argument("--only", default=None, help="comma-separated case names (file stems)")
    ap.add_argument("--scaling", action="store_true",
                    help="run every simulation case again with 1 thread and print the speed-up")
    ap.add_argument("--json", default=None)
    a = ap.parse_args(argv)
    if a.threads < 1 or a.cap < 1:
        ap.error(f"--threads {a.threads} / --cap {a.cap}: both must be >= 1")
    if a.scaling and a.threads == 1:
        ap.error("--scaling compares 1 thread with --threads: give --threads 2 or more")
    cases = sorted((ROOT / "cases").rglob("*.toml"))
    if a.only:
        want = set(a.only.split(","))
        cases = [p for p in cases if p.stem in want]
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        for p in cases:
            row = run_one(p, Path(tmp) / p.stem, a.threads, a.cap)
            rows.append(row)
            if row.get("kind") == "simulation":
                print(f"{row['case']:45s} rc {row['rc']}  wall {row['wall_s']:8.1f} s  setup {row['setup_s']:7.1f} s  "
                      f"{row['balls']:7d} balls x {row['steps']:7d} steps{' (capped)' if row['capped'] else ''}  "
                      f"{row['pps']:.3e} particle-steps/s  contacts/p {_fig(row['contacts_per_ball'], '.2f')}  "
                      f"bytes/p {_fig(row['engine_bytes_per_ball'], '.1f')}  "
                      f"peak RSS {_fig(row['peak_rss_bytes'] and row['peak_rss_bytes'] / 2**20, '.0f')} MB "
                      f"({_fig(row['peak_rss_bytes_per_ball'], '.0f')} B/p)", flush=True)
                if a.scaling:
                    one = run_one(p, Path(tmp) / f"{p.stem}.1t", 1, a.cap)
                    row["one_thread"] = one
                    if one.get("kind") == "simulation" and one["pps"] > 0:
                        row["speedup"] = row["pps"] / one["pps"]
                        print(f"{'':45s} 1 thread: {one['pps']:.3e} particle-steps/s, 1 -> {a.threads} threads "
                              f"{row['speedup']:.2f} x", flush=True)
                    else:
                        print(f"{'':45s} 1 thread: rc {one['rc']} {one.get('error', '')}", flush=True)
            else:
                print(f"{row['case']:45s} rc {row['rc']}  wall {row['wall_s']:8.1f} s  {row.get('kind', '')} "
                      f"{row.get('error', '')}", flush=True)
    if a.json:
        Path(a.json).write_text(json.dumps({"threads": a.threads, "cap": a.cap, "rows": rows}, indent=2))
    return 0 if all(r["rc"] == 0 and r.get("one_thread", {}).get("rc", 0) == 0 for r in rows) else 1


if __name__ == "__main__":
    raise SystemExit(main())
