"""Parameter sweeps (seepdem.sweep, `seepdem sweep`): the runs of a cartesian product, their
folders, sweep.json, summary.csv and comparison plots; failures that do not stop the others;
resume (complete runs skipped, checkpointed runs resumed); the local Dask cluster.

The runs are the tiny cases/sweep/servo_box.toml (about 140 balls) cut to 200 steps; all but one
test run in-process (workers=0 / scheduler="synchronous") to stay fast."""
import csv
import json
import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

from seepdem import cli, sweep
from seepdem.io import case as C
from seepdem.io import runner as R
from seepdem.io.plots import read_columns
from seepdem.io.timeseries import read_sidecar

CASES = Path(__file__).resolve().parents[2] / "cases"
CASE = CASES / "sweep" / "servo_box.toml"
SHORT = ["run.steps=200", "recorder.interval=100", "specimen.porosity=0.75"]     # 100 balls, fast
STRESSES = [1e4, 1e5, 1e6]


def rows(path):
    with open(path, newline="") as fh:
        return list(csv.DictReader(fh))


def record(out):
    return json.loads((Path(out) / sweep.SWEEP_JSON).read_text())


@pytest.fixture(scope="module")
def stress_sweep(tmp_path_factory):
    out = tmp_path_factory.mktemp("sweep") / "stress"
    s = sweep.run_sweep(CASE, {"servos.0.stress": STRESSES}, out, workers=0, quiet=True, overrides=SHORT)
    return out, s


def test_one_parameter_sweep_writes_a_folder_per_run_the_record_summary_and_plots(stress_sweep):
    out, s = stress_sweep
    assert s["counts"]["done"] == 3 and s["counts"]["failed"] == 0
    folders = sorted(p.name for p in out.iterdir() if p.is_dir() and p.name.startswith("run_"))
    assert folders == ["run_000_servos.0.stress=10000", "run_001_servos.0.stress=100000",
                       "run_002_servos.0.stress=1e6"]
    rec = record(out)
    assert rec["params"] == {"servos.0.stress": STRESSES}
    for run, stress in zip(rec["runs"], STRESSES):
        assert run["status"] == "done" and run["action"] == "fresh" and run["error"] is None
        assert run["params"] == {"servos.0.stress": stress}
        side = read_sidecar(Path(run["folder"]) / "servo_box.csv")
        assert side["complete"] and side["steps"] == 200
        assert side["case"]["servos"][0]["stress"] == stress          # the override reached the run
    table = rows(out / sweep.SUMMARY_CSV)
    assert len(table) == 3
    for row, run in zip(table, rec["runs"]):
        assert float(row["servos.0.stress"]) == run["params"]["servos.0.stress"]
        assert row["status"] == "done" and int(row["steps"]) == 200
        cols = read_columns(Path(run["folder"]) / "servo_box.csv")        # oracle: the run's own CSV
        assert float(row["time"]) == pytest.approx(cols["time"][-1], rel=1e-12)
        for name in ("disp.small.mean", "disp.big.max", "roof_stress", "porosity[0,0,1]"):
            assert float(row[name]) == cols[name][-1]
        assert float(row["roof_z.change"]) == cols["roof_z"][-1] - cols["roof_z"][0]
    names = {Path(p).name for p in s["plots"]}
    assert {"displacement.png", "roof_displacement.png", "wall_stress.png", "porosity.png"} <= names
    assert "mass_loss.png" not in names                 # no mass measurement: skipped
    for p in s["plots"]:
        assert Path(p).read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_rerun_skips_complete_runs_and_reruns_a_deleted_one(stress_sweep, tmp_path):
    src, _ = stress_sweep
    out = tmp_path / "again"
    shutil.copytree(src, out)
    before = record(src)["runs"]
    # the copy's folders moved: point its record at them, as if the sweep had been run here
    (out / sweep.SWEEP_JSON).write_text((out / sweep.SWEEP_JSON).read_text().replace(str(src), str(out)))
    shutil.rmtree(out / before[1]["name"])
    s = sweep.run_sweep(CASE, {"servos.0.stress": STRESSES}, out, workers=0, quiet=True, overrides=SHORT,
                        plots=False)
    after = s["runs"]
    assert [r["action"] for r in after] == ["skipped", "fresh", "skipped"]
    assert all(r["status"] == "done" for r in after)
    assert after[0]["finished"] == before[0]["finished"] and after[2]["finished"] == before[2]["finished"]
    assert after[1]["finished"] > before[1]["finished"]
    assert (out / before[1]["name"] / "servo_box.csv").is_file()
    assert len(rows(out / sweep.SUMMARY_CSV)) == 3
    # the same folder with another fixed override holds runs of another case: every run again
    s = sweep.run_sweep(CASE, {"servos.0.stress": STRESSES}, out, workers=0, quiet=True,
                        overrides=[*SHORT[1:], "run.steps=300"], plots=False)
    assert [r["action"] for r in s["runs"]] == ["fresh"] * 3
    assert all("another case" in r["note"] for r in s["runs"])
    assert [int(r["steps"]) for r in rows(out / sweep.SUMMARY_CSV)] == [300] * 3


def test_two_by_two_sweep_runs_every_combination(tmp_path):
    params = {"servos.0.stress": ["1e4", "1e5"], "servos.0.max_velocity": ["0.05", "1.0"]}
    lines = []
    s = sweep.run_sweep(CASE, params, tmp_path, scheduler="synchronous", overrides=SHORT, log=lines.append)
    assert s["counts"]["done"] == 4
    # the progress view: a header, one line per finished run with its wall time, a count line
    assert lines[0].startswith("seepdem sweep: 4 runs of 'servo_box' in-process")
    assert [ln.split()[:2] for ln in lines[1:5]] == [[f"[{i}/4]", "done"] for i in range(1, 5)]
    assert all(ln.endswith(" s") and "200 steps in" in ln for ln in lines[1:5])
    assert lines[5].startswith("sweep: 4 done (0 skipped, 0 resumed), 0 failed, of 4 runs in ")
    combos = [(r["params"]["servos.0.stress"], r["params"]["servos.0.max_velocity"]) for r in s["runs"]]
    assert combos == [(1e4, 0.05), (1e4, 1.0), (1e5, 0.05), (1e5, 1.0)]
    assert [r["name"] for r in s["runs"]][1] == "run_001_servos.0.stress=1e4_servos.0.max_velocity=1.0"
    for r in s["runs"]:
        side = read_sidecar(Path(r["folder"]) / "servo_box.csv")
        assert (side["case"]["servos"][0]["stress"], side["case"]["servos"][0]["max_velocity"]) == \
            (r["params"]["servos.0.stress"], r["params"]["servos.0.max_velocity"])
    table = rows(tmp_path / sweep.SUMMARY_CSV)
    assert [(float(t["servos.0.stress"]), float(t["servos.0.max_velocity"])) for t in table] == combos
    # the roof moves farther in 200 steps when it may move faster
    by = {(float(t["servos.0.stress"]), float(t["servos.0.max_velocity"])): float(t["roof_z.change"])
          for t in table}
    assert by[(1e4, 1.0)] < by[(1e4, 0.05)] < 0
    assert (tmp_path / "plots" / "displacement.png").is_file()


def test_a_failing_run_is_reported_and_the_others_finish(tmp_path, capsys):
    out = tmp_path / "dt"
    rc = cli.main(["sweep", str(CASE), "--param", "run.dt=1e-7,1.0", "--out", str(out), "--workers", "0",
                   "--quiet", "--no-plots", *(a for s in SHORT for a in ("--set", s))])
    assert rc == 1
    err = capsys.readouterr().err
    line = next(ln for ln in err.splitlines() if "run failed" in ln)
    assert "run_001_run.dt=1.0" in line and "(run.dt=1.0)" in line and "critical time step" in line
    assert "Traceback" not in err
    runs = record(out)["runs"]
    assert [r["status"] for r in runs] == ["done", "failed"]
    assert "exceeds the critical time step" in runs[1]["error"]
    table = rows(out / sweep.SUMMARY_CSV)
    assert [t["status"] for t in table] == ["done", "failed"]
    assert table[0]["steps"] == "200" and table[1]["steps"] == "" and "critical" in table[1]["error"]


def test_an_interrupted_run_is_resumed_not_restarted(tmp_path):
    params = {"servos.0.stress": [1e4, 1e5]}
    plan = sweep.plan_runs(CASE, params, SHORT)
    cut = tmp_path / plan[1]["name"]
    with pytest.raises(R.Interrupted):
        C.run_case(plan[1]["case"], cut, threads=1, quiet=True, _stop_at=50)
    assert (cut / R.CHECKPOINT).is_file()
    assert read_sidecar(cut / "servo_box.csv")["complete"] is False
    s = sweep.run_sweep(CASE, params, tmp_path, workers=0, quiet=True, overrides=SHORT, plots=False)
    assert [r["action"] for r in s["runs"]] == ["fresh", "resumed"]
    assert s["counts"] == {"done": 2, "failed": 0, "interrupted": 0, "pending": 0, "skipped": 0, "resumed": 1}
    side = read_sidecar(cut / "servo_box.csv")
    assert side["complete"] and side["resumed"] == 1 and side["steps"] == 200
    assert not (cut / R.CHECKPOINT).exists()
    # the resumed run equals one that never stopped
    ref = tmp_path / "ref"
    C.run_case(plan[1]["case"], ref, threads=1, quiet=True)
    assert (ref / "servo_box.csv").read_text() == (cut / "servo_box.csv").read_text()


def test_local_dask_cluster_runs_unpinned_worker_processes(tmp_path):
    pytest.importorskip("distributed")
    names = ("SEEPDEM_BIND", "SEEPDEM_NUM_THREADS", "OMP_NUM_THREADS", "OMP_PROC_BIND")
    env_before = {k: os.environ.get(k) for k in names}
    # this process pinned to one core, as libgomp pins a pinned process's main thread: the
    # workers inherit that mask, and must still get every core
    mask = os.sched_getaffinity(0)
    os.sched_setaffinity(0, range(os.cpu_count()))
    cores = len(os.sched_getaffinity(0))                   # what an unpinned thread gets here
    os.sched_setaffinity(0, {min(mask)})
    try:
        s = sweep.run_sweep(CASE, {"servos.0.stress": [1e4, 1e5]}, tmp_path, workers=2, quiet=True,
                            overrides=SHORT, plots=False)
    finally:
        os.sched_setaffinity(0, mask)
    assert s["counts"]["done"] == 2
    rec = record(tmp_path)
    assert rec["mode"] == "local" and rec["workers"] == 2
    for r in rec["runs"]:
        w = r["worker"]
        assert w["pid"] != os.getpid()                    # in a worker process
        assert w["SEEPDEM_BIND"] == "0" and w["OMP_PROC_BIND"] != "true" and w["threads"] == 1
        assert w["cores"] == cores                         # not the one core this process had
        assert read_sidecar(Path(r["folder"]) / "servo_box.csv")["threads"] == 1
    assert {k: os.environ.get(k) for k in names} == env_before          # this process's is restored


CORES_AFTER_A_PARALLEL_REGION = """
import os, subprocess, sys
start = len(os.sched_getaffinity(0))
import numpy as np
import seepdem
from seepdem import sweep
m = seepdem.Model(threads=2)
m.add_balls(np.random.default_rng(0).uniform(0, 0.05, (500, 3)), 0.002)
m.set_contact(seepdem.LinearContact(kn=1e5, ks=5e4, friction=0.5))
m.dt = 1e-6
m.cycle(5)
child = subprocess.run([sys.executable, "-c", "import os; print(len(os.sched_getaffinity(0)))"],
                       capture_output=True, text=True, check=True).stdout
print(start, len(os.sched_getaffinity(0)), sweep._cores(), child)
"""


def test_processes_started_after_openmp_ran_get_every_core():
    """libgomp (OMP_PROC_BIND=true, seepdem's default) pins the importing thread to one core, and
    a process inherits the mask of the thread that starts it: the thread gets its mask back at
    import, so that after parallel regions a process started from it (and the default number of
    sweep workers) still has every core of this one."""
    env = {k: v for k, v in os.environ.items() if k not in ("OMP_PROC_BIND", "SEEPDEM_BIND", "OMP_NUM_THREADS")}
    allowed = os.cpu_count() or 1
    out = subprocess.run([sys.executable, "-c", CORES_AFTER_A_PARALLEL_REGION], env=env, check=True,
                         capture_output=True, text=True,
                         preexec_fn=lambda: os.sched_setaffinity(0, range(allowed))).stdout.split()
    start, thread_now, cores, child = (int(v) for v in out)
    assert thread_now == start
    assert child == start
    assert cores == start


@pytest.mark.parametrize("argv, expected", [
    (["--param", "servo.stress=1e6"], "--param servo.stress=1e6: servo: unknown section; did you mean 'servos'?"),
    (["--param", "servos.0.stress=1e6,-1"], "--param servos.0.stress=-1: servos[0].stress = -1.0: must be >= 0"),
    (["--param", "servos.2.stress=1e6"], "--param servos.2.stress=1e6: servos.2: no entry 2 (the case has 1 [[servos]] table)"),
    (["--param", "servos.0.stres=1e6"], "servos[0].stres: unknown key; did you mean 'stress'?"),
    (["--param", "servos.0.stress"], "expected KEY=V1,V2,..."),
    (["--param", "servos.0.stress=1,1"], "--param servos.0.stress=1: the value is repeated"),
    (["--param", "run.steps=10", "--param", "run.time=0.1"], "sweep one of them"),
    (["--param", "run.steps=10", "--param", "run.steps=20"], "--param run.steps: given twice"),
    (["--param", "run.steps=10", "--scheduler", "nowhere"], "--scheduler 'nowhere': expected a Dask scheduler"),
    (["--param", "run.steps=10", "--workers", "-1"], "--workers = -1: must be a whole number >= 0"),
    (["--param", "run.steps=10", "--threads-per-run", "0"], "--threads-per-run = 0: must be a whole number >= 1"),
    (["--param", "run.steps=10", "--set", "run.steps=5"], "--param run.steps: also given in --set"),
])
def test_bad_input_is_one_line_naming_the_key_and_value(tmp_path, capsys, argv, expected):
    out = tmp_path / "never"
    assert cli.main(["sweep", str(CASE), "--out", str(out), *argv]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and err.startswith("seepdem: error: ") and expected in err
    assert not out.exists()                              # refused before anything ran


def test_without_dask_a_cluster_sweep_says_how_to_get_it(tmp_path, capsys, monkeypatch):
    monkeypatch.setitem(sys.modules, "distributed", None)          # import distributed -> ImportError
    out = tmp_path / "never"
    assert cli.main(["sweep", str(CASE), "--param", "run.steps=10", "--out", str(out)]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and 'pip install "seepdem[sweep]"' in err and "--workers 0" in err
    assert not out.exists()


def test_param_values_split_outside_brackets_and_names_are_file_safe():
    assert sweep.parse_param("model.gravity=[0,0,-9.81], [0, 0, 0]") == \
        ("model.gravity", ["[0,0,-9.81]", "[0, 0, 0]"])
    assert sweep.parse_param('case.description="a,b",c') == ("case.description", ['"a,b"', "c"])
    plan = sweep.plan_runs(CASE, {"model.gravity": [[0, 0, -9.81], [0.0, 0.0, 0.0]]})
    assert [r["params"]["model.gravity"] for r in plan] == [[0, 0, -9.81], [0.0, 0.0, 0.0]]
    assert [r["case"]["model"]["gravity"] for r in plan] == [[0.0, 0.0, -9.81], [0.0, 0.0, 0.0]]
    assert [r["name"] for r in plan] == ["run_000_model.gravity=0,0,-9.81", "run_001_model.gravity=0,0,0"]
    long = sweep.plan_runs(CASE, {"case.description": ["x" * 300]})[0]["name"]
    assert len(long) <= sweep.MAX_NAME + len("run_000_") and long.startswith("run_000_case.description=xxx")


def test_comparison_plots_from_a_table_with_mass_loss_fluid_and_a_failed_run(tmp_path):
    # a summary table as write_summary returns it: 3 runs, the last one failed (no results)
    table = {"run": [0, 1, 2], "folder": ["a", "b", "c"], "fluid.closure": ["drag", "momentum", "drag"],
             "servos.0.stress": [1e6, 1e6, 2e6], "status": ["done", "done", "failed"],
             "action": ["fresh"] * 3, "steps": [100, 200, None], "time": [1e-4, 2e-4, None],
             "wall_seconds": [1.0, 2.0, 0.1], "converged": [None] * 3,
             "mass.lost.small": [0.5, 0.25, None], "mass.lost.big": [0.125, 0.0, None],
             "mass.remaining.small": [1.0, 1.25, None], "fluid.pressure_drop": [3.0e4, 2.0e4, None],
             "error": [None, None, "CaseError: ..."]}
    fams = {f: dict(qs) for f, _, _, qs in sweep._families(table, None)}
    assert set(fams) == {"mass_loss", "fluid_pressure_drop", "steps"}           # no displacement, roof, ...
    total = fams["mass_loss"]["total"]
    assert total[:2].tolist() == [0.625, 0.25] and str(total[2]) == "nan"
    drawn = sweep.plot_sweep(table, tmp_path, ["fluid.closure", "servos.0.stress"])   # a categorical x
    assert sorted(p.name for p in drawn) == ["fluid_pressure_drop.png", "mass_loss.png", "steps.png"]
    assert all(p.read_bytes()[:4] == b"\x89PNG" for p in drawn)
    assert sweep.plot_sweep({**table, "status": ["failed"] * 3, "steps": [None] * 3,
                             **{k: [None] * 3 for k in ("mass.lost.small", "mass.lost.big",
                                                        "fluid.pressure_drop")}},
                            tmp_path / "none", ["servos.0.stress"]) == []


def test_the_goaf_case_at_the_studys_seven_stresses_resumes_and_summarises(tmp_path):
    """Issue 7's check on a reduced specimen: `seepdem sweep` of the goaf case (goaf_quick.toml,
    the 1/8-scale specimen, cut to 1,200 steps) at the study's seven overburden stresses, one of
    them interrupted first: every run done, the cut one resumed (and equal to a run that never
    stopped), one summary row per stress, the comparison plots."""
    case = CASES / "goaf" / "goaf_quick.toml"
    stresses = ["1e6", "2e6", "3e6", "4e6", "5e6", "10e6", "15e6"]
    short = ["run.steps=1200", "recorder.interval=400", "output.vtk_interval=0", "output.plots=false",
             "output.checkpoint_interval=400"]
    plan = sweep.plan_runs(case, {"servos.0.stress": stresses}, short)
    cut = tmp_path / plan[5]["name"]
    with pytest.raises(R.Interrupted):
        C.run_case(plan[5]["case"], cut, threads=1, quiet=True, _stop_at=800)
    assert (cut / R.CHECKPOINT).is_file()
    rc = cli.main(["sweep", str(case), "--param", "servos.0.stress=" + ",".join(stresses), "--out", str(tmp_path),
                   "--workers", "0", "--threads-per-run", "1", "--quiet", *sum((["--set", o] for o in short), [])])
    assert rc == 0
    runs = record(tmp_path)["runs"]
    assert [r["action"] for r in runs] == ["fresh"] * 5 + ["resumed", "fresh"]
    assert all(r["status"] == "done" for r in runs)
    table = rows(tmp_path / sweep.SUMMARY_CSV)
    assert [float(r["servos.0.stress"]) for r in table] == [float(s) for s in stresses]
    assert all(int(r["steps"]) == 1200 for r in table)
    assert {"roof_z", "disp.small.mean", "disp.big.max", "fluid.pressure_drop"} <= set(table[0])
    assert all(p.stat().st_size > 0 for p in [tmp_path / "plots" / "displacement.png",
                                              tmp_path / "plots" / "roof_displacement.png"])
    ref = tmp_path / "ref"
    C.run_case(plan[5]["case"], ref, threads=1, quiet=True)
    assert (ref / "goaf_quick.csv").read_text() == (cut / "goaf_quick.csv").read_text()
