"""Restart and faults of case runs: a run interrupted at step k and resumed equals the run that
never stopped, bit for bit; a deliberately unstable case stops cleanly with the message, the
output so far and a checkpoint of its last sane state."""
import json
from pathlib import Path

import pytest

from seepdem import cli
from seepdem.io import case as C
from seepdem.io import runner as R
from seepdem.io.timeseries import sidecar_path

CASES = Path(__file__).resolve().parents[2] / "cases"


def settle():
    # settle_column runs until equilibrium; a fixed number of steps makes the comparison exact
    text = (CASES / "validation" / "settle_column.toml").read_text()
    text = text.replace('until = "equilibrium"', "steps = 3000").replace("max_steps = 200000\n", "")
    text = text.replace("vtk_interval = 10000", "vtk_interval = 1000").replace("\ninterval = 1000", "\ninterval = 500")
    text = text.replace("plots = true ", "plots = false")
    return text


def write_case(tmp_path, text, name="c.toml"):
    p = tmp_path / name
    p.write_text(text)
    return p


def csv_and_last_frame(out):
    csv = (out / "settle_column.csv").read_text()
    frames = sorted((out / "vtk").glob("balls_*.vtp"))
    return csv, frames[-1].read_bytes(), len(frames)


def test_interrupted_and_resumed_run_is_bit_identical(tmp_path):
    path = write_case(tmp_path, settle())
    case, _ = C.load_case(path)
    ref = tmp_path / "ref"
    C.run_case(case, ref, threads=2, quiet=True)
    out = tmp_path / "cut"
    with pytest.raises(R.Interrupted, match="resume"):
        C.run_case(case, out, threads=2, quiet=True, _stop_at=1700)
    ck = out / R.CHECKPOINT
    assert ck.is_file()
    side = json.loads(sidecar_path(out / "settle_column.csv").read_text())
    assert side["complete"] is False and side["steps"] == 2000      # the chunk that was running ends first
    # resumed through the command line, as a user would
    assert cli.main(["run", "--resume", str(out), "--quiet"]) == 0
    assert not ck.exists()                                           # finished: nothing left to resume
    a, b = csv_and_last_frame(ref), csv_and_last_frame(out)
    assert a[0] == b[0]                 # every sample, every digit
    assert a[1] == b[1] and a[2] == b[2] == 4
    side = json.loads(sidecar_path(out / "settle_column.csv").read_text())
    assert side["complete"] is True and side["resumed"] == 1


def test_interrupt_twice_and_periodic_checkpoints(tmp_path):
    path = write_case(tmp_path, settle().replace("[output]", "[output]\ncheckpoint_interval = 1000"))
    case, _ = C.load_case(path)
    ref = tmp_path / "ref"
    C.run_case(case, ref, threads=1, quiet=True)
    out = tmp_path / "cut"
    with pytest.raises(R.Interrupted):
        C.run_case(case, out, threads=1, quiet=True, _stop_at=900)
    with pytest.raises(R.Interrupted):
        R.resume_run(out, quiet=True, _stop_at=2100)
    R.resume_run(out, quiet=True)
    assert csv_and_last_frame(ref)[0] == csv_and_last_frame(out)[0]


def test_resume_without_checkpoint_is_a_clear_error(tmp_path, capsys):
    assert cli.main(["run", "--resume", str(tmp_path), "--quiet"]) == 2
    assert "no checkpoint.pkl to resume from" in capsys.readouterr().err
    assert cli.main(["run", "--resume", str(tmp_path), str(tmp_path / "x.toml")]) == 2
    assert "give no case file" in capsys.readouterr().err


def test_unstable_case_stops_with_message_output_and_checkpoint(tmp_path, capsys):
    text = settle().replace("dt_factor = 0.5", "dt = 2e-4\nallow_large_dt = true").replace(
        "steps = 3000", "steps = 200000")
    path = write_case(tmp_path, text)
    out = tmp_path / "blow"
    assert cli.main(["run", str(path), "--out", str(out), "--quiet", "--threads", "1"]) == 3
    err = capsys.readouterr().err
    assert "the run diverged: ball id" in err and "at step" in err and "time step too large" in err
    side = json.loads(sidecar_path(out / "settle_column.csv").read_text())
    assert side["complete"] is False
    # the checkpoint holds a sane state from before the blow-up, and can be inspected
    state = R.read_pickle(out / R.CHECKPOINT)
    m = state["built"].model
    assert R.check_divergence(m) is None and m.step < side["steps"]


def test_summary_table_lists_every_quantity_start_and_end():
    import numpy as np
    cols = {"step": np.array([0.0, 100.0]), "time": np.array([0.0, 1e-4]),
            "roof_z": np.array([0.05, 0.0407]), "porosity[0,0,0]": np.array([0.6, 0.5]),
            "porosity[0,0,1]": np.array([0.5, 0.3]), "fluid.flow_rate": np.array([np.nan, 2.5e-4])}
    t = R.summary_table(cols).splitlines()
    assert t[0].split() == ["quantity", "start", "end", "end", "min", "..", "max"]
    row = {ln.split()[0]: ln.split() for ln in t[2:-1]}
    assert row["roof_z"][1:] == ["0.05", "0.0407"]
    assert row["porosity"][1:] == ["(mean", "of", "2)", "0.55", "0.4", "0.3", "..", "0.5"]
    assert row["fluid.flow_rate"][1:] == ["nan", "0.00025"]
    assert "step 100" in t[-1]


def test_coupled_run_resumed_between_flow_solves_is_bit_identical(tmp_path):
    """The checkpoint falls between two flow solves (step 250, solves every 100): the fluid
    fields of the last solve travel with the engine state."""
    over = ["run.until=", "run.steps=1200", "recorder.interval=250", "output.vtk_interval=0", "output.plots=false"]
    case, _ = C.load_case(CASES / "goaf" / "goaf_quick.toml", overrides=over)
    assert case["fluid"]["solve_interval"] == 100
    C.run_case(case, tmp_path / "ref", threads=2, quiet=True)
    with pytest.raises(R.Interrupted, match="at step 250"):
        C.run_case(case, tmp_path / "cut", threads=2, quiet=True, _stop_at=200)
    R.resume_run(tmp_path / "cut", quiet=True)
    a = (tmp_path / "ref" / "goaf_quick.csv").read_text()
    assert a == (tmp_path / "cut" / "goaf_quick.csv").read_text()
    assert "fluid.pressure_drop" in a.splitlines()[0]
