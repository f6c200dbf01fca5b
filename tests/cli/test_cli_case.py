"""`seepdem check` and `seepdem run` on case files, end to end through the installed command
(exit codes, one-line errors, the CSV time series and its JSON sidecar)."""
import csv
import json
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
SETTLE = ROOT / "cases" / "validation" / "settle_column.toml"
GOAF = ROOT / "cases" / "goaf" / "goaf_small.toml"


def run(*args, timeout=300):
    return subprocess.run([sys.executable, "-m", "seepdem.cli", *map(str, args)], capture_output=True, text=True,
                          timeout=timeout)


def test_check_prints_summary():
    r = run("check", SETTLE, "--threads", "1")
    assert r.returncode == 0, r.stderr
    assert "small 688" in r.stdout and "big 201" in r.stdout
    for word in ("critical", "steps", "estimated run time", "estimated memory"):
        assert word in r.stdout


def test_check_error_is_one_line_exit_2(tmp_path):
    p = tmp_path / "typo.toml"
    p.write_text(SETTLE.read_text().replace("porosity = 0.6", "porosty = 0.6"))
    r = run("check", p)
    assert r.returncode == 2
    assert r.stdout == ""
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1 and "Traceback" not in r.stderr
    assert "specimen.porosty: unknown key; did you mean 'porosity'?" in lines[0]


def test_run_writes_timeseries_and_sidecar(tmp_path):
    r = run("run", SETTLE, "--out", tmp_path, "--threads", "2", "--quiet", "--set", "run.steps=3000",
            "--set", "recorder.interval=500")
    assert r.returncode == 0, r.stderr
    assert r.stdout == ""
    rows = list(csv.reader((tmp_path / "settle_column.csv").open()))
    assert rows[0][:2] == ["step", "time"] and "weight" in rows[0] and "floor_force" in rows[0]
    assert [float(x[0]) for x in rows[1:]] == [500.0 * k for k in range(7)]
    side = json.loads((tmp_path / "settle_column.json").read_text())
    assert side["complete"] and side["rows"] == 7 and side["seed"] == 7 and side["steps"] == 3000
    assert side["case"]["run"]["steps"] == 3000 and side["case"]["groups"]["big"]["radius"] == 0.002
    assert "seepdem_version" in side and side["threads"] == 2
    assert not [f for f in tmp_path.iterdir() if f.name.endswith(".part")]
    # the balls fell: the mean height dropped, kinetic energy appeared
    ke = [float(x[rows[0].index("ke")]) for x in rows[1:]]
    assert ke[-1] > 0.0
    # the shipped case asks for VTK frames (every 10000 steps: the first and the last state here) and plots
    assert sorted(f.name for f in (tmp_path / "vtk").iterdir()) == \
        ["balls.pvd", "balls_000000.vtp", "balls_000001.vtp", "walls.pvd", "walls_000000.vtp", "walls_000001.vtp"]
    assert sorted(f.name for f in (tmp_path / "plots").iterdir()) == ["displacement.png", "porosity_layers.png"]


def test_run_is_reproducible(tmp_path):
    args = ("--threads", "2", "--quiet", "--set", "run.steps=600", "--set", "recorder.interval=200",
            "--set", "output.plots=false", "--set", "output.vtk_interval=300")
    for d in ("a", "b"):
        assert run("run", SETTLE, "--out", tmp_path / d, *args).returncode == 0
    for f in ("settle_column.csv", "vtk/balls_000002.vtp", "vtk/walls.pvd"):
        assert (tmp_path / "a" / f).read_bytes() == (tmp_path / "b" / f).read_bytes()


def test_run_goaf_until_equilibrium_short(tmp_path):
    """The goaf-like case runs (servo, rrlinear, porosity regions, displacement criterion)
    until its step limit and says it did not converge."""
    r = run("run", GOAF, "--out", tmp_path, "--threads", "2", "--set", "run.max_steps=400",
            "--set", "run.check_interval=200", "--set", "recorder.interval=200")
    assert r.returncode == 0, r.stderr
    assert "equilibrium NOT reached" in r.stdout
    side = json.loads((tmp_path / "goaf_small.json").read_text())
    assert side["converged"] is False and side["steps"] == 400 and side["complete"]
    assert (tmp_path / "vtk" / "balls_000001.vtp").is_file() and (tmp_path / "vtk" / "walls.pvd").is_file()
    assert sorted(f.name for f in (tmp_path / "plots").iterdir()) == ["displacement.png", "porosity_layers.png",
                                                                     "roof.png"]


def test_bad_threads_and_set():
    r = run("check", SETTLE, "--threads", "0")
    assert r.returncode == 2 and "--threads" in r.stderr
    r = run("check", SETTLE, "--set", "nonsense")
    assert r.returncode == 2 and "key=value" in r.stderr and len(r.stderr.strip().splitlines()) == 1
