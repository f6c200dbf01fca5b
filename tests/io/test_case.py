"""Case files: schema validation (one-line errors naming the key), the docs kept in step with
the schema, the shipped cases, the Python API and the case building the same model, and the
time-series writer."""
import json
import re
from pathlib import Path

import numpy as np
import pytest

import seepdem
from seepdem import generate as gen
from seepdem.cli import main
from seepdem.io import case as C
from seepdem.io.timeseries import read_sidecar, write_timeseries

ROOT = Path(__file__).resolve().parents[2]
CASES = sorted((ROOT / "cases").rglob("*.toml"))
SETTLE = ROOT / "cases" / "validation" / "settle_column.toml"
BASE = SETTLE.read_text()


def test_cases_are_shipped():
    names = {p.name for p in CASES}
    assert "settle_column.toml" in names and "goaf_small.toml" in names


@pytest.mark.parametrize("path", CASES, ids=[p.stem for p in CASES])
def test_every_shipped_case_passes_check(path, capsys):
    assert main(["check", str(path), "--threads", "1"]) == 0
    out = capsys.readouterr().out
    if "[validation]" in path.read_text():       # a validation case: the check and its parameters
        assert "valid" in out and "validation check" in out and "tolerance" in out
    else:
        assert "valid" in out and "time step" in out and "estimated run time" in out and "memory" in out


def test_docs_generated_from_schema():
    doc = (ROOT / "docs" / "case-files.md").read_text()
    assert doc == C.schema_markdown(), "docs/case-files.md is stale: regenerate it with " \
                                       "seepdem.io.case.schema_markdown()"
    for name, sec in C.SCHEMA.items():
        for key in sec.keys:
            assert f"`{key}`" in doc
    for slot, models in seepdem.contact.SUBMODELS.items():
        for kw in models:
            assert f'`"{kw}"`' in doc
    assert "SI" in doc


def _mutate(text, old, new):
    assert old in text, old
    return text.replace(old, new, 1)


# (name, old, new, key the error must name, extra text it must contain)
BROKEN = [
    ("typo_key", "dt_factor = 0.5", "dt_factr = 0.5", "run.dt_factr", "did you mean 'dt_factor'"),
    ("typo_section", "[recorder]", "[recorde]", "[recorde]", "did you mean 'recorder'"),
    ("typo_group_key", "radius = 0.001\nfraction = 0.3", "raduis = 0.001\nfraction = 0.3",
     "groups.small.raduis", "did you mean 'radius'"),
    ("wrong_type", "porosity = 0.6", 'porosity = "loose"', "specimen.porosity", "expected a number"),
    ("wrong_type_int", "interval = 1000", "interval = 10.5", "recorder.interval", "whole number"),
    ("wrong_vector", "hi = [0.02, 0.02, 0.06]", "hi = [0.02, 0.06]", "specimen.hi", "3 numbers"),
    ("negative_size", "radius = 0.002", "radius = -0.002", "groups.big.radius", "> 0"),
    ("porosity_above_1", "porosity = 0.6", "porosity = 1.2", "specimen.porosity", "[0.26, 1)"),
    ("fractions", "fraction = 0.7", "fraction = 0.6", "groups.*.fraction", "sum to 1"),
    ("bad_choice", 'criterion = "force_ratio"', 'criterion = "force_ration"', "run.criterion",
     "did you mean 'force_ratio'"),
    ("bad_submodel", 'model = "viscous"', 'model = "viscus"', "contacts[0].damping.model",
     "did you mean 'viscous'"),
    ("bad_submodel_param", "friction = 0.5", "fricton = 0.5", "contacts[0].tangential.fricton",
     "did you mean 'friction'"),
    ("submodel_range", "normal = 0.2", "normal = 1.5", "contacts[0].damping", "Viscous.normal"),
    ("incompatible", 'tangential = { model = "linear", friction = 0.5 }',
     'tangential = { model = "mindlin", friction = 0.5 }', "contacts[0]", "Cannot use tangential model"),
    ("unknown_wall", 'wall = "zmin"', 'wall = "floor"', "measurements[1].wall", "no such wall"),
    ("two_modes", 'until = "equilibrium"', 'until = "equilibrium"\nsteps = 100', "run", "exactly one of"),
    ("no_mode", 'until = "equilibrium"', "", "run", "exactly one of"),
    ("damping_range", "local_damping = 0.3", "local_damping = 1.0", "model.local_damping", "[0, 1)"),
    ("dt_too_large", "dt_factor = 0.5", "dt = 1.0", "run.dt", "critical time step"),
    ("ball_too_big", "radius = 0.002", "radius = 0.05", "specimen", "largest radius"),
    ("fluid_no_boundary", "[recorder]", "[fluid]\ncells = [4, 4, 4]\n\n[recorder]", "fluid.boundary",
     "missing"),
]


@pytest.mark.parametrize("name,old,new,key,text", BROKEN, ids=[b[0] for b in BROKEN])
def test_broken_case_one_line_error(tmp_path, capsys, name, old, new, key, text):
    p = tmp_path / f"{name}.toml"
    p.write_text(_mutate(BASE, old, new))
    assert main(["check", str(p), "--threads", "1"]) == 2
    err = capsys.readouterr().err
    lines = err.strip().splitlines()
    assert len(lines) == 1, err
    assert lines[0].startswith("seepdem: error: ") and "Traceback" not in err
    assert key in lines[0], lines[0]
    assert text in lines[0], lines[0]


def _without_section(text, header):
    """Drop a section (its header up to the next header)."""
    return re.sub(rf"(?ms)^{re.escape(header)}\n.*?(?=^\[)", "", text)


@pytest.mark.parametrize("header,key", [("[specimen]", "[specimen]"), ("[run]", "[run]"),
                                        ("[case]", "[case]")])
def test_missing_section(tmp_path, capsys, header, key):
    p = tmp_path / "missing.toml"
    p.write_text(_without_section(BASE, header))
    assert main(["check", str(p)]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and key in err and "missing section" in err


def test_empty_groups(tmp_path, capsys):
    text = _without_section(_without_section(BASE, "[groups.small]"), "[groups.big]")
    p = tmp_path / "empty.toml"
    p.write_text(text)
    assert main(["check", str(p)]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "groups" in err


def test_missing_required_key_and_bad_toml(tmp_path, capsys):
    p = tmp_path / "a.toml"
    p.write_text(_mutate(BASE, 'name = "settle_column"', ""))
    assert main(["check", str(p)]) == 2
    assert "case.name: missing" in capsys.readouterr().err
    p.write_text(BASE + "\n[run\n")
    assert main(["check", str(p)]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "not valid TOML" in err
    assert main(["check", str(tmp_path / "nope.toml")]) == 2
    assert "cannot read" in capsys.readouterr().err


def test_warning_near_critical(tmp_path, capsys):
    p = tmp_path / "near.toml"
    p.write_text(_mutate(BASE, "dt_factor = 0.5", "dt_factor = 0.95"))
    assert main(["check", str(p)]) == 0
    err = capsys.readouterr().err
    assert "warning" in err and "run.dt_factor" in err


def test_overrides():
    case, _ = C.load_case(SETTLE, ["run.steps=123", "groups.small.fraction=0.4", "groups.big.fraction=0.6",
                                   "case.description=hello world"])
    assert case["run"]["steps"] == 123 and case["run"]["until"] is None
    assert case["groups"]["small"]["fraction"] == 0.4
    assert case["case"]["description"] == "hello world"
    with pytest.raises(C.CaseError, match="did you mean 'run'"):
        C.load_case(SETTLE, ["rnu.steps=5"])
    with pytest.raises(C.CaseError, match="run.stepz: unknown key; did you mean 'steps'"):
        C.load_case(SETTLE, ["run.stepz=5"])
    with pytest.raises(C.CaseError, match="no entry 3"):
        C.load_case(SETTLE, ["contacts.3.x=1"])


def test_check_summary_counts_match_generation():
    case, _ = C.load_case(SETTLE)
    s = C.check_case(case, threads=1)
    spec = gen.generate(C._container(case), C._size_groups(case), case["specimen"]["porosity"],
                        seed=case["case"]["seed"], method=case["specimen"]["method"])
    for name, g in spec.report.groups.items():
        assert s["balls"][name] == g.count
    assert s["dt"] == pytest.approx(0.5 * s["critical_dt"])
    assert s["steps"] == case["run"]["max_steps"] and not s["steps_exact"]
    assert s["estimated_seconds"] > 0 and s["estimated_bytes"] > 0


def test_case_builds_the_same_model_as_the_api():
    """A case is not a second implementation: the same model by hand through the public API."""
    case, _ = C.load_case(SETTLE)
    b = C.build_case(case, threads=1)
    m = seepdem.Model(threads=1)
    spec = gen.generate(gen.Box((0, 0, 0), (0.02, 0.02, 0.06)),
                        [gen.SizeGroup.fixed("small", 0.001, 0.3), gen.SizeGroup.fixed("big", 0.002, 0.7)],
                        0.6, seed=7, method="insertion")
    gen.add_specimen(m, spec, density=2600.0, walls=True)
    m.set_contact(seepdem.ContactModel(normal=seepdem.Linear(kn=1e5, kratio=2.0),
                                       damping=seepdem.Viscous(normal=0.2),
                                       tangential=seepdem.LinearSpring(0.5)))
    m.gravity = (0, 0, -9.81)
    m.local_damping = 0.3
    m.dt = 0.5 * m.critical_timestep()
    mb = b.model
    assert len(mb.balls) == len(m.balls)
    assert mb.dt == m.dt and mb.local_damping == m.local_damping
    np.testing.assert_array_equal(mb.gravity, m.gravity)
    assert sorted(mb.walls) == sorted(m.walls)
    ia, ib = np.argsort(mb.balls.id), np.argsort(m.balls.id)
    np.testing.assert_array_equal(mb.balls.position[ia], m.balls.position[ib])
    np.testing.assert_array_equal(mb.balls.mass[ia], m.balls.mass[ib])
    mb.cycle(200)
    m.cycle(200)
    ia, ib = np.argsort(mb.balls.id), np.argsort(m.balls.id)
    np.testing.assert_array_equal(mb.balls.position[ia], m.balls.position[ib])


def test_goaf_case_builds_servo_and_measurements():
    case, _ = C.load_case(ROOT / "cases" / "goaf" / "goaf_small.toml")
    b = C.build_case(case, threads=1)
    roof = b.model.walls["zmax"]
    assert roof.servo_active and roof.area == pytest.approx(0.1 * 0.05)
    assert b.model._default_model.rolling.keyword == "rrlinear"
    b.recorder.sample()
    names = b.recorder.names
    assert "porosity[2,0,4]" in names and "roof_stress" in names and "disp.small.mean" in names


def test_timeseries_atomic_and_sidecar(tmp_path):
    p = write_timeseries(tmp_path / "ts.csv", ["step", "x"], [[0, 1.5], [10, 2.5]], {"seed": 3})
    side = read_sidecar(p)
    assert side["seed"] == 3 and side["rows"] == 2 and side["complete"] and side["columns"] == ["step", "x"]
    assert side["seepdem_version"] == seepdem.__version__
    assert p.read_text().splitlines() == ["step,x", "0.0,1.5", "10.0,2.5"]
    assert not [f for f in tmp_path.iterdir() if f.name.endswith(".part")]
    p.write_text("step,x\n0.0,1.5\n")                      # truncated behind the sidecar's back
    with pytest.raises(ValueError, match="does not match its sidecar"):
        read_sidecar(p)
    with pytest.raises(ValueError, match="rows\\[0\\]"):
        write_timeseries(tmp_path / "bad.csv", ["a", "b"], [[1.0]])
    assert not (tmp_path / "bad.csv").exists()


def test_schema_defaults_are_valid():
    """Every default passes its own key's check (the docs show them)."""
    for name, sec in C.SCHEMA.items():
        for key, k in sec.keys.items():
            if k.default is not C.REQUIRED and k.default is not None and k.kind != "table":
                C._check_value(f"{name}.{key}", k, k.default)
    json.dumps({n: {k: (None if v.default is C.REQUIRED else v.default) for k, v in s.keys.items()}
                for n, s in C.SCHEMA.items()})
