"""Parameter sweeps: one run of a case for every combination of parameter values, in parallel.

``run_sweep(case_path, {"servos.0.stress": [1e6, 2e6, 3e6]}, out_dir)`` (``seepdem sweep``)
runs the cartesian product of the values. Each combination is the case with those overrides,
addressed as ``seepdem run --set`` addresses them (:func:`seepdem.io.case.apply_override`):
``section.key`` for a table, ``servos.0.stress`` for entry 0 of an array of tables,
``groups.small.fraction`` for a named table. Every value and combination is validated with
``load_case`` before anything runs. A key or value that the case refuses is a
:class:`SweepError`: one line naming the key, the value and what is allowed.

Where the runs go (``scheduler``, ``workers``):

- default: a local Dask cluster (``distributed.LocalCluster``), one process per worker,
  ``workers`` (default: cores // ``threads_per_run``) workers, one task at a time each;
- ``scheduler="tcp://host:8786"`` (or a scheduler file ``*.json``): an existing Dask scheduler.
  ``out_dir`` must then be a folder that every worker can write (a shared file system);
- ``workers=0`` or ``scheduler="synchronous"``: one run after the other in this process, without
  Dask (for tests, debugging, or a machine without the ``sweep`` extra).

The worker processes of the local cluster start with ``SEEPDEM_BIND=0`` (and OpenMP pinning
off) and ``SEEPDEM_NUM_THREADS`` = ``threads_per_run``, set before they import seepdem: several
pinned seepdem processes on one machine would pile their threads onto the same cores. Workers
of a remote scheduler must be started that way (``SEEPDEM_BIND=0 dask worker ...``); a run
on a pinned worker is recorded with a warning.

What gets written into ``out_dir``:

- one folder per run, ``run_<index>_<key>=<value>[_<key>=<value>...]`` (characters other than
  letters, digits and ``._=+,-`` become ``-``), holding what ``seepdem run`` writes;
- ``sweep.json``: the sweep (case, parameters, fixed overrides) and every run (its parameters,
  folder, status ``done`` / ``failed`` / ``interrupted`` / ``pending``, action ``fresh`` /
  ``resumed`` / ``skipped``, error, wall time, start and end), rewritten as each run ends;
- ``summary.csv``: a row per run (parameters, status, steps, simulated time, wall seconds,
  converged, the last value of every time-series column, ``<wall position>.change`` for a
  servo wall's displacement, and the error);
- ``plots/*.png``: the final values of the standard quantities (displacement per group, roof
  displacement, wall stress, mass lost, porosity, fluid pressure drop, steps) against the first
  swept parameter; one line per quantity, or, with more parameters, one panel per quantity and
  one line per value of the others. A plot whose columns are absent is skipped.

Resume (the default, ``resume=True``): re-running into the same ``out_dir`` skips every run whose
sidecar says ``complete`` for the same resolved case, resumes (``io.runner.resume_run``) every run
that left a ``checkpoint.pkl``, and runs the others from scratch. ``resume=False`` runs them all
from scratch.

A failing run (a value that fails at build or run time, a divergence, an exception) is recorded
with its parameters and error and does not stop the others.
"""
from __future__ import annotations

import contextlib
import csv
import datetime as _dt
import hashlib
import itertools
import json
import math
import os
import re
import socket
import sys
import time
import tomllib
from collections.abc import Mapping, Sequence
from pathlib import Path

__all__ = ["SUMMARY_CSV", "SWEEP_JSON", "SweepError", "parse_param", "plan_runs", "plot_sweep", "run_sweep",
           "write_summary"]

#: the record of a sweep inside its output folder
SWEEP_JSON = "sweep.json"
#: the table of results, a row per run
SUMMARY_CSV = "summary.csv"
#: folder of the comparison plots
PLOTS_DIR = "plots"
#: longest run-folder name before the parameter part is shortened (with a hash)
MAX_NAME = 120

_SAFE = re.compile(r"[^A-Za-z0-9._=+,-]")
#: the keys that say how long a run is; setting one replaces the others (io.case.apply_override)
_RUN_MODES = ("run.steps", "run.time", "run.until")


class SweepError(ValueError):
    """Bad sweep input; the message is one line naming the key, the value and what is allowed."""

    def __init__(self, msg: str):
        super().__init__(" ".join(str(msg).split()))


# ---------------------------------------------------------------------------- parameters
def _split_values(text: str) -> list[str]:
    """Split at the commas outside brackets and quotes: ``1,2,[0,0,1],"a,b"``."""
    out, depth, quote, cur = [], 0, None, []
    for ch in text:
        if quote:
            quote = None if ch == quote else quote
        elif ch in "\"'":
            quote = ch
        elif ch in "[{":
            depth += 1
        elif ch in "]}":
            depth -= 1
        elif ch == "," and depth == 0:
            out.append("".join(cur).strip())
            cur = []
            continue
        cur.append(ch)
    out.append("".join(cur).strip())
    return out


def parse_param(text: str) -> tuple[str, list[str]]:
    """``"servos.0.stress=1e6,2e6"`` -> ``("servos.0.stress", ["1e6", "2e6"])`` (``--param``)."""
    if "=" not in text:
        raise SweepError(f"--param {text!r}: expected KEY=V1,V2,..., e.g. servos.0.stress=1e6,2e6,3e6")
    key, values = text.split("=", 1)
    key = key.strip()
    if not key:
        raise SweepError(f"--param {text!r}: no key before '=', e.g. servos.0.stress=1e6,2e6,3e6")
    vals = _split_values(values)
    if any(v == "" for v in vals):
        raise SweepError(f"--param {text!r}: an empty value; give values separated by commas, e.g. {key}=1,2,3")
    return key, vals


def _parse_value(text: str):
    """A value as ``--set`` reads it: TOML, else the text itself."""
    try:
        return tomllib.loads(f"v = {text}")["v"]
    except tomllib.TOMLDecodeError:
        return text


def _value_text(v) -> str:
    """The ``--set`` text of a value given from Python (exact: floats in repr form)."""
    if isinstance(v, str):
        return v
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, (int, float)):
        return repr(v)
    if hasattr(v, "item"):                 # numpy scalars
        return _value_text(v.item())
    return json.dumps(v)


def _compact(v: float) -> str:
    s = f"{v:.6g}"
    return re.sub(r"e([+-])0*(\d)", lambda mt: f"e{'-' if mt[1] == '-' else ''}{mt[2]}", s)


def _label(v, text: str) -> str:
    """Short text of a value for a folder name: the text as the user typed it, numbers given from
    Python in a compact form (2e6, 0.001), lists as their entries joined by commas."""
    parsed = _parse_value(text)
    if isinstance(parsed, list):
        return ",".join(_compact(x) if isinstance(x, float) else str(x) for x in parsed)
    if isinstance(v, float):
        return _compact(v)
    return text


def _run_name(index: int, labels: Sequence[tuple[str, str]]) -> str:
    body = _SAFE.sub("-", "_".join(f"{k}={v}" for k, v in labels))
    if len(body) > MAX_NAME:
        digest = hashlib.sha1(body.encode()).hexdigest()[:8]
        body = f"{body[:MAX_NAME - 9]}-{digest}"
    return f"run_{index:03d}_{body}"


def _case_error_text(exc) -> str:
    msg = " ".join(str(exc).split())
    return msg.removeprefix("--set ")


def plan_runs(case_path, params: Mapping[str, Sequence], overrides: Sequence[str] = ()) -> list[dict]:
    """The runs of a sweep, validated: a list of {index, name, params {key: value}, texts
    {key: override text}, overrides [fixed ... swept "key=value"], case (resolved), warnings}.
    Raises :class:`SweepError` naming the key and value that the case refuses."""
    from .io.case import CaseError, load_case

    if not isinstance(params, Mapping) or not params:
        raise SweepError("--param: give at least one KEY=V1,V2,..., e.g. servos.0.stress=1e6,2e6,3e6")
    overrides = [str(o) for o in overrides]
    fixed_keys = {o.split("=", 1)[0].strip() for o in overrides}
    keys = list(params)
    texts: dict[str, list[str]] = {}
    values: dict[str, list] = {}
    for key in keys:
        vals = params[key]
        if isinstance(vals, (str, bytes)) or not isinstance(vals, Sequence) or len(vals) == 0:
            raise SweepError(f"--param {key} = {vals!r}: expected a list of one or more values")
        if key in fixed_keys:
            raise SweepError(f"--param {key}: also given in --set; give each key in one place")
        ts = [_value_text(v) for v in vals]
        vs = [_parse_value(t) for t in ts]
        seen = set()
        for t, v in zip(ts, vs):
            ident = json.dumps(v, sort_keys=True, default=str)
            if ident in seen:
                raise SweepError(f"--param {key}={t}: the value is repeated; give each value once")
            seen.add(ident)
        texts[key], values[key] = ts, vs
    modes = [k for k in keys if k in _RUN_MODES]
    if len(modes) > 1:
        raise SweepError(f"--param {modes[0]} and {modes[1]}: a run has one of {', '.join(_RUN_MODES)}; sweep "
                         f"one of them")
    try:
        load_case(case_path, overrides=overrides)
    except CaseError as exc:
        raise SweepError(_case_error_text(exc)) from None
    # each value on its own first, so that an error names the one value that the case refuses
    for key in keys:
        for t in texts[key]:
            try:
                load_case(case_path, overrides=[*overrides, f"{key}={t}"])
            except CaseError as exc:
                raise SweepError(f"--param {key}={t}: {_case_error_text(exc)}") from None
    runs = []
    for index, combo in enumerate(itertools.product(*(range(len(texts[k])) for k in keys))):
        chosen = [(k, texts[k][i]) for k, i in zip(keys, combo)]
        sets = [*overrides, *(f"{k}={t}" for k, t in chosen)]
        try:
            case, warnings = load_case(case_path, overrides=sets)
        except CaseError as exc:
            raise SweepError(f"--param {', '.join(f'{k}={t}' for k, t in chosen)}: "
                             f"{_case_error_text(exc)}") from None
        labels = [(k, _label(params[k][i], texts[k][i])) for k, i in zip(keys, combo)]
        runs.append({"index": index, "name": _run_name(index, labels),
                     "params": {k: values[k][i] for k, i in zip(keys, combo)},
                     "texts": dict(chosen), "overrides": sets, "case": case, "warnings": warnings})
    return runs


# ---------------------------------------------------------------------------- one run (on a worker)
def _now() -> str:
    return _dt.datetime.now(_dt.UTC).isoformat(timespec="milliseconds")


def _one_line(exc: BaseException) -> str:
    return f"{type(exc).__name__}: {' '.join(str(exc).split())}"


def _execute(job: dict) -> dict:
    """Run (or resume) one run of a sweep; never raises for a failing run (the error goes into the
    returned record), except KeyboardInterrupt. Runs on a Dask worker or in-process."""
    threads = job["threads"]
    if job["parallel"]:                         # a worker process (in-process runs leave the environment alone)
        os.environ["SEEPDEM_NUM_THREADS"] = str(threads)
        _unpin_this_thread()
    from .io.case import run_case
    from .io.runner import CHECKPOINT, Diverged, Interrupted, resume_run

    folder = Path(job["folder"])
    rec = {"status": "failed", "error": None, "started": _now(), "finished": None,
           "worker": {"host": socket.gethostname(), "pid": os.getpid(),
                      "SEEPDEM_BIND": os.environ.get("SEEPDEM_BIND"),
                      "OMP_PROC_BIND": os.environ.get("OMP_PROC_BIND"), "threads": threads,
                      "cores": _thread_cores()},
           "warnings": []}
    if os.environ.get("OMP_PROC_BIND") == "true" and job["parallel"]:
        rec["warnings"].append("this worker pins its threads to cores (OMP_PROC_BIND=true): runs sharing the "
                               "machine slow each other down; start the workers with SEEPDEM_BIND=0")
    t0 = time.perf_counter()
    try:
        if job["action"] == "resumed":
            s = resume_run(folder, threads=threads, quiet=True)
        else:
            ck = folder / CHECKPOINT
            if ck.exists():
                ck.unlink()                     # a stale checkpoint of another case
            s = run_case(job["case"], folder, threads=threads, quiet=True)
        rec.update(status="done", steps=s["steps"], time=s["time"], converged=s["converged"],
                   run_wall_seconds=s["wall_seconds"])
    except Interrupted as exc:
        rec.update(status="interrupted", error=_one_line(exc))
    except Diverged as exc:
        rec.update(error=f"diverged: {' '.join(str(exc).split())}")
    except KeyboardInterrupt:
        raise
    except Exception as exc:                    # noqa: BLE001 - a failing run must not stop the sweep
        rec.update(error=_one_line(exc))
    rec["wall_seconds"] = time.perf_counter() - t0
    rec["finished"] = _now()
    return rec


# ---------------------------------------------------------------------------- resume
def _normal(obj):
    from .io.timeseries import _json_default
    return json.loads(json.dumps(obj, sort_keys=True, default=_json_default))


def _sidecar(folder: Path, case: dict) -> Path:
    return (folder / case["output"]["timeseries"]).with_suffix(".json")


def _prior(folder: Path, case: dict) -> tuple[str, str | None]:
    """What to do with a run folder found on disk: (action, note), action one of skipped (the
    sidecar says complete for this very case), resumed (a checkpoint), fresh."""
    from .io.runner import CHECKPOINT
    from .io.timeseries import read_sidecar

    side = None
    if _sidecar(folder, case).is_file():
        try:
            side = read_sidecar(folder / case["output"]["timeseries"])     # checks the CSV against it
        except (ValueError, OSError):
            side = None
    same = side is not None and _normal(side.get("case")) == _normal(case)
    if same and side.get("complete"):
        return "skipped", "complete"
    if (folder / CHECKPOINT).is_file():
        if side is None or same:
            return "resumed", f"checkpoint at step {side.get('steps') if side else '?'}"
        return "fresh", "the checkpoint belongs to another case"
    if side is not None and not same:
        return "fresh", "the folder holds a run of another case"
    return "fresh", None


# ---------------------------------------------------------------------------- executors
def _cores() -> int:
    """The cores this process may use: its CPU mask when seepdem was imported, not the calling
    thread's mask now (libgomp pins a pinned process's main thread to one core, which made the
    default worker count 1)."""
    from . import _START_CPUS
    return len(_START_CPUS) or os.cpu_count() or 1


def _thread_cores() -> int:
    """The cores the calling thread may run on now (a worker's record: after unpinning)."""
    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:                      # pragma: no cover - not Linux
        return os.cpu_count() or 1


def _unpin_this_thread():
    """Give the calling thread, and the OpenMP threads it will start, every core of the machine.

    A process inherits the CPU mask of the thread that spawned it. ``seepdem sweep`` imports
    seepdem (OMP_PROC_BIND=true) and runs OpenMP regions before it starts the cluster, which
    pins its main thread to the first core; the workers it spawns then all ran on that one core
    (two 1-thread runs at 42 % of a core each, measured). Only for unpinned workers
    (``SEEPDEM_BIND=0``)."""
    if os.environ.get("SEEPDEM_BIND") != "0":
        return
    try:
        os.sched_setaffinity(0, range(os.cpu_count() or 1))
    except (AttributeError, OSError, ValueError):   # pragma: no cover - not Linux, or a restricted cpuset
        pass


@contextlib.contextmanager
def _worker_environ(threads: int):
    """The environment worker processes start with (they copy it when spawned): no thread pinning,
    ``threads`` OpenMP threads. Restored afterwards."""
    env = {"SEEPDEM_BIND": "0", "SEEPDEM_NUM_THREADS": str(threads), "OMP_NUM_THREADS": str(threads)}
    if os.environ.get("OMP_PROC_BIND") == "true":      # set by seepdem's own import in this process
        env["OMP_PROC_BIND"] = "false"
    old = {k: os.environ.get(k) for k in env}
    os.environ.update(env)
    try:
        yield env
    finally:
        for k, v in old.items():
            if v is None:
                os.environ.pop(k, None)
            else:
                os.environ[k] = v


def _import_distributed():
    try:
        import distributed
    except ImportError:
        raise SweepError("the Dask scheduler needs the packages dask and distributed: pip install "
                         "\"seepdem[sweep]\" (or run in-process with --workers 0)") from None
    return distributed


def _mode(scheduler, workers) -> str:
    if scheduler is None:
        return "serial" if workers == 0 else "local"
    if scheduler == "synchronous":
        if workers not in (None, 0):
            raise SweepError(f"--workers {workers}: applies to the local Dask cluster, not to --scheduler "
                             f"synchronous")
        return "serial"
    if not isinstance(scheduler, str) or not (
            "://" in scheduler or scheduler.endswith(".json") or re.fullmatch(r"[\w.-]+:\d+", scheduler)):
        raise SweepError(f"--scheduler {scheduler!r}: expected a Dask scheduler address (tcp://host:8786, "
                         f"host:8786), a scheduler file (*.json) or 'synchronous'")
    if workers is not None:
        raise SweepError(f"--workers {workers}: applies to the local Dask cluster; a remote scheduler has "
                         f"the workers it was given")
    return "remote"


def _run_jobs(jobs: list[dict], mode: str, scheduler, n_workers: int, threads: int):
    """Yield (job, record) as the runs finish."""
    if mode == "serial" or not jobs:
        for job in jobs:
            yield job, _execute(job)
        return
    distributed = _import_distributed()
    import logging

    with contextlib.ExitStack() as stack:
        if mode == "local":
            env = stack.enter_context(_worker_environ(threads))
            cluster = stack.enter_context(distributed.LocalCluster(
                n_workers=n_workers, threads_per_worker=1, processes=True, dashboard_address=None,
                # no memory limit: Dask's would restart a worker whose run outgrew its share, and
                # retry the run from scratch; a run too big for the machine fails as `seepdem run` would
                memory_limit=0, silence_logs=logging.ERROR, env=dict(env)))
            client = stack.enter_context(distributed.Client(cluster))
        else:
            try:
                if scheduler.endswith(".json"):
                    client = distributed.Client(scheduler_file=scheduler, timeout="10s")
                else:
                    client = distributed.Client(scheduler, timeout="10s")
            except (OSError, TimeoutError) as exc:
                raise RuntimeError(f"--scheduler {scheduler}: cannot connect ({' '.join(str(exc).split())})") \
                    from None
            stack.enter_context(client)
        futures = {client.submit(_execute, job, key=f"seepdem-sweep-{job['name']}-{time.time_ns()}",
                                 pure=False): job for job in jobs}
        try:
            for fut in distributed.as_completed(futures):
                job = futures[fut]
                try:
                    rec = fut.result()
                except Exception as exc:          # noqa: BLE001 - the worker died (segfault, memory)
                    rec = {"status": "failed", "error": f"the worker failed: {_one_line(exc)}", "started": None,
                           "finished": _now(), "wall_seconds": None, "warnings": []}
                yield job, rec
        except BaseException:
            for fut in futures:
                fut.cancel()
            raise


# ---------------------------------------------------------------------------- the sweep
def _write_json(path: Path, data: dict) -> None:
    from .io.timeseries import _json_default, atomic_write_text
    atomic_write_text(path, json.dumps(data, indent=1, default=_json_default) + "\n")


def _run_entry(run: dict, folder: Path) -> dict:
    return {"index": run["index"], "name": run["name"], "folder": str(folder), "params": run["params"],
            "overrides": run["overrides"], "status": "pending", "action": None, "note": None, "error": None,
            "started": None, "finished": None, "wall_seconds": None, "steps": None, "time": None,
            "converged": None, "timeseries": run["case"]["output"]["timeseries"], "warnings": []}


def run_sweep(case_path, params: Mapping[str, Sequence], out_dir, scheduler: str | None = None,
              workers: int | None = None, threads_per_run: int = 1, resume: bool = True, quiet: bool = False,
              overrides: Sequence[str] = (), plots: bool = True, log=None) -> dict:
    """Run the case ``case_path`` for every combination of ``params`` (module notes).

    Args:
        case_path: the case file (TOML).
        params: key -> list of values, keys as ``seepdem run --set`` addresses them
            (``servos.0.stress``); values as numbers, strings, or ``--set`` texts (``"1e6"``).
        out_dir: the sweep folder (run folders, sweep.json, summary.csv, plots/).
        scheduler: None (a local Dask cluster), a scheduler address or ``*.json`` scheduler
            file, or ``"synchronous"`` (in-process, no Dask).
        workers: local cluster size (default: cores // threads_per_run); 0: in-process.
        threads_per_run: OpenMP threads of each run.
        resume: skip complete runs and resume checkpointed ones found in ``out_dir``.
        quiet: no progress lines (a failed run is still reported on stderr).
        overrides: ``key=value`` applied to every run (``--set``).
        plots: draw the comparison plots (``plots/``).
        log: where progress lines go (default: stderr).

    Returns a summary dict: out_dir, runs (the records of sweep.json), counts (done, failed,
    interrupted, skipped, resumed), sweep_json, summary_csv, plots, wall_seconds.
    Raises :class:`SweepError` for bad input (before anything runs), and
    :class:`seepdem.io.runner.Interrupted` after Ctrl-C of an in-process sweep (rerun to resume).
    """
    from . import __version__

    if isinstance(threads_per_run, bool) or not isinstance(threads_per_run, int) or threads_per_run < 1:
        raise SweepError(f"--threads-per-run = {threads_per_run!r}: must be a whole number >= 1")
    if workers is not None and (isinstance(workers, bool) or not isinstance(workers, int) or workers < 0):
        raise SweepError(f"--workers = {workers!r}: must be a whole number >= 0 (0: in-process, one run at a "
                         f"time)")
    mode = _mode(scheduler, workers)
    if mode != "serial":
        _import_distributed()                   # before anything is written
    runs = plan_runs(case_path, params, overrides)
    say = (lambda s: None) if quiet else (log or (lambda s: print(s, file=sys.stderr, flush=True)))
    warn = log or (lambda s: print(s, file=sys.stderr, flush=True))
    out_dir = Path(out_dir).resolve()
    out_dir.mkdir(parents=True, exist_ok=True)
    n_workers = (workers if workers is not None else max(1, _cores() // threads_per_run)) if mode == "local" \
        else 0
    sweep_path = out_dir / SWEEP_JSON
    previous = {}
    if sweep_path.is_file():
        try:
            previous = {r["name"]: r for r in json.loads(sweep_path.read_text()).get("runs", [])}
        except (ValueError, KeyError, TypeError, AttributeError):
            previous = {}
    record = {"seepdem_version": __version__, "case": str(Path(case_path).resolve()),
              "case_name": runs[0]["case"]["case"]["name"],
              "params": {k: [_parse_value(_value_text(v)) for v in vs] for k, vs in params.items()},
              "overrides": list(overrides), "mode": mode, "scheduler": scheduler,
              "workers": n_workers, "threads_per_run": threads_per_run, "resume": bool(resume),
              "started": _now(), "finished": None, "runs": []}
    entries, jobs = [], []
    for run in runs:
        folder = out_dir / run["name"]
        e = _run_entry(run, folder)
        action, note = _prior(folder, run["case"]) if resume else ("fresh", None)
        e["action"], e["note"] = action, note
        if action == "skipped":
            old = previous.get(run["name"], {})
            side = json.loads(_sidecar(folder, run["case"]).read_text())
            e.update(status="done", steps=side.get("steps"), time=side.get("time"),
                     converged=side.get("converged"),
                     started=old.get("started"), finished=old.get("finished"),
                     wall_seconds=old.get("wall_seconds", side.get("wall_seconds")))
        else:
            jobs.append({"name": run["name"], "folder": str(folder), "case": run["case"], "action": action,
                         "threads": threads_per_run, "parallel": mode != "serial"})
        entries.append(e)
    if mode == "local":
        n_workers = min(n_workers, max(1, len(jobs)))     # no idle processes for runs already complete
        record["workers"] = n_workers
    record["runs"] = entries
    by_name = {e["name"]: e for e in entries}
    _write_json(sweep_path, record)

    where = {"serial": "in-process, one run at a time",
             "local": f"on a local Dask cluster ({n_workers} worker(s) x {threads_per_run} thread(s))",
             "remote": f"on the Dask scheduler {scheduler}"}[mode]
    skipped = len(entries) - len(jobs)
    say(f"seepdem sweep: {_plural(len(entries), 'run')} of {record['case_name']!r} {where} into {out_dir}/"
        + (f" ({skipped} complete, skipped)" if skipped else ""))
    t0 = time.perf_counter()
    total, finished = len(entries), skipped
    for e in entries:
        if e["action"] == "skipped":
            say(f"[skip] {e['name']}: complete")
    interrupted, shown = False, set()
    try:
        for job, rec in _run_jobs(jobs, mode, scheduler, n_workers, threads_per_run):
            e = by_name[job["name"]]
            e.update({k: v for k, v in rec.items() if k in e or k == "worker" or k == "run_wall_seconds"})
            finished += 1
            wall = f"{e['wall_seconds']:.3g} s" if e["wall_seconds"] is not None else "?"
            if e["status"] == "done":
                conv = "" if e["converged"] is None else ("" if e["converged"] else ", equilibrium NOT reached")
                how = " (resumed)" if e["action"] == "resumed" else ""
                say(f"[{finished}/{total}] done   {e['name']}{how}: {e['steps']} steps in {wall}{conv}")
            else:
                say(f"[{finished}/{total}] {e['status'].upper()} {e['name']} after {wall}: {e['error']}")
            for w in e.get("warnings", []):
                if w not in shown:                  # once per sweep (it is kept in every run's record)
                    shown.add(w)
                    warn(f"seepdem: warning: {e['name']}: {w}")
            if e["status"] == "interrupted":
                interrupted = True
            _write_json(sweep_path, record)
            if interrupted:
                break
    except KeyboardInterrupt:
        interrupted = True
        raise
    finally:
        record["finished"] = _now()
        _write_json(sweep_path, record)
        if interrupted:
            warn(f"seepdem: sweep interrupted; rerun the same command to resume ({out_dir})")
    wall = time.perf_counter() - t0
    counts = {s: sum(e["status"] == s for e in entries) for s in ("done", "failed", "interrupted", "pending")}
    counts["skipped"] = skipped
    counts["resumed"] = sum(e["action"] == "resumed" and e["status"] == "done" for e in entries)
    csv_path, table = write_summary(out_dir, entries, list(params))
    drawn = plot_sweep(table, out_dir / PLOTS_DIR, list(params), _first_case(entries, runs)) if plots else []
    if interrupted:
        from .io.runner import Interrupted
        raise Interrupted(f"sweep interrupted; rerun the same command to resume ({out_dir})")
    say(f"sweep: {counts['done']} done ({skipped} skipped, {counts['resumed']} resumed), {counts['failed']} failed, "
        f"of {_plural(total, 'run')} in {wall:.3g} s")
    for e, run in zip(entries, runs):
        if e["status"] == "failed":
            given = ", ".join(f"{k}={t}" for k, t in run["texts"].items())
            warn(f"seepdem: run failed: {e['name']} ({given}): {e['error']}")
    return {"out_dir": str(out_dir), "runs": entries, "counts": counts, "sweep_json": str(sweep_path),
            "summary_csv": str(csv_path), "plots": [str(p) for p in drawn], "wall_seconds": wall}


def _plural(n: int, word: str) -> str:
    return f"{n} {word}{'' if n == 1 else 's'}"


def _first_case(entries, runs):
    for e, r in zip(entries, runs):
        if e["status"] == "done":
            return r["case"]
    return runs[0]["case"]


# ---------------------------------------------------------------------------- summary table
_FIXED = ("status", "action", "steps", "time", "wall_seconds", "converged")


def write_summary(out_dir, entries: Sequence[dict], keys: Sequence[str]) -> tuple[Path, dict]:
    """``summary.csv`` in ``out_dir``: a row per run (module notes). Returns (path, table), the
    table as column -> list of values (None where a run has no value)."""
    from .io.plots import find_series, read_columns
    from .io.timeseries import atomic_write_text, read_sidecar

    rows, series_names = [], []
    for e in entries:
        row = {"run": e["index"], "folder": Path(e["folder"]).name}
        for k in keys:
            row[k] = e["params"].get(k)
        for k in _FIXED:
            row[k] = e.get(k)
        if e["status"] == "done":
            csv_path = Path(e["folder"]) / e["timeseries"]
            try:
                side = read_sidecar(csv_path)
                cols = read_columns(csv_path)
            except (OSError, ValueError):
                cols, side = {}, {}
            for name, v in cols.items():
                if name in ("step", "time") or len(v) == 0:
                    continue
                row[name] = float(v[-1])
                if name not in series_names:
                    series_names.append(name)
            pos = (find_series(cols, side.get("case")).get("roof") or (None, None))[0]
            if pos and len(cols[pos]):
                name = f"{pos}.change"
                row[name] = float(cols[pos][-1] - cols[pos][0])
                if name not in series_names:
                    series_names.append(name)
        row["error"] = e.get("error")
        rows.append(row)
    header = ["run", "folder", *keys, *_FIXED, *series_names, "error"]

    def cell(v):
        if v is None:
            return ""
        if isinstance(v, float):
            return repr(v)
        if isinstance(v, (list, dict)):
            return json.dumps(v)
        return str(v)

    import io
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(header)
    for row in rows:
        w.writerow([cell(row.get(h)) for h in header])
    path = Path(out_dir) / SUMMARY_CSV
    atomic_write_text(path, buf.getvalue())
    table = {h: [row.get(h) for row in rows] for h in header}
    return path, table


# ---------------------------------------------------------------------------- comparison plots
def _is_number(v) -> bool:
    return isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v)


def _families(table: dict, case: dict | None) -> list[tuple[str, str, str, list[tuple[str, list]]]]:
    """(file name, title, y label, [(label, values per run)]) of each plot with data."""
    import numpy as np

    from .io.plots import find_series

    names = [n for n in table if n not in ("run", "folder", "error", *_FIXED)]
    cols = {n: np.array([np.nan if not _is_number(v) else float(v) for v in table[n]]) for n in names}
    found = find_series(cols, case)
    fams = []

    def has(vals):
        return np.isfinite(vals).any()

    disp = []
    for g, (mean, mx) in found.get("displacement", {}).items():
        for stat, c in (("mean", mean), ("max", mx)):
            if c and has(cols[c]):
                disp.append((f"{g} {stat}", cols[c]))
    fams.append(("displacement", "Final displacement per group", "displacement [m]", disp))
    pos, stress = (found.get("roof") or (None, None))
    roof = [(f"{pos} change", cols[f"{pos}.change"])] if pos and f"{pos}.change" in cols else []
    fams.append(("roof_displacement", "Roof (servo wall) displacement", "displacement [m]", roof))
    stresses = []
    for q in (case or {}).get("measurements", []):
        if q.get("kind") == "wall" and q.get("quantity") == "stress" and q["name"] in cols:
            stresses.append((q["name"], cols[q["name"]]))
    if not stresses and stress:
        stresses = [(stress, cols[stress])]
    fams.append(("wall_stress", "Final wall stress", "stress [Pa]", stresses))
    lost = [(g, cols[c]) for g, c in found.get("mass_loss", {}).items()]
    if lost:
        lost.append(("total", np.sum([v for _, v in lost], axis=0)))
    fams.append(("mass_loss", "Mass lost", "mass [kg]", lost))
    layers = found.get("porosity_layers", {})
    por = [(f"layer {k}", np.mean([cols[c] for c in cs], axis=0)) for k, cs in layers.items()]
    if len(por) > 1:
        por.append(("mean", np.mean([cols[c] for cs in layers.values() for c in cs], axis=0)))
    fams.append(("porosity", "Final porosity of the monitoring layers", "porosity [-]", por))
    fl = [(n, cols[n]) for n in ("fluid.pressure_drop",) if n in cols]
    fams.append(("fluid_pressure_drop", "Fluid pressure drop", "pressure [Pa]", fl))
    steps = np.array([np.nan if not _is_number(v) else float(v) for v in table["steps"]])
    fams.append(("steps", "Steps run", "steps", [("steps", steps)] if has(steps) else []))
    return [(f, t, y, [(lab, v) for lab, v in qs if has(v)]) for f, t, y, qs in fams if qs]


def plot_sweep(table: dict, out_dir, keys: Sequence[str], case: dict | None = None) -> list[Path]:
    """Draw the comparison plots (module notes) into ``out_dir``; returns the PNG files drawn."""
    import numpy as np

    from .io.plots import save_png

    if not table.get("run"):
        return []
    fams = [f for f in _families(table, case) if f[3]]
    if not fams:
        return []
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    xkey = keys[0]
    xv = table[xkey]
    numeric = all(_is_number(v) for v in xv)
    cats = list(dict.fromkeys(json.dumps(v) for v in xv))
    x = np.array([float(v) if numeric else cats.index(json.dumps(v)) for v in xv])
    others = list(keys[1:])
    groups: dict[str, list[int]] = {}
    for i in range(len(xv)):
        lab = ", ".join(f"{k}={_compact(v) if isinstance(v, float) else v}" for k in others for v in [table[k][i]])
        groups.setdefault(lab, []).append(i)
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    drawn = []
    for fname, title, ylabel, qs in fams:
        panels = [(None, qs)] if not others else [(lab, [(lab, v)]) for lab, v in qs]
        fig = Figure(figsize=(7.0, 3.0 * len(panels) + 0.8), dpi=110, layout="constrained")
        FigureCanvasAgg(fig)
        axes = fig.subplots(len(panels), 1, sharex=True, squeeze=False)[:, 0]
        axes[0].set_title(f"{title} against {xkey}")
        for ax, (qlabel, series) in zip(axes, panels):
            ax.grid(True, alpha=0.3)
            ax.set_ylabel(ylabel if qlabel is None else f"{qlabel}\n{ylabel}")
            for lab, vals in series:
                if not others:
                    order = np.argsort(x, kind="stable")
                    ax.plot(x[order], vals[order], "o-", label=lab)
                else:
                    for glab, idx in groups.items():
                        idx = np.asarray(idx)
                        order = idx[np.argsort(x[idx], kind="stable")]
                        ax.plot(x[order], vals[order], "o-", label=glab)
            ax.legend(fontsize="small", ncol=2)
        axes[-1].set_xlabel(xkey)
        if not numeric:
            axes[-1].set_xticks(range(len(cats)), [json.loads(c) if isinstance(json.loads(c), str) else c
                                                   for c in cats])
        drawn.append(save_png(fig, out_dir / f"{fname}.png"))
    return drawn
