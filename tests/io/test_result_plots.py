"""PNG plots (seepdem.io.plots): the columns each plot finds, valid non-blank PNG files, plots
without their columns skipped, and the CSV + sidecar entry point."""
import numpy as np
import pytest

from seepdem.io import plots as P
from seepdem.io.timeseries import write_timeseries

pytest.importorskip("matplotlib")
PNG = b"\x89PNG\r\n\x1a\n"


def synthetic(n=6):
    t = np.linspace(0.0, 0.05, n)
    cols = {"step": np.arange(n) * 100.0, "time": t}
    for g, s in (("small", 1.0), ("big", 0.5)):
        cols[f"disp.{g}.mean"] = s * t
        cols[f"disp.{g}.max"] = 2 * s * t
        cols[f"mass.remaining.{g}"] = 1.0 - s * t
        cols[f"mass.lost.{g}"] = s * t
    for i in range(2):
        for k in range(3):
            cols[f"porosity[{i},0,{k}]"] = 0.5 + 0.01 * k + 0.001 * i - t
    cols["roof_z"] = 0.05 + t ** 2
    cols["roof_stress"] = 1e6 * (1 + t)
    for k in range(4):
        cols[f"fluid.pressure_profile[{k}]"] = (3 - k) * 100.0 * (1 + t)
    return cols


def check_png(path):
    data = path.read_bytes()
    assert data[:8] == PNG and len(data) > 5000
    from matplotlib.image import imread
    img = imread(path)
    assert img.shape[0] > 200 and img.shape[1] > 400
    assert img[..., :3].std() > 0.05                     # lines and labels, not a blank canvas


def test_every_plot_drawn(tmp_path):
    cols = synthetic()
    files = P.plot_results(cols, tmp_path, profile_positions=[0.025, 0.075, 0.125, 0.175])
    assert set(files) == {"displacement", "porosity_layers", "roof", "mass_loss", "pressure_profile"}
    for name, f in files.items():
        assert f == tmp_path / f"{name}.png"
        check_png(f)
    assert not [f for f in tmp_path.iterdir() if f.name.endswith(".part")]


def test_found_columns():
    s = P.find_series(synthetic())
    assert s["displacement"] == {"small": ("disp.small.mean", "disp.small.max"),
                                 "big": ("disp.big.mean", "disp.big.max")}
    assert s["porosity_layers"] == {k: [f"porosity[0,0,{k}]", f"porosity[1,0,{k}]"] for k in range(3)}
    assert P.find_series(synthetic(), layer_axis=0)["porosity_layers"] == \
        {i: [f"porosity[{i},0,{k}]" for k in range(3)] for i in range(2)}
    assert s["roof"] == ("roof_z", "roof_stress")
    assert s["mass_loss"] == {"small": "mass.lost.small", "big": "mass.lost.big"}
    assert s["pressure_profile"] == [f"fluid.pressure_profile[{k}]" for k in range(4)]


def test_missing_columns_are_skipped(tmp_path):
    cols = {k: v for k, v in synthetic().items() if k in ("step", "time") or k.startswith("disp.")}
    files = P.plot_results(cols, tmp_path)
    assert list(files) == ["displacement"]
    assert sorted(f.name for f in tmp_path.iterdir()) == ["displacement.png"]
    assert P.plot_results({"step": np.zeros(3), "time": np.arange(3.0)}, tmp_path / "none") == {}
    assert not (tmp_path / "none").exists()
    one = {k: v[:1] for k, v in synthetic().items()}            # a single sample: no curves over time
    assert list(P.plot_results(one, tmp_path / "one")) == ["pressure_profile"]
    with pytest.raises(ValueError, match="layer_axis = 3"):
        P.plot_results(cols, tmp_path, layer_axis=3)


def test_case_measurement_kinds_find_columns(tmp_path):
    cols = synthetic()
    cols = {k.replace("porosity[", "phi[").replace("roof_z", "top").replace("disp.", "u."): v
            for k, v in cols.items()}
    assert P.find_series(cols)["porosity_layers"] == {}          # names alone do not say it
    case = {"measurements": [{"name": "phi", "kind": "porosity"}, {"name": "u", "kind": "displacement"},
                             {"name": "top", "kind": "wall", "wall": "zmax", "quantity": "position_z"},
                             {"name": "mass", "kind": "mass"}],
            "servos": [{"wall": "zmax"}], "model": {"gravity": [0.0, -9.81, 0.0]}}
    s = P.find_series(cols, case)
    assert list(s["porosity_layers"]) == [0, 1, 2] and s["roof"] == ("top", None)
    assert set(s["displacement"]) == {"small", "big"} and set(s["mass_loss"]) == {"small", "big"}
    rows = np.column_stack(list(cols.values())).tolist()
    csv = write_timeseries(tmp_path / "run.csv", list(cols), rows, {"case": case})
    files = P.plot_timeseries(csv)                                # gravity along y: layers along y
    assert set(files) == {"displacement", "porosity_layers", "roof", "mass_loss", "pressure_profile"}
    for f in files.values():
        check_png(f)
