"""The command line: info and the README demo (small)."""
import json
import subprocess
import sys


def run(*args):
    return subprocess.run([sys.executable, "-m", "seepdem.cli", *args], capture_output=True, text=True, timeout=600)


def test_info():
    r = run("info")
    assert r.returncode == 0
    assert "OpenMP" in r.stdout and "threads" in r.stdout


def test_demo_runs_and_writes(tmp_path):
    """The CLI demo end to end on a small specimen (the settling physics itself is tested
    against the weight in tests/walls)."""
    r = run("demo", "--out", str(tmp_path), "--balls", "800", "--steps", "60000", "--quiet")
    assert r.returncode == 0, r.stderr
    assert "particle-steps/s" in r.stdout
    s = json.loads((tmp_path / "demo_summary.json").read_text())
    assert s["balls"] == 800
    assert sum(s["balls_per_group"].values()) == 800
    assert s["steps"] == 60000
    lines = (tmp_path / "demo_timeseries.csv").read_text().splitlines()
    assert lines[0].startswith("time_s,")
    assert len(lines) == 1 + 60000 // 5000
    heights = [float(row.split(",")[-1]) for row in lines[1:]]
    assert heights[-1] < heights[0]          # it fell
    assert not list(tmp_path.glob("*.part"))


def test_bad_argument_exit_code(tmp_path):
    r = run("demo", "--out", str(tmp_path), "--balls", "-5")
    assert r.returncode == 2
    assert "Traceback" not in r.stderr
