"""Running a case: the step loop of ``seepdem run``, its checkpoints, resume and fault handling.

The loop advances the model (or its fluid coupling) in chunks that end on the case's own
step grid: recorder samples, VTK frames, equilibrium checks and checkpoints fall on fixed
step numbers, so a run split anywhere by a checkpoint gives the same numbers as one that
never stopped.

- **Checkpoints**: the whole state of the run (the built case: model, recorder, measurement
  helpers, coupling; the VTK series; the loop's counters) pickled into
  ``<out>/checkpoint.pkl`` every ``output.checkpoint_interval`` steps, on Ctrl-C / SIGTERM,
  and when a run diverges (then the last state that passed the divergence check).
  ``seepdem run --resume <out>`` (:func:`resume_run`) continues it; with the same thread
  count the result is bit-identical to the run that was never interrupted.
- **Divergence**: after every chunk the balls are checked: a non-finite position or velocity,
  a ball moving more than a tenth of its radius in one step, or a ball far outside the
  container stops the run with :class:`Diverged`, naming the ball, the step and the likely
  cause.  The time series written so far stays (marked incomplete).
"""
from __future__ import annotations

import math
import pickle
import signal
import sys
import threading
import time
from pathlib import Path

import numpy as np

from .atomic import atomic_write, read_pickle, write_pickle

__all__ = ["CHECKPOINT", "Diverged", "Interrupted", "check_divergence", "peak_rss_bytes", "performance_figures",
           "resume_run", "run_case", "summary_table"]

#: checkpoint file name inside the output folder
CHECKPOINT = "checkpoint.pkl"
#: format of the checkpoint's run state
_FORMAT = 1
#: a ball moving more than this fraction of its radius in one step is diverging
MAX_STEP_FRACTION = 0.1
#: seconds of wall time between in-memory snapshots (the state kept for a divergence), at least;
#: and at least SNAPSHOT_COST times the last snapshot's own time (a field-scale state takes
#: about 0.1 s to pickle: the snapshots cost at most 1 % of the run)
SNAPSHOT_SECONDS = 5.0
SNAPSHOT_COST = 100.0


class Interrupted(RuntimeError):
    """The run was stopped by Ctrl-C or SIGTERM; a checkpoint was written."""


class Diverged(RuntimeError):
    """The run blew up; the message names the ball, the step and the likely cause."""


#: the speed the run loop's chunks are sized by [particle-steps per second per thread]; fixed
#: (not `case.SPEED_PER_THREAD`, the estimate of `check`), so that a case's chunks, and with them
#: its run, stay what they were
CHUNK_SPEED_PER_THREAD = 1.5e6


def _chunk_steps(balls: int, threads: int) -> int:
    """Steps per chunk of the run loop: a fraction of a second of cycling (a function of the
    case only, so the chunks, and with them the run, are reproducible)."""
    return int(min(10_000, max(10, 0.5 * CHUNK_SPEED_PER_THREAD * threads / max(balls, 1))))


def _pascal(p: float) -> str:
    """A stress for people: 1.02 MPa, 350 kPa, 12 Pa."""
    for scale, unit in ((1e9, "GPa"), (1e6, "MPa"), (1e3, "kPa")):
        if abs(p) >= scale:
            return f"{p / scale:.3g} {unit}"
    return f"{p + 0.0:.3g} Pa"


def _live_figures(m, outlets: bool, criterion=None, inner=None, name: str = "",
                  coupling=None) -> dict[str, str]:
    """The progress line's figures: time, largest ball speed, servo stress, mass lost, the range
    of the fluid's dynamic pressure, the equilibrium criterion."""
    v = np.asarray(m.balls.velocity)
    vmax = float(np.sqrt(np.max(np.einsum("ij,ij->i", v, v)))) if len(v) else 0.0
    out = {"t": f"{m.time:.4g} s", "v_max": f"{vmax:.3g} m/s"}
    for w in m.walls.values():
        if w.servo_active and w.area is not None:
            out[f"{w.name} stress"] = _pascal(w.stress)
            break
    if outlets:
        out["lost"] = f"{sum(m.mass_lost_by_group().values()):.4g} kg"
    if coupling is not None and coupling.flow is not None:
        p = coupling.flow.dynamic_pressure
        out["fluid dp range"] = _pascal(float(p.max() - p.min()))
    if inner is not None:
        v = getattr(inner, "value", None)
        v = getattr(inner, "increment", None) if v is None else v
        if v is not None:
            out["force ratio" if name == "force_ratio" else "growth"] = f"{v:.3g}"
        if criterion is not inner and getattr(criterion, "value", None) is not None:
            out["servo error"] = f"{criterion.value:.3g}"
    return out


def peak_rss_bytes() -> int | None:
    """The process's peak resident set size from the OS (``getrusage``), in bytes; None where
    the platform has no such figure."""
    try:
        import resource
    except ImportError:          # (Windows)
        return None
    peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
    return int(peak) if sys.platform == "darwin" else int(peak) * 1024   # (Linux: kB)


def performance_figures(m) -> dict:
    """What a run's sidecar keeps of its cost at its end: ball-ball contacts per ball (the
    coordination number, two ends a contact, as ``benchmarks/bench_core.py`` counts them),
    neighbour pairs per ball, the engine's bytes per ball (state, neighbour list, history, walls,
    buffers: ``Model.memory_bytes``), the process's peak resident set (read before the contact
    list is made for the count: that list is output, not the run) and the neighbour builds so far."""
    from ..measure import coordination_number
    n = len(m.balls)
    peak = peak_rss_bytes()
    z = coordination_number(m) if n > 0 else None
    s = m.stats()   # (after the count, which builds the list of a model that has none yet)
    per = (lambda v: v / n) if n > 0 else (lambda v: None)   # (every ball gone through an outlet)
    return {"balls": n, "contacts_per_ball": z,
            "pairs_per_ball": per(float(s["pairs"])), "engine_bytes_per_ball": per(float(m.memory_bytes())),
            "peak_rss_bytes": peak, "peak_rss_bytes_per_ball": None if peak is None else per(float(peak)),
            "builds": int(s["builds"])}


def check_divergence(m, box=None) -> str | None:
    """None if the balls look sane, else one line naming the first offending ball, the step
    and the likely cause.  ``box`` = (lo, hi) of the container: a ball further outside it
    than the container's own size has left the domain.  One pass of the engine over the
    balls, on its threads (the run loop calls this after every chunk)."""
    n = len(m.balls)
    if n == 0:
        return None
    lo = hi = None
    if box is not None:
        lo, hi = (tuple(float(c) for c in np.asarray(b, float).reshape(3)) for b in box)
    nonfinite, fastest, frac, outside = m._engine.sanity_scan(float(m.dt), lo, hi)
    cause = (f"likely cause: a time step too large for the contact stiffness (dt = {m.dt:.3g} s) or balls "
             f"starting with a large overlap; reduce dt or the stiffness")
    if nonfinite >= 0:
        return f"ball id {int(m.balls.id[nonfinite])} has a non-finite position or velocity at step {m.step}; {cause}"
    if frac > MAX_STEP_FRACTION:
        i = fastest
        return (f"ball id {int(m.balls.id[i])} moves {frac:.3g} of its radius per step (speed "
                f"{frac * m.balls.radius[i] / m.dt:.3g} m/s) at step {m.step}; {cause}")
    if outside >= 0:
        x = m.balls.position[outside]
        return (f"ball id {int(m.balls.id[outside])} left the domain (at {np.round(x, 6).tolist()} m, container "
                f"{list(lo)} .. {list(hi)} m) at step {m.step}; {cause}")
    return None


class _StopFlag:
    """Ctrl-C and SIGTERM set a flag that the loop checks between chunks (a consistent point for
    a checkpoint); a second Ctrl-C interrupts at once."""

    def __init__(self):
        self.requested = None
        self._old = {}

    def _handler(self, signum, frame):
        if self.requested is not None and signum == signal.SIGINT:
            raise KeyboardInterrupt
        self.requested = signal.Signals(signum).name

    def __enter__(self):
        if threading.current_thread() is threading.main_thread():
            for s in (signal.SIGINT, signal.SIGTERM):
                self._old[s] = signal.signal(s, self._handler)
        return self

    def __exit__(self, *exc):
        for s, h in self._old.items():
            signal.signal(s, h)
        return False


def summary_table(columns: dict, first: int = 0) -> str:
    """A plain-text table of a run's results: every recorded quantity at the start and at the
    end (array quantities, ``name[i,j,k]``, as their mean, min and max; mappings by key).
    ``columns``: name -> samples (``Recorder.columns``)."""
    import re
    groups: dict[str, list[str]] = {}
    for name in columns:
        if name in ("step", "time"):
            continue
        groups.setdefault(re.sub(r"\[[0-9,]+\]$", "", name), []).append(name)
    if "step" not in columns or len(columns["step"]) == 0:
        return "(no samples)"

    def fmt(v):
        return "nan" if not np.isfinite(v) else f"{v + 0.0:.5g}"

    rows = [("quantity", "start", "end", "end min .. max")]
    for base, names in groups.items():
        a = np.array([columns[n] for n in names], float)          # (entries, samples)
        if len(names) == 1 and names[0] == base:
            rows.append((base, fmt(a[0, first]), fmt(a[0, -1]), ""))
        else:
            end = a[:, -1]
            ok = np.isfinite(end)
            rng = f"{fmt(end[ok].min())} .. {fmt(end[ok].max())}" if ok.any() else ""
            start = a[:, first][np.isfinite(a[:, first])]
            rows.append((f"{base} (mean of {len(names)})", fmt(start.mean()) if len(start) else "nan",
                         fmt(end[ok].mean()) if ok.any() else "nan", rng))
    w = [max(len(r[k]) for r in rows) for k in range(4)]
    line = "  ".join
    out = [line(r[k].ljust(w[k]) for k in range(4)).rstrip() for r in rows]
    out.insert(1, line("-" * w[k] for k in range(4)))
    t = columns["time"]
    out.append(f"(samples at t = {t[first]:.4g} s and t = {t[-1]:.4g} s, step {int(columns['step'][-1])})")
    return "\n".join(out)


def _container_box(case):
    from .case import _container
    return _container(case).bounds


def _new_state(case: dict, out_dir: Path, threads, say) -> dict:
    """Build the case and the loop's state for a fresh run."""
    from .. import measure
    from .case import build_case, flow_axis, planned_steps

    t0 = time.perf_counter()
    built = build_case(case, threads=threads, log=say)
    for w in built.warnings:
        print(f"seepdem: warning: {w}", file=sys.stderr)
    m, coupling = built.model, built.coupling
    rep = built.specimen.report
    say(f"{len(m.balls)} balls ({', '.join(f'{k} {g.count}' for k, g in rep.groups.items())}), "
        f"porosity {rep.porosity:.4f}; dt = {m.dt:.4g} s (critical {built.critical_dt:.4g} s)")
    run, output = case["run"], case["output"]
    steps, exact = planned_steps(case, m.dt)
    meta = {"case": case, "seed": case["case"]["seed"], "threads": m.threads, "dt": m.dt,
            "critical_dt": built.critical_dt, "balls": len(m.balls),
            "specimen": {"method": rep.method, "porosity": rep.porosity,
                         "groups": {k: g.count for k, g in rep.groups.items()}}}
    series = None
    if output["vtk_interval"] > 0:
        from .vtk import VTKSeries
        series = VTKSeries(out_dir / output["vtk_dir"], m, coupling=coupling)
    crit = inner = None
    if not exact:
        if run["criterion"] == "force_ratio":
            inner = measure.ForceRatioCriterion(run["ratio"])
        else:
            inner = measure.DisplacementCriterion(run["group"], run["tol"], run["window"])
        crit = inner
        if any(w.servo_active for w in m.walls.values()):
            crit = measure.ServoCriterion(inner)      # settled only once the servos hold their stress
    if coupling is not None:
        axis, _ = flow_axis(case)
        meta["fluid"] = {"axis": axis, "cells": list(coupling.grid.shape),
                         "profile_positions": coupling.grid.centers_1d(axis).tolist()}
    built.recorder.sample()
    if series is not None:
        series.write()
    start = m.step
    fluid_start = None
    if coupling is not None:      # the first step with water (fluid.start_time)
        fluid_start = start + math.ceil(case["fluid"]["start_time"] / m.dt - 1e-9)
    return {"format": _FORMAT, "case": case, "built": built, "series": series, "crit": crit, "inner": inner,
            "meta": meta, "exact": exact, "start": start, "end": start + steps, "fluid_start": fluid_start,
            "next_check": start + run["check_interval"], "converged": None if exact else False,
            "setup_seconds": time.perf_counter() - t0, "wall_seconds": 0.0, "resumed": 0}


def run_case(case: dict, out_dir, threads: int | None = None, quiet: bool = False, log=None,
             progress: bool | None = None, _stop_at: int | None = None) -> dict:
    """Build and run a resolved case; writes the time series (+ sidecar) into ``out_dir``, and,
    as ``[output]`` asks, VTK frames (``vtk_interval``), PNG plots (``plots``) and checkpoints
    (``checkpoint_interval``).  ``progress`` (default: not ``quiet``) draws a progress line on
    stderr.  Returns a summary dict.

    Ctrl-C or SIGTERM stops the run at the end of the current chunk, writes a checkpoint and
    the time series so far (``complete: false``) and raises :class:`Interrupted`; a diverging
    run raises :class:`Diverged` after writing the same, with the checkpoint of the last sane
    state.  ``_stop_at`` (tests) requests the stop at that step as a signal would."""
    say = (lambda s: None) if quiet else (log or print)
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    state = _new_state(case, out_dir, threads, say)
    return _loop(state, out_dir, quiet, progress, _stop_at)


def resume_run(out_dir, threads: int | None = None, quiet: bool = False, progress: bool | None = None,
               _stop_at: int | None = None) -> dict:
    """Continue the run whose checkpoint is in ``out_dir`` (see :func:`run_case`).  The thread
    count defaults to the one the run had (needed for a bit-identical continuation)."""
    out_dir = Path(out_dir)
    path = out_dir / CHECKPOINT
    if not path.is_file():
        raise FileNotFoundError(f"{out_dir}: no {CHECKPOINT} to resume from (the run wrote none: it finished, "
                                f"or ran without checkpoint_interval and was not interrupted)")
    state = read_pickle(path)
    if not isinstance(state, dict) or state.get("format") != _FORMAT:
        raise ValueError(f"{path}: not a seepdem run checkpoint (format {state.get('format')!r} "
                         f"if a dict), this version reads format {_FORMAT}")
    m = state["built"].model
    if threads is not None and threads != m.threads:
        print(f"seepdem: warning: resuming with {threads} threads instead of {m.threads}: the result will "
              f"differ from the uninterrupted run beyond round-off", file=sys.stderr)
        m.threads = threads
    state["resumed"] += 1
    if not quiet:
        print(f"seepdem: resuming {state['case']['case']['name']!r} at step {m.step}", file=sys.stderr)
    return _loop(state, out_dir, quiet, progress, _stop_at)


def _loop(state: dict, out_dir: Path, quiet: bool, progress, stop_at) -> dict:
    from .. import __version__
    from .case import flow_axis
    from .progress import Progress
    from .timeseries import write_timeseries

    case, built, series = state["case"], state["built"], state["series"]
    crit, inner, meta = state["crit"], state["inner"], state["meta"]
    m, rec, coupling = built.model, built.recorder, built.coupling
    run, output = case["run"], case["output"]
    csv_path = out_dir / output["timeseries"]
    ck_path = out_dir / CHECKPOINT
    ck_every = output["checkpoint_interval"]
    vtk_every = output["vtk_interval"]
    outlets = bool(case["outlets"])
    box = _container_box(case)
    end = state["end"]
    chunk = _chunk_steps(len(m.balls), m.threads)
    fluid_start = state.get("fluid_start")
    if coupling is not None and fluid_start is None:
        fluid_start = state["start"]
    settle_from = None if fluid_start is None else fluid_start + (run["window"] if crit is not None else 0)
    bar = Progress(end - m.step, exact=state["exact"], interval=output["progress_interval"]) \
        if (progress if progress is not None else not quiet) else None
    first = m.step

    def take_snapshot():
        """The state pickled (the last sane state, for a divergence), and the seconds until the next."""
        t = time.perf_counter()
        blob = pickle.dumps(state, protocol=5)
        now = time.perf_counter()
        return blob, m.step, now, max(SNAPSHOT_SECONDS, SNAPSHOT_COST * (now - t))

    snapshot, snap_step, t_snap, snap_every = take_snapshot()
    t_run = time.perf_counter()

    def partial_result(at_step):
        write_timeseries(csv_path, rec.names, list(rec._rows), {**meta, "steps": at_step}, complete=False)

    with _StopFlag() as stop:
        try:
            while m.step < end:
                s = m.step
                if stop_at is not None and s >= stop_at and stop.requested is None:
                    stop.requested = "test stop"
                if stop.requested is not None:
                    state["wall_seconds"] += time.perf_counter() - t_run
                    write_pickle(ck_path, state)
                    partial_result(s)
                    raise Interrupted(f"interrupted ({stop.requested}) at step {s}; checkpoint {ck_path}; "
                                      f"continue with: seepdem run --resume {out_dir}")
                if ck_every and s > first and s % ck_every == 0:
                    state["wall_seconds"] += time.perf_counter() - t_run
                    t_run = time.perf_counter()
                    write_pickle(ck_path, state)
                targets = [end, (s // chunk + 1) * chunk, (s // rec.interval + 1) * rec.interval]
                if vtk_every:
                    targets.append((s // vtk_every + 1) * vtk_every)
                if ck_every:
                    targets.append((s // ck_every + 1) * ck_every)
                if crit is not None:
                    targets.append(state["next_check"])
                if fluid_start is not None and s < fluid_start:
                    targets.append(fluid_start)
                k = min(targets) - s
                tc = time.perf_counter()
                if fluid_start is not None and s >= fluid_start:
                    coupling.run(k)
                else:
                    m.cycle(k)
                rec.seconds_cycling += time.perf_counter() - tc
                bad = check_divergence(m, box)
                if bad is not None:
                    atomic_write(ck_path, lambda fh: fh.write(snapshot))
                    partial_result(m.step)
                    raise Diverged(f"{bad}. Output so far kept in {out_dir}; the checkpoint {ck_path} holds the "
                                   f"last sane state (step {snap_step})")
                if m.step % rec.interval == 0:
                    rec.sample()
                if vtk_every and m.step % vtk_every == 0:
                    series.write()
                if crit is not None and m.step >= state["next_check"]:
                    state["next_check"] += run["check_interval"]
                    if crit(m) and (settle_from is None or m.step >= settle_from):
                        state["converged"] = True
                        break
                if time.perf_counter() - t_snap > snap_every:
                    snapshot, snap_step, t_snap, snap_every = take_snapshot()
                if bar is not None and bar.due():
                    bar.update(m.step - first, _live_figures(m, outlets, crit, inner, run["criterion"], coupling))
            if m.step % rec.interval:
                rec.sample()
            if series is not None and series.frames and series.frames["balls"][-1][0] != m.time:
                series.write()
        except (Interrupted, Diverged) as exc:
            if bar is not None:
                bar.close(m.step - first, _live_figures(m, outlets),
                          status="interrupted" if isinstance(exc, Interrupted) else "diverged")
            raise
        except BaseException:
            partial_result(m.step)
            if bar is not None:
                try:
                    bar.close(m.step - first, _live_figures(m, outlets), status="stopped by an error")
                except Exception:           # the state may be broken: the original error matters
                    pass
            raise
    if bar is not None:
        bar.close(m.step - first, _live_figures(m, outlets, crit, inner, run["criterion"], coupling))
    wall = state["wall_seconds"] + time.perf_counter() - t_run
    converged = state["converged"]
    meta.update({"steps": m.step, "time": m.time, "converged": converged, "wall_seconds": wall,
                 "setup_seconds": state["setup_seconds"], "resumed": state["resumed"],
                 "performance": performance_figures(m)})
    if coupling is not None:
        meta["fluid"].update({"solves": len(coupling.solves), "timers": dict(coupling.timers),
                              "fluid_share": coupling.fluid_share})
    write_timeseries(csv_path, rec.names, list(rec._rows), meta)
    if ck_path.exists():
        ck_path.unlink()          # finished: nothing to resume
    summary = {"balls": len(m.balls), "steps": m.step, "time": m.time, "converged": converged,
               "wall_seconds": wall, "timeseries": str(csv_path), "version": __version__, "vtk": None,
               "plots": [], "table": summary_table(rec.columns)}
    if series is not None:
        summary["vtk"] = [str(series.pvd(kind)) for kind in series.frames]
    if coupling is not None:
        summary["fluid_solves"] = len(coupling.solves)
    if output["plots"]:
        from .plots import plot_results
        axis, _ = flow_axis(case)
        drawn = plot_results(rec.columns, out_dir / output["plots_dir"], case=case, layer_axis=axis,
                             profile_positions=meta.get("fluid", {}).get("profile_positions"))
        summary["plots"] = [str(f) for f in drawn.values()]
    return summary
