"""PNG plots of the standard results, from the columns of a time series.

The columns are those ``measure.Recorder`` writes (``io.timeseries`` CSV):

- ``displacement.png``: mean (solid) and maximum (dashed) displacement of every group, from
  the columns ``<name>.<group>.mean`` / ``.max`` of a displacement quantity;
- ``porosity_layers.png``: porosity of every monitoring layer, the regions ``<name>[i,j,k]`` of a
  porosity grid averaged over the layer, layers along ``layer_axis``;
- ``roof.png``: displacement of the servo wall (its position column less the first value) and,
  when recorded, its stress;
- ``mass_loss.png``: mass lost per group ``<name>.lost.<group>`` and in total;
- ``pressure_profile.png``: the fluid pressure along the flow axis ``<name>.pressure_profile[k]``
  at a few times (positions from ``profile_positions``, else the layer index).

A plot whose columns are absent is skipped, never an error. With a case (the ``case`` of a
sidecar), the columns are found from the measurement kinds; without one, from the column names.
matplotlib is imported only when a plot is drawn, and only its object-oriented Agg canvas is used
(no pyplot, no change to the global backend).
"""
from __future__ import annotations

import csv
import json
import re
from pathlib import Path

import numpy as np

__all__ = ["find_series", "plot_results", "plot_timeseries", "read_columns"]

_REGION = re.compile(r"^(?P<name>.+)\[(?P<i>\d+),(?P<j>\d+),(?P<k>\d+)\]$")
_DISP = re.compile(r"^(?P<name>.+)\.(?P<group>[^.]+)\.(?P<stat>mean|max)$")
_LOST = re.compile(r"^(?P<name>.+)\.lost\.(?P<group>[^.]+)$")
_PROFILE = re.compile(r"^(?P<name>.+)\.pressure_profile\[(?P<k>\d+)\]$")


def read_columns(path) -> dict[str, np.ndarray]:
    """Column name -> (samples,) array of a time-series CSV."""
    with Path(path).open(newline="") as fh:
        rows = list(csv.reader(fh))
    if not rows:
        return {}
    data = np.array([[float(x) for x in r] for r in rows[1:]], dtype=float).reshape(-1, len(rows[0]))
    return {name: data[:, i] for i, name in enumerate(rows[0])}


def _measurements(case, kind):
    return [q for q in (case or {}).get("measurements", []) if q.get("kind") == kind]


def find_series(columns: dict, case: dict | None = None, layer_axis: int = 2) -> dict:
    """What each standard plot would draw (the columns it found; empty entries are skipped):
    ``displacement`` {group: (mean column, max column)}, ``porosity_layers`` {layer: [columns]},
    ``roof`` (position column or None, stress column or None), ``mass_loss`` {group: column},
    ``pressure_profile`` [columns by layer]."""
    names = [n for n in columns if n not in ("step", "time")]
    out: dict = {}

    def pick(kind, pattern, fallback):
        """Columns matching ``pattern`` whose quantity is a measurement of ``kind``."""
        qs = _measurements(case, kind)
        allowed = {q["name"] for q in qs} if case is not None else None
        hits = []
        for n in names:
            mt = pattern.match(n)
            if mt and (mt["name"] in allowed if allowed is not None else fallback(mt["name"])):
                hits.append((n, mt))
        return hits

    disp: dict = {}
    for n, mt in pick("displacement", _DISP, lambda s: "disp" in s):
        disp.setdefault(mt["group"], [None, None])[0 if mt["stat"] == "mean" else 1] = n
    out["displacement"] = {g: tuple(v) for g, v in disp.items()}

    layers: dict = {}
    for n, mt in pick("porosity", _REGION, lambda s: "poros" in s):
        layers.setdefault(int(mt["ijk"[layer_axis]]), []).append(n)
    out["porosity_layers"] = dict(sorted(layers.items()))

    pos = stress = None
    if case is not None:
        servo_walls = [s["wall"] for s in case.get("servos", [])]
        walls = [q for q in _measurements(case, "wall") if q.get("wall") in servo_walls]
        for q in walls:
            if q["name"] in columns and q["quantity"].startswith("position_") and pos is None:
                pos = q["name"]
        for q in walls:
            if q["name"] in columns and q["quantity"] == "stress" and stress is None:
                stress = q["name"]
    else:
        pos = next((n for n in names if n.startswith("roof") and n.endswith(("_z", "_x", "_y"))), None)
        stress = next((n for n in names if n.startswith("roof") and "stress" in n), None)
    out["roof"] = (pos, stress) if pos or stress else ()

    out["mass_loss"] = {mt["group"]: n for n, mt in pick("mass", _LOST, lambda s: True)}
    prof = sorted(((int(mt["k"]), n) for n, mt in ((n, _PROFILE.match(n)) for n in names) if mt))
    out["pressure_profile"] = [n for _, n in prof]
    return out


def _figure(title, xlabel, ylabel, nrows=1):
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure
    fig = Figure(figsize=(7.0, 3.2 * nrows + 0.8), dpi=110, layout="constrained")
    FigureCanvasAgg(fig)
    axes = fig.subplots(nrows, 1, sharex=True, squeeze=False)[:, 0]
    axes[0].set_title(title)
    for ax in axes:
        ax.grid(True, alpha=0.3)
        ax.set_ylabel(ylabel)
    axes[-1].set_xlabel(xlabel)
    return fig, axes


def save_png(fig, path: Path) -> Path:
    """Save a figure as PNG through a temporary file and a rename (io.atomic)."""
    from .atomic import atomic_write
    return atomic_write(path, lambda fh: fig.savefig(fh, format="png"))


def plot_results(columns: dict, out_dir, *, case: dict | None = None, layer_axis: int = 2,
                 profile_positions=None, axis_name: str | None = None) -> dict[str, Path]:
    """Draw the standard plots (module notes) into ``out_dir``; returns plot name -> PNG file
    for those drawn (a plot without its columns, or with fewer than two samples for a curve over
    time, is left out).

    Args:
        columns: column name -> (samples,) array (``Recorder.columns`` or ``read_columns``).
        out_dir: folder for the PNG files (created).
        case: the resolved case (a sidecar's ``case``): finds the columns by measurement kind.
        layer_axis: the axis (0, 1, 2) along which porosity regions form layers (the flow axis).
        profile_positions: coordinates [m] of the pressure-profile layers along the flow axis.
        axis_name: name of the flow axis for labels (default from ``layer_axis``).
    """
    if layer_axis not in (0, 1, 2):
        raise ValueError(f"layer_axis = {layer_axis!r}: must be 0, 1 or 2 (x, y, z)")
    out_dir = Path(out_dir)
    found = find_series(columns, case, layer_axis)
    t = np.asarray(columns.get("time", []), float)
    axis_name = axis_name or "xyz"[layer_axis]
    drawn: dict[str, Path] = {}
    over_time = len(t) >= 2

    def done(name, fig):
        out_dir.mkdir(parents=True, exist_ok=True)
        drawn[name] = save_png(fig, out_dir / f"{name}.png")

    if over_time and found["displacement"]:
        fig, (ax,) = _figure("Displacement per group", "time [s]", "displacement [m]")
        for g, (mean, mx) in found["displacement"].items():
            line = None
            if mean:
                (line,) = ax.plot(t, columns[mean], label=f"{g} mean")
            if mx:
                ax.plot(t, columns[mx], "--", color=line.get_color() if line else None, label=f"{g} max")
        ax.legend(fontsize="small", ncol=2)
        done("displacement", fig)

    if over_time and found["porosity_layers"]:
        fig, (ax,) = _figure(f"Porosity per monitoring layer (layers along {axis_name})", "time [s]",
                             "porosity [-]")
        for layer, cols in found["porosity_layers"].items():
            ax.plot(t, np.mean([columns[c] for c in cols], axis=0), label=f"layer {layer}")
        ax.legend(fontsize="small", ncol=2)
        done("porosity_layers", fig)

    if over_time and found["roof"]:
        pos, stress = found["roof"]
        panels = [p for p in (pos, stress) if p]
        fig, axes = _figure("Roof (servo wall)", "time [s]", "", nrows=len(panels))
        k = 0
        if pos:
            axes[k].plot(t, columns[pos] - columns[pos][0])
            axes[k].set_ylabel(f"{pos} - initial [m]")
            k += 1
        if stress:
            axes[k].plot(t, columns[stress], color="C3")
            axes[k].set_ylabel(f"{stress} [Pa]")
        done("roof", fig)

    if over_time and found["mass_loss"]:
        fig, (ax,) = _figure("Mass lost through outlets", "time [s]", "mass lost [kg]")
        total = 0.0
        for g, c in found["mass_loss"].items():
            ax.plot(t, columns[c], label=g)
            total = total + columns[c]
        if len(found["mass_loss"]) > 1:
            ax.plot(t, total, "k", lw=2, label="total")
        ax.legend(fontsize="small")
        done("mass_loss", fig)

    prof = found["pressure_profile"]
    rows = [i for i in range(len(t)) if prof and np.all(np.isfinite([columns[c][i] for c in prof]))]
    if rows:                                     # samples before the first solve are NaN
        x = np.arange(len(prof), dtype=float) if profile_positions is None else \
            np.asarray(profile_positions, float)
        if len(x) != len(prof):
            raise ValueError(f"profile_positions: {len(x)} values for {len(prof)} profile columns")
        fig, (ax,) = _figure("Pressure along the flow axis",
                             f"{axis_name} [m]" if profile_positions is not None else "layer",
                             "total pressure, layer mean [Pa]")
        picks = sorted({rows[0], rows[len(rows) // 2], rows[-1]})
        for i in picks:
            ax.plot(x, [columns[c][i] for c in prof], "o-", label=f"t = {t[i]:.4g} s")
        ax.legend(fontsize="small")
        done("pressure_profile", fig)
    return drawn


def plot_timeseries(csv_path, out_dir=None) -> dict[str, Path]:
    """``plot_results`` on a time-series CSV and its JSON sidecar (case, flow axis, profile
    positions), into ``out_dir`` (default: the CSV's folder)."""
    csv_path = Path(csv_path)
    side_path = csv_path.with_suffix(".json")
    meta = json.loads(side_path.read_text()) if side_path.exists() else {}
    fluid = meta.get("fluid") or {}
    axis = fluid.get("axis", _gravity_axis(meta.get("case")))
    return plot_results(read_columns(csv_path), out_dir if out_dir is not None else csv_path.parent,
                        case=meta.get("case"), layer_axis=axis,
                        profile_positions=fluid.get("profile_positions"))


def _gravity_axis(case) -> int:
    """The axis of the case's gravity (z without one)."""
    g = np.abs(np.asarray(((case or {}).get("model") or {}).get("gravity") or [0, 0, 0], float))
    return int(np.argmax(g)) if np.any(g > 0) else 2
