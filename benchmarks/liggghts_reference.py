#!/usr/bin/env python3
"""Run the LIGGGHTS 3.8 reference throughput benchmarks (shared/bench) and report particle-steps/s.

For every specimen named on the command line (default: goaf_settled mono_settled goaf) this
  1. writes the LIGGGHTS data file and deck into a temporary directory with
     shared/bench/make_liggghts_inputs.py (OUT=<tmpdir>),
  2. runs, --repeat times,
       mpirun --allow-run-as-root --oversubscribe -np RANKS liggghts -in in.NAME
           -var nwarm NWARM -var nsteps NSTEPS -var outpre x -log log -screen none
  3. parses the 'Loop time of T on P procs for S steps with A atoms' lines of the log.
     The deck issues three 'run' commands: warm-up (untimed), A and B. Only A and B are used;
     each gives atoms*steps/T particle-steps/s, and the reported figure is the median over
     all timed runs (A and B of every repeat).

Example (2 ranks, defaults as in shared/bench/README.md):
    python3 benchmarks/liggghts_reference.py --json /tmp/liggghts.json
    python3 benchmarks/liggghts_reference.py goaf_settled --ranks 1 --repeat 3

Numbers are only meaningful on an otherwise idle machine (anything else on the cores roughly
halves them); run LIGGGHTS and seepdem in the same sitting and compare ratios.
Needs: python3 + numpy (for make_liggghts_inputs.py), Debian packages liggghts and openmpi-bin.
"""
import argparse
import json
import os
import re
import shutil
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

DEFAULT_SPECIMENS = ['goaf_settled', 'mono_settled', 'goaf']
DEFAULT_BENCH_DIR = Path(__file__).resolve().parents[1].parent / 'shared' / 'bench'

# LIGGGHTS 3.8 prints e.g.
#   Loop time of 1.00222 on 2 procs for 500 steps with 21584 atoms, finish time Sun Dec 13 ...
# (the ', finish time ...' suffix is LIGGGHTS-specific; plain LAMMPS ends after 'atoms').
LOOP_RE = re.compile(r'^Loop time of\s+(\S+)\s+on\s+(\d+)\s+procs(?:\s+\(\d+\s+OpenMP threads\))?'
                     r'\s+for\s+(\d+)\s+steps\s+with\s+(\d+)\s+atoms')
THERMO_HDR_RE = re.compile(r'^\s*Step\s+Atoms\b.*\bzsum\b')


def parse_log(text):
    """Return a list of dicts, one per 'Loop time' line, in order.

    Each dict: loop_s, procs, steps, atoms, and contacts (the last 'zsum' thermo value printed
    before that Loop time line, i.e. the number of contacts counted by compute contact/atom at
    the end of the run; None if not found)."""
    runs = []
    zcol = None
    last_z = None
    for line in text.splitlines():
        m = LOOP_RE.match(line)
        if m:
            runs.append(dict(loop_s=float(m.group(1)), procs=int(m.group(2)),
                             steps=int(m.group(3)), atoms=int(m.group(4)), contacts=last_z))
            zcol = None
            last_z = None
            continue
        if THERMO_HDR_RE.match(line):
            zcol = line.split().index('zsum')
            continue
        if zcol is not None:
            f = line.split()
            if len(f) > zcol:
                try:
                    int(f[0])
                    last_z = float(f[zcol])
                except ValueError:
                    pass
    return runs


def need_tools():
    missing = [t for t in ('liggghts', 'mpirun') if shutil.which(t) is None]
    if missing:
        print('error: %s not found on PATH. Install LIGGGHTS 3.8 and Open MPI with\n'
              '    apt-get install liggghts openmpi-bin' % ' and '.join(missing), file=sys.stderr)
        sys.exit(2)


def make_deck(bench_dir, name, workdir):
    script = bench_dir / 'make_liggghts_inputs.py'
    if not script.is_file():
        sys.exit('error: %s not found (use --bench-dir)' % script)
    if not (bench_dir / (name + '.txt')).is_file():
        sys.exit('error: specimen %s not found in %s' % (name, bench_dir))
    env = dict(os.environ, OUT=str(workdir))
    r = subprocess.run([sys.executable, str(script), name], cwd=str(workdir), env=env,
                       stdout=subprocess.PIPE, stderr=subprocess.STDOUT, universal_newlines=True)
    if r.returncode != 0:
        sys.exit('error: make_liggghts_inputs.py %s failed:\n%s' % (name, r.stdout))


def run_once(name, workdir, args):
    log = workdir / 'log'
    if log.exists():
        log.unlink()
    cmd = ['mpirun', '--allow-run-as-root', '--oversubscribe', '-np', str(args.ranks),
           'liggghts', '-in', 'in.' + name, '-var', 'nwarm', str(args.nwarm),
           '-var', 'nsteps', str(args.nsteps), '-var', 'outpre', 'x', '-log', 'log', '-screen', 'none']
    t0 = time.time()
    r = subprocess.run(cmd, cwd=str(workdir), stdout=subprocess.PIPE, stderr=subprocess.STDOUT,
                       universal_newlines=True, timeout=args.timeout)
    wall = time.time() - t0
    text = log.read_text(errors='replace') if log.exists() else ''
    runs = parse_log(text)
    if r.returncode != 0 or len(runs) < 3:
        tail = '\n'.join(text.splitlines()[-25:])
        raise RuntimeError('%s: mpirun exited %d with %d Loop time lines (need 3)\n'
                           'command: %s\n--- mpirun output ---\n%s\n--- log tail ---\n%s'
                           % (name, r.returncode, len(runs), ' '.join(cmd), r.stdout[-3000:], tail))
    warnings = sum(1 for l in text.splitlines() if l.startswith('WARNING'))
    return runs, wall, warnings


def main():
    ap = argparse.ArgumentParser(description=__doc__.split('\n')[0],
                                 formatter_class=argparse.RawDescriptionHelpFormatter,
                                 epilog=__doc__.split('\n', 1)[1])
    ap.add_argument('specimens', nargs='*', default=DEFAULT_SPECIMENS,
                    help='specimen names in the bench dir (default: %s)' % ' '.join(DEFAULT_SPECIMENS))
    ap.add_argument('--bench-dir', type=Path, default=DEFAULT_BENCH_DIR,
                    help='directory with the specimens and make_liggghts_inputs.py (default: %(default)s)')
    ap.add_argument('--ranks', type=int, default=2, help='MPI ranks (default 2)')
    ap.add_argument('--nwarm', type=int, default=500, help='untimed warm-up steps (default 500)')
    ap.add_argument('--nsteps', type=int, default=3000, help='steps in each timed run A and B (default 3000)')
    ap.add_argument('--repeat', type=int, default=1, help='LIGGGHTS invocations per specimen (default 1)')
    ap.add_argument('--json', metavar='FILE', help='write results as JSON to FILE')
    ap.add_argument('--keep', action='store_true', help='keep the temporary run directories')
    ap.add_argument('--timeout', type=float, default=3600, help='seconds per LIGGGHTS invocation (default 3600)')
    args = ap.parse_args()

    if args.nsteps <= 0 or args.nwarm < 0 or args.ranks < 1 or args.repeat < 1:
        ap.error('need --nsteps > 0, --nwarm >= 0, --ranks >= 1, --repeat >= 1')
    need_tools()
    bench_dir = args.bench_dir.resolve()
    if not (bench_dir / 'make_liggghts_inputs.py').is_file():
        sys.exit('error: %s/make_liggghts_inputs.py not found (use --bench-dir)' % bench_dir)
    bad = [n for n in args.specimens if not (bench_dir / (n + '.txt')).is_file()]
    if bad:
        sys.exit('error: specimen(s) %s not found in %s' % (' '.join(bad), bench_dir))
    root = Path(tempfile.mkdtemp(prefix='liggghts_ref_'))
    results = {}
    failed = False
    try:
        hdr = '%-14s %7s %5s %6s %3s %10s %12s' % ('specimen', 'atoms', 'ranks', 'steps', 'run', 'loop_s', 'p-steps/s')
        print(hdr)
        for name in args.specimens:
            wd = root / name
            wd.mkdir()
            make_deck(bench_dir, name, wd)
            runs_out = []
            atoms = None
            try:
                for rep in range(args.repeat):
                    runs, wall, nwarn = run_once(name, wd, args)
                    warm, timed = runs[0], runs[1:3]
                    for label, rr in zip('AB', timed):
                        atoms = rr['atoms']
                        psps = rr['atoms'] * rr['steps'] / rr['loop_s']
                        cps = rr['contacts'] / rr['atoms'] if rr['contacts'] is not None else None
                        runs_out.append(dict(repeat=rep, run=label, steps=rr['steps'], atoms=rr['atoms'],
                                             procs=rr['procs'], loop_s=rr['loop_s'],
                                             particle_steps_per_s=psps, contacts_per_atom_end=cps,
                                             warmup_loop_s=warm['loop_s'], wall_s=wall, log_warnings=nwarn))
                        print('%-14s %7d %5d %6d %3s %10.4g %12.4g' % (name, rr['atoms'], rr['procs'], rr['steps'],
                                                                       label, rr['loop_s'], psps), flush=True)
            except (RuntimeError, subprocess.TimeoutExpired) as e:
                print('error: %s' % e, file=sys.stderr)
                failed = True
                if not runs_out:
                    continue
            med = statistics.median(r['particle_steps_per_s'] for r in runs_out)
            results[name] = dict(particle_steps_per_s=med, atoms=atoms, ranks=args.ranks,
                                 nwarm=args.nwarm, nsteps=args.nsteps, repeat=args.repeat,
                                 code='LIGGGHTS 3.8', host_cpus=os.cpu_count(),
                                 loadavg_after=list(os.getloadavg()),
                                 time=time.strftime('%Y-%m-%dT%H:%M:%S'), runs=runs_out)
        print()
        print('%-14s %7s %5s %6s %-22s %-22s %12s' % ('specimen', 'atoms', 'ranks', 'steps', 'loop_s (A,B,...)',
                                                       'p-steps/s (A,B,...)', 'median'))
        for name, res in results.items():
            rs = res['runs']
            print('%-14s %7d %5d %6d %-22s %-22s %12.4g' % (
                name, res['atoms'], res['ranks'], args.nsteps,
                ','.join('%.4g' % r['loop_s'] for r in rs),
                ','.join('%.3g' % r['particle_steps_per_s'] for r in rs),
                res['particle_steps_per_s']))
        if args.json:
            # top level keys are specimen names only; run conditions go inside each entry
            Path(args.json).write_text(json.dumps(results, indent=2) + '\n')
            print('wrote %s' % args.json)
    finally:
        if args.keep:
            print('run directories kept in %s' % root)
        else:
            shutil.rmtree(str(root), ignore_errors=True)
    return 1 if failed else 0


if __name__ == '__main__':
    sys.exit(main())
