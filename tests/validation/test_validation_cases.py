"""Validation cases (cases/validation/*.toml with [validation], cases/goaf/goaf_error_analysis.toml)
run through the command line: each check meets its analytic reference within its tolerance,
writes its CSV, PNG and validation.json, fails (exit 1) when the tolerance is tightened below the
error, and refuses bad input with one line naming the key."""
import csv
import json
import math
import subprocess
import sys
from pathlib import Path

import pytest

from seepdem.io import case as C
from seepdem.validation.checks import CHECKS

ROOT = Path(__file__).resolve().parents[2]
VALIDATION = sorted(p for p in (ROOT / "cases").rglob("*.toml") if "[validation]" in p.read_text())
ERROR_ANALYSIS = ROOT / "cases" / "goaf" / "goaf_error_analysis.toml"


def run(*args, timeout=600):
    return subprocess.run([sys.executable, "-m", "seepdem.cli", *map(str, args)], capture_output=True, text=True,
                          timeout=timeout)


def test_every_check_has_a_shipped_case():
    shipped = {C.load_case(p)[0]["validation"]["check"] for p in VALIDATION}
    assert shipped == set(CHECKS)
    assert ERROR_ANALYSIS in VALIDATION


@pytest.mark.parametrize("path", [p for p in VALIDATION if p != ERROR_ANALYSIS],
                         ids=[p.stem for p in VALIDATION if p != ERROR_ANALYSIS])
def test_validation_case_passes(path, tmp_path):
    out = tmp_path / "out"
    r = run("run", path, "--out", out, "--threads", "1")
    assert r.returncode == 0, r.stderr + r.stdout
    assert ": PASS" in r.stdout
    doc = json.loads((out / "validation.json").read_text())
    res = doc["result"]
    assert res["passed"] is True
    assert res["error"] == pytest.approx(res["simulated"] / res["reference"] - 1.0, rel=1e-12, abs=1e-15)
    assert abs(res["error"]) <= res["tolerance"]
    assert doc["case"]["validation"]["check"] == res["check"]
    for f in res["files"]:
        assert (out / f).stat().st_size > 0
    assert any(f.endswith(".png") for f in res["files"]) and any(f.endswith(".csv") for f in res["files"])
    with (out / f"{res['check']}.csv").open() as fh:
        rows = list(csv.reader(fh))
    assert len(rows) > 2 and all(math.isfinite(float(x)) for x in rows[-1])


def test_a_tolerance_below_the_error_fails(tmp_path):
    """The rolling check's error is not zero (the stop is detected every 50 steps), so a tolerance
    far below it must fail with exit 1 and say FAIL."""
    r = run("run", ROOT / "cases" / "validation" / "rolling_resistance.toml", "--out", tmp_path / "o",
            "--set", "validation.tolerance=1e-9", "--threads", "1")
    assert r.returncode == 1, r.stderr + r.stdout
    assert ": FAIL" in r.stdout
    assert json.loads((tmp_path / "o" / "validation.json").read_text())["result"]["passed"] is False


def test_error_analysis_case_reduced(tmp_path):
    """The study case on a reduced table: the whole table is written (every R x porosity x method),
    the exact method stays within 5 % and beats the uncorrected centre method at R = 2, porosity 0.2."""
    out = tmp_path / "ea"
    r = run("run", ERROR_ANALYSIS, "--out", out, "--set", "validation.ratios=[2.0, 5.0]",
            "--set", "validation.porosities=[0.2, 0.4]", "--set", "validation.width_d=10.0",
            "--set", "validation.length_d=20.0")
    assert r.returncode == 0, r.stderr + r.stdout
    with (out / "error_analysis.csv").open() as fh:
        rows = list(csv.DictReader(fh))
    assert len(rows) == 2 * 2 * 3
    by = {(float(x["ratio"]), float(x["target_porosity"]), x["method"]): x for x in rows}

    def err(x):
        return max(abs(float(x["velocity_error"])), abs(float(x["drag_error"])))
    assert all(err(by[(R, p, "exact")]) < 0.05 for R in (2.0, 5.0) for p in (0.2, 0.4))
    assert err(by[(2.0, 0.2, "centre")]) > err(by[(2.0, 0.2, "exact")])
    for f in ("error_analysis.md", "error_analysis.png", "error_vs_porosity.png", "validation.json"):
        assert (out / f).stat().st_size > 0
    res = json.loads((out / "validation.json").read_text())["result"]
    worst = max(err(by[(R, p, "exact")]) for R in (2.0, 5.0) for p in (0.2, 0.4))
    assert abs(res["error"]) == pytest.approx(worst, rel=1e-12)


@pytest.mark.parametrize("sets,key,text", [
    (["validation.radiuss=0.01"], "validation.radiuss", "did you mean 'radius'"),
    (["validation.check=\"hertz_impakt\""], "validation.check", "did you mean 'hertz_impact'"),
    (["validation.radius=-0.01"], "validation.radius", "must be a number > 0"),
    (["validation.poisson=0.7"], "validation.poisson", "must lie in (-1, 0.5)"),
    (["validation.radius=\"big\""], "validation.radius", "expected a number"),
    (["run.steps=10"], "[run]", "not read by a validation case"),
])
def test_bad_validation_input_is_refused(sets, key, text):
    args = ["check", ROOT / "cases" / "validation" / "hertz_impact.toml"]
    for s in sets:
        args += ["--set", s]
    r = run(*args)
    assert r.returncode == 2
    line = r.stderr.strip()
    assert len(line.splitlines()) == 1 and key in line and text in line, line


def test_check_prints_the_parameters():
    r = run("check", ERROR_ANALYSIS)
    assert r.returncode == 0, r.stderr
    assert "'error_analysis'" in r.stdout and "ratios" in r.stdout and "[1.0, 2.0, 3.0, 5.0, 10.0, 20.0]" in r.stdout
