"""Case files: a TOML description of a DEM simulation, validated before anything runs.

The schema (``SCHEMA``) is data: every section, key, type, default, unit and allowed range is
declared once here, and the same declaration drives the validation, the defaults of the
resolved case and the documentation (``schema_markdown()`` generates docs/case-files.md; a
test keeps the two identical).  Contact sub-models are not redeclared: their keywords and
parameters come from :data:`seepdem.contact.SUBMODELS` and the dataclass fields, and their
ranges are checked by the dataclasses themselves.

A case is not a second implementation: :func:`build_case` only calls the public API
(``Model``, ``Model.add_wall`` / ``add_box_walls``, ``generate.generate`` /
``add_specimen``, ``ContactModel``, ``Wall.servo``, ``Model.add_outlet``, ``measure.*``,
``coupling.Coupling`` for a ``[fluid]`` section).

Errors are :class:`CaseError` (a ValueError) with one line that names the key
(``run.stepz: unknown key; did you mean 'steps'?``); warnings are returned as strings.
``run_case`` also writes what ``[output]`` asks for: VTK frames (``io.vtk``), PNG plots
(``io.plots``) and a progress line (``io.progress``).
"""
from __future__ import annotations

import copy
import difflib
import math
import sys
import time
import tomllib
from functools import partial
from collections.abc import Mapping
from dataclasses import MISSING, dataclass, fields
from pathlib import Path
from typing import Any

import numpy as np

from ..contact import SUBMODELS, ContactModel, Material, mix

__all__ = ["CaseError", "SCHEMA", "build_case", "check_case", "flow_axis", "fluid_grid", "load_case",
           "resolve", "run_case", "schema_markdown"]


class CaseError(ValueError):
    """An invalid case file; the message is one line that names the key."""

    def __init__(self, msg: str):
        super().__init__(" ".join(str(msg).split()))


REQUIRED = object()


@dataclass(frozen=True)
class Key:
    """One key of a section: kind in float, int, str, bool, vec3, vec2, int3, strs, table."""

    kind: str
    default: Any = REQUIRED
    doc: str = ""
    unit: str = ""
    lo: float | None = None
    hi: float | None = None
    lo_open: bool = False
    hi_open: bool = False
    choices: tuple | None = None


@dataclass(frozen=True)
class Section:
    """form: "table" ([name]), "array" ([[name]]) or "named" ([name.<label>], a table of tables)."""

    doc: str
    keys: dict
    form: str = "table"
    required: bool = False


def _k(kind, default=REQUIRED, doc="", unit="", **kw):
    return Key(kind, default, doc, unit, **kw)


SLOTS = tuple(SUBMODELS)          # normal, damping, tangential, rolling, twisting, cohesion, bond

SCHEMA: dict[str, Section] = {
    "case": Section("What the case is.", {
        "name": _k("str", doc="name of the case (default output folder)"),
        "description": _k("str", "", "free text"),
        "seed": _k("int", 0, "seed of every random draw (specimen generation)", lo=0),
    }, required=True),
    "model": Section("Global model settings.", {
        "gravity": _k("vec3", [0.0, 0.0, -9.81], "gravitational acceleration", "m/s^2"),
        "local_damping": _k("float", 0.7, "PFC local damping coefficient", "-", lo=0.0, hi=1.0, hi_open=True),
        "skin": _k("float/str", "auto", "neighbour-list skin, fixed; or \"auto\": chosen at every neighbour "
                   "build from the measured drift, starting from half the smallest radius (`Model.skin`)", "m",
                   lo=0.0, lo_open=True, choices=("auto",)),
        "threads": _k("int", None, "OpenMP threads (default: all cores; `--threads` overrides)", lo=1),
    }),
    "walls": Section("Walls: `kind = \"box\"` (six inward planes xmin ... zmax on [lo, hi], names prefixed "
                     "by `prefix`), `\"plane\"` (infinite, normal towards the balls), `\"rectangle\"` "
                     "(finite, two-sided) or `\"cylinder\"` (holds the balls inside it: `point` on the axis, "
                     "`axis`, `radius`, optional `zmin`/`zmax` along the axis from `point`). Planes and "
                     "rectangles may have an opening (`hole_radius` or `hole_size`).", {
        "kind": _k("str", doc="wall kind", choices=("box", "plane", "rectangle", "cylinder")),
        "name": _k("str", None, "wall name (plane, rectangle)"),
        "prefix": _k("str", "", "name prefix (box)"),
        "lo": _k("vec3", None, "lower corner (box)", "m"),
        "hi": _k("vec3", None, "upper corner (box)", "m"),
        "point": _k("vec3", None, "a point of the plane / centre of the rectangle / a point of the "
                                  "cylinder's axis", "m"),
        "normal": _k("vec3", None, "unit normal (towards the balls for a plane)", "-"),
        "size": _k("vec2", None, "rectangle sides (a along axis, b across)", "m", lo=0.0, lo_open=True),
        "axis": _k("vec3", None, "in-plane direction of side a (rectangle); the axis (cylinder, default "
                                 "[0, 0, 1])", "-"),
        "radius": _k("float", None, "cylinder radius", "m", lo=0.0, lo_open=True),
        "zmin": _k("float", None, "cylinder: start along the axis from point (default: open)", "m"),
        "zmax": _k("float", None, "cylinder: end along the axis from point (default: open)", "m"),
        "hole_radius": _k("float", None, "circular opening radius", "m", lo=0.0, lo_open=True),
        "hole_size": _k("vec2", None, "rectangular opening sides", "m", lo=0.0, lo_open=True),
        "hole_center": _k("vec3", None, "opening centre (a point of the plane; default point)", "m"),
        "screen": _k("float", None, "a screen (sieve) of this opening radius: balls smaller than it pass through "
                                    "the wall anywhere (an outlet mesh; an [[outlets]] box behind it removes "
                                    "them), larger ones rest on it (plane, rectangle)", "m", lo=0.0, lo_open=True),
    }, form="array"),
    "specimen": Section("The container the groups are generated in (`seepdem.generate.generate`).", {
        "container": _k("str", "box", "container shape", choices=("box", "cylinder")),
        "lo": _k("vec3", None, "lower corner (box)", "m"),
        "hi": _k("vec3", None, "upper corner (box)", "m"),
        "center": _k("vec2", None, "axis (x, y) (cylinder)", "m"),
        "radius": _k("float", None, "radius (cylinder)", "m", lo=0.0, lo_open=True),
        "zmin": _k("float", None, "bottom (cylinder)", "m"),
        "zmax": _k("float", None, "top (cylinder)", "m"),
        "porosity": _k("float", doc="target porosity n = 1 - V_solid / V_container", unit="-", lo=0.26, hi=1.0,
                       hi_open=True),
        "method": _k("str", "auto", "placement method", choices=("auto", "insertion", "expansion")),
        "walls": _k("bool", True, "add the container's walls (box: xmin ... zmax; cylinder: `floor` "
                                  "(plane at zmin), `side` (the cylinder wall) and `piston` (plane at zmax, "
                                  "the lid a servo loads))"),
        "hole_radius": _k("float", None, "cylinder: a circular opening in the floor (an outlet screen; balls "
                                         "smaller than it pass, an [[outlets]] box below removes them)", "m",
                          lo=0.0, lo_open=True),
        "hole_center": _k("vec2", None, "cylinder: (x, y) of the floor opening (default: the axis)", "m"),
        "max_overlap": _k("float", 0.01, "expansion: largest overlap / smaller radius", "-", lo=0.0, hi=0.5,
                          lo_open=True),
    }, required=True),
    "groups": Section("Size groups, one table per group (`[groups.small]`); give `radius` (one size), "
                      "`rmin` + `rmax` (uniform) or `mean` + `std` (normal, optionally truncated by rmin/rmax).",
                      {
        "fraction": _k("float", doc="share of the solid volume (all groups sum to 1)", unit="-", lo=0.0, hi=1.0,
                       lo_open=True),
        "radius": _k("float", None, "radius (fixed size)", "m", lo=0.0, lo_open=True),
        "rmin": _k("float", None, "smallest radius", "m", lo=0.0, lo_open=True),
        "rmax": _k("float", None, "largest radius", "m", lo=0.0, lo_open=True),
        "mean": _k("float", None, "mean radius (normal)", "m", lo=0.0, lo_open=True),
        "std": _k("float", None, "standard deviation of the radius (normal)", "m", lo=0.0, lo_open=True),
        "density": _k("float", 2600.0, "particle density", "kg/m^3", lo=0.0, lo_open=True),
        "body_force": _k("vec3", None, "body force per unit mass on the group's balls, on top of gravity (the "
                                       "inrush study's axial load by a body force)", "N/kg"),
    }, form="named", required=True),
    "contacts": Section("Contact models. `between = [\"a\", \"b\"]` names a pair of groups (`\"wall\"`: the "
                        "walls); without it the model applies to every pair not named elsewhere. Each slot is "
                        "a table `{ model = \"<keyword>\", <parameter> = value, ... }`; the keywords and "
                        "parameters are listed below (seepdem.contact.SUBMODELS).", {
        "between": _k("strs", None, "two group names (default: every pair)"),
        **{slot: _k("table", REQUIRED if slot == "normal" else None, f"{slot} sub-model") for slot in SLOTS},
        "no_tension": _k("bool", False, "dashpot never pulls (full dashpot otherwise)"),
    }, form="array"),
    "materials": Section("Contact properties per group (`[materials.<group>]`, `\"wall\"` for the walls). A pair "
                         "of groups that both have a material gets the model mixed from the two "
                         "(seepdem.mix: linear springs in series as PFC, Hertz-Mindlin E*/G* as LIGGGHTS, the "
                         "smaller friction, the geometric mean of the restitutions), unless a [[contacts]] "
                         "table with `between` names the pair. Give either kn (linear springs) or young + "
                         "poisson (Hertz-Mindlin).", {
        "kn": _k("float", None, "normal stiffness of this body (a pair: kn1 kn2 / (kn1 + kn2))", "N/m", lo=0.0,
                 lo_open=True),
        "ks": _k("float", None, "shear stiffness of this body (default kn)", "N/m", lo=0.0, lo_open=True),
        "young": _k("float", None, "Young's modulus (Hertz-Mindlin)", "Pa", lo=0.0, lo_open=True),
        "poisson": _k("float", None, "Poisson's ratio (Hertz-Mindlin)", "-", lo=0.0, hi=0.5, hi_open=True),
        "friction": _k("float", 0.0, "Coulomb friction (a pair: the smaller)", "-", lo=0.0),
        "rolling_friction": _k("float", None, "rolling friction mu_r (rrlinear for springs, epsd for Hertz; a "
                                              "pair: the smaller); none: no rolling resistance", "-", lo=0.0),
        "restitution": _k("float", None, "restitution (viscous dashpot for springs, Tsuji for Hertz; a pair: "
                                         "sqrt(e1 e2)); none: no dashpot", "-", lo=0.0, hi=1.0, lo_open=True),
    }, form="named"),
    "servos": Section("Stress servos on walls (PFC's servo, `Wall.servo`), active for the whole run.", {
        "wall": _k("str", doc="wall name"),
        "stress": _k("float", doc="target normal stress (compression +)", unit="Pa", lo=0.0),
        "area": _k("float", None, "loaded area (default: a rectangle's own, or the box face)", "m^2", lo=0.0,
                   lo_open=True),
        "gain": _k("float", 0.8, "servo gain alpha", "-", lo=0.0, hi=1.0, lo_open=True),
        "max_velocity": _k("float", 0.1, "cap on the wall speed", "m/s", lo=0.0, lo_open=True),
    }, form="array"),
    "outlets": Section("Outlet boxes: a ball whose centre enters one is removed and recorded.", {
        "lo": _k("vec3", doc="lower corner", unit="m"),
        "hi": _k("vec3", doc="upper corner", unit="m"),
    }, form="array"),
    "measurements": Section("Quantities the recorder samples, one column each (arrays and mappings: several). "
                            "kind: `porosity` / `coordination` (a grid of regions over [lo, hi] of `shape`, "
                            "`region` sphere or box; without lo/hi: coordination of the whole model), "
                            "`displacement` (mean and max per group), `mass` (remaining and lost per group), "
                            "`wall` (`quantity` of the wall `wall`), `kinetic_energy`, "
                            "`unbalanced_force_ratio`, `weight` (total weight of the balls).", {
        "name": _k("str", doc="column name"),
        "kind": _k("str", doc="what to measure", choices=("porosity", "coordination", "displacement", "mass",
                                                           "wall", "kinetic_energy", "unbalanced_force_ratio",
                                                           "weight")),
        "lo": _k("vec3", None, "grid lower corner", "m"),
        "hi": _k("vec3", None, "grid upper corner", "m"),
        "shape": _k("int3", [1, 1, 1], "regions along x, y, z", "-", lo=1),
        "region": _k("str", "sphere", "region shape", choices=("sphere", "box")),
        "radius": _k("float", None, "sphere radius (default: half the smallest cell side)", "m", lo=0.0,
                     lo_open=True),
        "group": _k("str", None, "only this group (coordination)"),
        "follow": _k("strs", None, "porosity / coordination grids: walls the grid's top and bottom follow along "
                                   "`follow_axis`, as [top] or [top, bottom] (e.g. [\"zmax\"]: the layers keep "
                                   "spanning a specimen under a moving roof); default: a fixed grid"),
        "follow_axis": _k("str", "z", "axis along which the grid follows the walls", choices=("x", "y", "z")),
        "wall": _k("str", None, "wall name (kind wall)"),
        "quantity": _k("str", "position_z", "wall quantity",
                       choices=("position_x", "position_y", "position_z", "force_x", "force_y", "force_z",
                                "normal_force", "stress")),
    }, form="array"),
    "fluid": Section("Two-way coupled seepage (`seepdem.coupling.Coupling`): every `porosity_interval` "
                     "steps the porosity is deposited on a coarse grid, every `solve_interval` steps the "
                     "Darcy/Forchheimer flow is re-solved on it, and every ball inside the grid gets the fluid "
                     "force of its cell in every step. Give the grid by `cells` or `cell_size` (one of them). "
                     "Boundary conditions per face in `[fluid.boundary]`: `zmin = { velocity = 0.01 }` "
                     "(superficial velocity INTO the domain [m/s]), `{ flow_rate = 2e-4 }` (into the domain "
                     "[m^3/s]), `{ pressure = 0.0 }` (total pressure [Pa]) or `{ impermeable = true }`; faces "
                     "not named are impermeable. A pressure face may be open only in part: `zmin = { pressure "
                     "= 0.0, opening = { center = [x, y, z], radius = r } }` lets the water out through a "
                     "round outlet only (each face cell passes the share of its area inside the disc; the "
                     "rest of the face is impermeable). The time series gets the columns `fluid.pressure_drop` "
                     "(dynamic pressure, inlet-side minus outlet-side cell layer [Pa]), `fluid.flow_rate` "
                     "(inflow [m^3/s]), `fluid.relative_imbalance` (fluid force on the solids against the "
                     "pressure-drop force), `fluid.max_reynolds`, `fluid.mean_porosity` and "
                     "`fluid.pressure_profile[k]` (mean total pressure of each cell layer along the flow "
                     "axis [Pa]); NaN before the first solve.", {
        "lo": _k("vec3", None, "grid lower corner (default: the specimen's box)", "m"),
        "hi": _k("vec3", None, "grid upper corner (default: the specimen's box)", "m"),
        "cells": _k("int3", None, "cells along x, y, z", "-", lo=1),
        "cell_size": _k("float", None, "target cell size; cells per axis = round(extent / size)", "m", lo=0.0,
                        lo_open=True),
        "density": _k("float", 1000.0, "fluid density", "kg/m^3", lo=0.0, lo_open=True),
        "viscosity": _k("float", 1e-3, "dynamic viscosity", "Pa s", lo=0.0, lo_open=True),
        "porosity_method": _k("str", "exact", "cell porosity: exact sphere-cell volumes, or the goaf study's "
                                              "centre method (inaccurate for R = cell / diameter < 3)",
                              choices=("exact", "centre")),
        "correction": _k("bool", False, "centre method: the study's porosity correction factor"),
        "overlap": _k("str", "report", "lens volumes of overlapping balls: report, or subtract from the "
                                       "cells", choices=("report", "subtract")),
        "permeability": _k("str", "kozeny-carman", "permeability law (Sauter-mean diameter per cell)",
                           choices=("kozeny-carman", "ergun", "constant")),
        "permeability_value": _k("float", None, "K for permeability = \"constant\"", "m^2", lo=0.0,
                                 lo_open=True),
        "porosity_cap": _k("float", 0.7, "K(porosity) = K(cap) above the cap", "-", lo=0.0, hi=1.0,
                           lo_open=True, hi_open=True),
        "regime": _k("str", "darcy", "flow law: Darcy, Forchheimer (Ergun beta), or auto (Forchheimer where "
                                     "the cell Reynolds number exceeds 1)",
                     choices=("darcy", "forchheimer", "auto")),
        "closure": _k("str", "drag", "fluid force: a drag law plus the pressure-gradient force (the goaf "
                                     "study's, not momentum-consistent), or the cell's pressure-drop force "
                                     "shared by particle volume", choices=("drag", "momentum")),
        "drag": _k("str", "di_felice", "drag law (closure drag)", choices=("di_felice",)),
        "velocity": _k("str", "superficial", "fluid velocity in the drag law: q (as PFC) or q / porosity",
                       choices=("superficial", "interstitial")),
        "interpolate": _k("bool", False, "closure drag: the fluid velocity and pressure gradient trilinear between "
                                         "the cell centres at each ball (default: the ball's cell's values)"),
        "porosity_source": _k("bool", False, "add the -dphi/dt mass source to the flow solve (known to be "
                                             "unstable with the centre method)"),
        "follow": _k("strs", None, "walls the fluid grid follows along `follow_axis`, as [top] or [top, bottom] "
                                   "(e.g. [\"zmax\"]: the cells keep spanning the specimen under a roof servo "
                                   "instead of emptying above it); the grid moves at every solve", "-"),
        "follow_axis": _k("str", "z", "axis along which the fluid grid follows the walls", choices=("x", "y", "z")),
        "start_time": _k("float", 0.0, "time at which the seepage starts; before it the DEM runs without water "
                                        "(load the specimen first), and a run until equilibrium settles only a "
                                        "criterion window after it", "s", lo=0.0),
        "solve_interval": _k("int", 100, "N: steps between flow solves", "steps", lo=1),
        "porosity_interval": _k("int", None, "M: steps between porosity deposits (default: solve_interval)",
                                "steps", lo=1),
        "gravity": _k("bool", True, "hydrostatics in the pressure and buoyancy on the balls from [model] "
                                    "gravity"),
        "boundary": _k("table", doc="face (xmin ... zmax) -> condition, e.g. `zmin = { velocity = 0.01 }`"),
    }),
    "recorder": Section("Time-series recorder.", {
        "interval": _k("int", 1000, "steps between samples", "steps", lo=1),
    }),
    "run": Section("Run control: exactly one of `steps`, `time` or `until = \"equilibrium\"`.", {
        "dt": _k("float", None, "time step (default: dt_factor x the critical time step)", "s", lo=0.0,
                 lo_open=True),
        "dt_factor": _k("float", 0.5, "dt as a fraction of the critical time step", "-", lo=0.0, hi=1.0,
                        lo_open=True),
        "allow_large_dt": _k("bool", False, "accept a `dt` above the critical time step estimate (PFC's estimate "
                                            "is conservative; well beyond it a run diverges, and stops with a "
                                            "message and a checkpoint of its last sane state)"),
        "steps": _k("int", None, "cycles to run", "steps", lo=1),
        "time": _k("float", None, "physical time to simulate", "s", lo=0.0, lo_open=True),
        "until": _k("str", None, "stop criterion", choices=("equilibrium",)),
        "criterion": _k("str", "force_ratio", "equilibrium criterion: PFC's mean unbalanced-force ratio, or the "
                                              "mean displacement of `group` growing by less than `tol` over "
                                              "`window` steps", choices=("force_ratio", "displacement")),
        "ratio": _k("float", 1e-3, "force_ratio: the ratio to stop at", "-", lo=0.0, lo_open=True),
        "group": _k("str", None, "displacement: the group (default: all balls)"),
        "tol": _k("float", 1e-5, "displacement: growth tolerance", "m", lo=0.0, lo_open=True),
        "window": _k("int", 10000, "displacement: window", "steps", lo=1),
        "check_interval": _k("int", 1000, "steps between equilibrium checks", "steps", lo=1),
        "max_steps": _k("int", 1_000_000, "give up after this many cycles (until)", "steps", lo=1),
        "outlet_interval": _k("int", 10, "steps between outlet checks", "steps", lo=1),
    }, required=True),
    "output": Section("Where results go (relative to `--out`, default: the case name).", {
        "timeseries": _k("str", "timeseries.csv", "CSV time series (sidecar: same name, .json)"),
        "vtk_interval": _k("int", 0, "steps between VTK frames for ParaView (balls, walls, fluid grid, a .pvd "
                                     "per kind; the first and last states included); 0: none", "steps", lo=0),
        "vtk_dir": _k("str", "vtk", "folder of the VTK frames"),
        "plots": _k("bool", True, "PNG plots of the standard results at the end of the run (group "
                                  "displacement, porosity per layer, roof, mass loss, pressure profile; those "
                                  "without their measurements are skipped)"),
        "plots_dir": _k("str", "plots", "folder of the PNG plots"),
        "checkpoint_interval": _k("int", 0, "steps between checkpoints of the whole run (checkpoint.pkl in the "
                                            "output folder, for `seepdem run --resume`); one is also written on "
                                            "Ctrl-C/SIGTERM and, holding the last sane state, when a run diverges; "
                                            "0: only then", "steps", lo=0),
        "progress_interval": _k("float", 10.0, "seconds between progress lines when stderr is not a terminal "
                                               "(a terminal gets one line redrawn)", "s", lo=0.0, lo_open=True),
    }),
}

#: sections refused with a message (known but not implemented in case files yet)
NOT_YET: dict[str, str] = {}
#: fluid boundary conditions: case keyword -> seepdem.fluid class name
FLUID_BCS = ("velocity", "flow_rate", "pressure", "impermeable")
#: the fluid package's accuracy limit of the centre method (R = cell size / largest diameter)
CENTRE_MIN_RATIO = 3.0

#: seepdem's rough speed for the run-time estimate of `check` [particle-steps per second per
#: thread]: a dense polydisperse bed with rolling resistance on the 2-core development machine
#: (goaf_settled 8.9e6 with linear, about 7e6 with rrlinear, the inrush bed 6.6e6, one thread);
#: loose beds run several times faster, so the estimate is an upper bound for them
SPEED_PER_THREAD = 6e6
#: rough bytes per ball (state, neighbour list and history at ~8 pairs per ball, Python copies)
BYTES_PER_BALL = 600


# ---------------------------------------------------------------------------- helpers
def _suggest(key: str, allowed) -> str:
    near = difflib.get_close_matches(key, list(allowed), n=1, cutoff=0.6)
    if near:
        return f"did you mean {near[0]!r}?"
    return f"allowed: {', '.join(sorted(allowed))}"


def _fmt(v) -> str:
    return repr(v)


def _range_text(k: Key) -> str:
    if k.lo is not None and k.hi is not None:
        return f"must lie in {'(' if k.lo_open else '['}{k.lo:g}, {k.hi:g}{')' if k.hi_open else ']'}"
    if k.lo is not None:
        return f"must be {'>' if k.lo_open else '>='} {k.lo:g}"
    return f"must be {'<' if k.hi_open else '<='} {k.hi:g}"


def _in_range(k: Key, v: float) -> bool:
    if not math.isfinite(v):
        return False
    if k.lo is not None and (v <= k.lo if k.lo_open else v < k.lo):
        return False
    if k.hi is not None and (v >= k.hi if k.hi_open else v > k.hi):
        return False
    return True


def _is_num(v) -> bool:
    return isinstance(v, (int, float)) and not isinstance(v, bool)


def _check_value(path: str, k: Key, v):
    """Type and range of one value; returns it normalised (ints for int, lists for vectors)."""
    unit = f" [{k.unit}]" if k.unit and k.unit != "-" else ""
    kind = k.kind
    if kind == "float/str":   # a number, or one of the words in choices
        if isinstance(v, str):
            if v not in k.choices:
                raise CaseError(f"{path} = {_fmt(v)}: must be a number{unit} or one of "
                                f"{', '.join(map(repr, k.choices))}")
            return v
        kind = "float"
    if kind == "float":
        if not _is_num(v):
            raise CaseError(f"{path} = {_fmt(v)}: expected a number{unit}")
        v = float(v)
        if not _in_range(k, v):
            raise CaseError(f"{path} = {_fmt(v)}: {_range_text(k)}{unit}")
    elif kind == "int":
        if not _is_num(v) or float(v) != int(v):
            raise CaseError(f"{path} = {_fmt(v)}: expected a whole number")
        v = int(v)
        if not _in_range(k, v):
            raise CaseError(f"{path} = {_fmt(v)}: {_range_text(k)}")
    elif kind == "str":
        if not isinstance(v, str):
            raise CaseError(f"{path} = {_fmt(v)}: expected a string")
        if k.choices and v not in k.choices:
            near = difflib.get_close_matches(v, k.choices, n=1, cutoff=0.6)
            hint = f"did you mean {near[0]!r}? " if near else ""
            raise CaseError(f"{path} = {_fmt(v)}: {hint}must be one of {', '.join(map(repr, k.choices))}")
    elif kind == "bool":
        if not isinstance(v, bool):
            raise CaseError(f"{path} = {_fmt(v)}: expected true or false")
    elif kind in ("vec3", "vec2", "int3"):
        n = 2 if kind == "vec2" else 3
        if not isinstance(v, list) or len(v) != n or not all(_is_num(x) for x in v):
            raise CaseError(f"{path} = {_fmt(v)}: expected {n} numbers{unit}")
        if kind == "int3":
            if any(float(x) != int(x) for x in v):
                raise CaseError(f"{path} = {_fmt(v)}: expected 3 whole numbers")
            v = [int(x) for x in v]
        else:
            v = [float(x) for x in v]
        bad = [x for x in v if not _in_range(k, x)] if (k.lo is not None or k.hi is not None) else \
            [x for x in v if not math.isfinite(x)]
        if bad:
            rng = _range_text(k) if (k.lo is not None or k.hi is not None) else "must be finite"
            raise CaseError(f"{path} = {_fmt(v)}: every entry {rng}{unit}")
    elif kind == "strs":
        if not isinstance(v, list) or not all(isinstance(x, str) for x in v):
            raise CaseError(f"{path} = {_fmt(v)}: expected a list of strings")
    elif kind == "table":
        if not isinstance(v, dict):
            raise CaseError(f"{path} = {_fmt(v)}: expected a table {{ model = \"...\", ... }}")
    return v


def _check_table(path: str, table, keys: dict) -> dict:
    """Unknown keys, types, ranges, required keys; returns the table with defaults filled in."""
    if not isinstance(table, dict):
        raise CaseError(f"{path} = {_fmt(table)}: expected a table")
    for key in table:
        if key not in keys:
            raise CaseError(f"{path}.{key}: unknown key; {_suggest(key, keys)}")
    out = {}
    for name, k in keys.items():
        if name in table:
            out[name] = _check_value(f"{path}.{name}", k, table[name])
        elif k.default is REQUIRED:
            raise CaseError(f"{path}.{name}: missing (required): {k.doc}")
        else:
            out[name] = copy.deepcopy(k.default)
    return out


def submodel_params(cls) -> dict[str, Any]:
    """Parameter name -> default (REQUIRED when none) of a contact sub-model dataclass."""
    out = {}
    for f in fields(cls):
        out[f.name] = REQUIRED if f.default is MISSING else f.default
    return out


def _submodel(path: str, slot: str, spec: dict):
    allowed = SUBMODELS[slot]
    if "model" not in spec:
        raise CaseError(f"{path}.model: missing (required): one of {', '.join(map(repr, allowed))}")
    kw = spec["model"]
    if kw not in allowed:
        raise CaseError(f"{path}.model = {kw!r}: {_suggest(str(kw), allowed)} "
                        f"(the {slot} models are {', '.join(map(repr, allowed))})")
    cls = allowed[kw]
    params = submodel_params(cls)
    args = {}
    for key, v in spec.items():
        if key == "model":
            continue
        if key not in params:
            raise CaseError(f"{path}.{key}: unknown parameter of {slot} model {kw!r}; {_suggest(key, params)}")
        if not _is_num(v):
            raise CaseError(f"{path}.{key} = {_fmt(v)}: expected a number")
        args[key] = float(v)
    for key, d in params.items():
        if d is REQUIRED and key not in args:
            raise CaseError(f"{path}.{key}: missing (required) parameter of {slot} model {kw!r}")
    try:
        obj = cls(**args)
    except (ValueError, TypeError) as exc:
        raise CaseError(f"{path}: {exc}") from None
    return obj


# ---------------------------------------------------------------------------- loading
def load_case(path, overrides=()) -> tuple[dict, list[str]]:
    """Read, override (``--set key=value``), validate; returns (resolved case, warnings)."""
    path = Path(path)
    try:
        text = path.read_text()
    except OSError as exc:
        raise CaseError(f"{path}: cannot read: {exc.strerror or exc}") from None
    try:
        raw = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise CaseError(f"{path}: not valid TOML: {exc}") from None
    for item in overrides:
        apply_override(raw, item)
    return resolve(raw)


def _parse_value(text: str):
    try:
        return tomllib.loads(f"v = {text}")["v"]
    except tomllib.TOMLDecodeError:
        return text


def apply_override(raw: dict, item: str) -> None:
    """``section.key=value`` (``walls.0.lo=[0,0,0]`` for an array of tables,
    ``groups.small.fraction=0.2``); the value is read as TOML, else taken as a string.
    Setting one of run.steps, run.time, run.until replaces the other two."""
    if "=" not in item:
        raise CaseError(f"--set {item!r}: expected key=value, e.g. run.steps=1000")
    key, text = item.split("=", 1)
    parts = [p for p in key.strip().split(".") if p]
    if len(parts) < 2:
        raise CaseError(f"--set {item!r}: the key needs a section, e.g. run.steps")
    if parts[0] not in SCHEMA and parts[0] != "validation":
        raise CaseError(f"--set {parts[0]}: unknown section; {_suggest(parts[0], [*SCHEMA, 'validation'])}")
    node = raw
    for i, p in enumerate(parts[:-1]):
        if isinstance(node, list):
            if not p.isdigit() or int(p) >= len(node):
                raise CaseError(f"--set {'.'.join(parts[:i + 1])}: no entry {p} (the case has {len(node)} "
                                f"[[{parts[0]}]] table{'' if len(node) == 1 else 's'})")
            node = node[int(p)]
        elif i == 0 and p in SCHEMA and SCHEMA[p].form == "array":
            node = node.get(p, [])             # an array of tables: address its entries by index
            if isinstance(node, dict):
                node = [node]
        else:
            node = node.setdefault(p, {})
        if not isinstance(node, (dict, list)):
            raise CaseError(f"--set {'.'.join(parts[:i + 1])}: not a table")
    if isinstance(node, list):
        raise CaseError(f"--set {key.strip()}: give the entry's index, e.g. {parts[0]}.0.{parts[-1]}")
    if parts[0] == "run" and len(parts) == 2 and parts[1] in _RUN_MODES:
        for other in _RUN_MODES:          # --set run.steps=1000 replaces the case's time / until
            node.pop(other, None)
    node[parts[-1]] = _parse_value(text.strip())


_RUN_MODES = ("steps", "time", "until")


def resolve(raw: dict) -> tuple[dict, list[str]]:
    """Validate a parsed case; returns (the case with every default filled in, warnings).
    Raises CaseError on the first problem."""
    warnings: list[str] = []
    if "validation" in raw:
        return _resolve_validation(raw), warnings
    for key in raw:
        if key in NOT_YET:
            raise CaseError(f"[{key}]: {NOT_YET[key]}")
        if key not in SCHEMA:
            raise CaseError(f"[{key}]: unknown section; {_suggest(key, SCHEMA)}")
    case: dict[str, Any] = {}
    for name, sec in SCHEMA.items():
        if name not in raw and _switchable(sec):
            case[name] = None                 # an optional section with required keys: off
            continue
        if name not in raw:
            if sec.required:
                raise CaseError(f"[{name}]: missing section (required): {sec.doc.split('.')[0]}")
            raw_sec = [] if sec.form == "array" else {}
        else:
            raw_sec = raw[name]
        if sec.form == "array":
            if isinstance(raw_sec, dict):
                raw_sec = [raw_sec]
            if not isinstance(raw_sec, list):
                raise CaseError(f"{name}: expected an array of tables [[{name}]]")
            case[name] = [_check_table(f"{name}[{i}]", t, sec.keys) for i, t in enumerate(raw_sec)]
        elif sec.form == "named":
            if not isinstance(raw_sec, dict):
                raise CaseError(f"{name}: expected tables [{name}.<name>]")
            case[name] = {label: _check_table(f"{name}.{label}", t, sec.keys) for label, t in raw_sec.items()}
        else:
            case[name] = _check_table(name, raw_sec, sec.keys)
    _cross_check(case, warnings)
    return case, warnings


#: the sections a validation case ([validation] check = "...") reads
VALIDATION_SECTIONS = ("case", "validation", "output")


def _resolve_validation(raw: dict) -> dict:
    """A validation case: [case], [validation] (``check`` and that check's parameters), [output]."""
    from dataclasses import asdict

    from ..validation.checks import CHECKS, check_params, make_check
    for key in raw:
        if key not in VALIDATION_SECTIONS:
            raise CaseError(f"[{key}]: not read by a validation case (one with [validation]); it takes only "
                            f"{', '.join(f'[{k}]' for k in VALIDATION_SECTIONS)}")
    if "case" not in raw:
        raise CaseError(f"[case]: missing section (required): {SCHEMA['case'].doc.split('.')[0]}")
    val = raw["validation"]
    if not isinstance(val, dict):
        raise CaseError(f"validation = {_fmt(val)}: expected a table [validation]")
    name = val.get("check")
    if name is None:
        raise CaseError(f"validation.check: missing (required): one of {', '.join(map(repr, CHECKS))}")
    if name not in CHECKS:
        raise CaseError(f"validation.check = {_fmt(name)}: {_suggest(str(name), CHECKS)} (the checks are "
                        f"{', '.join(map(repr, CHECKS))})")
    params = {k: copy.deepcopy(v) for k, v in val.items() if k != "check"}
    try:
        chk = make_check(name, params)
    except KeyError as exc:
        key = exc.args[0]
        raise CaseError(f"validation.{key}: unknown parameter of check {name!r}; "
                        f"{_suggest(key, check_params(name))}") from None
    except (ValueError, TypeError) as exc:
        raise CaseError(f"validation.{exc}") from None
    return {"case": _check_table("case", raw["case"], SCHEMA["case"].keys),
            "validation": {"check": name, **asdict(chk)},
            "output": _check_table("output", raw.get("output", {}), SCHEMA["output"].keys)}


def validation_check(case: dict):
    """The check object of a resolved validation case (None for a simulation case)."""
    val = case.get("validation")
    if val is None:
        return None
    from ..validation.checks import make_check
    return make_check(val["check"], {k: copy.deepcopy(v) for k, v in val.items() if k != "check"})


def _switchable(sec: Section) -> bool:
    """An optional table section with required keys is off when absent (``case[name] = None``)."""
    return sec.form == "table" and not sec.required and any(k.default is REQUIRED for k in sec.keys.values())


def _fluid_boundary(fl: dict) -> dict[str, tuple[str, float | bool, dict | None]]:
    """Validate ``fluid.boundary``: face -> (condition keyword, value, opening or None)."""
    from ..fluid.grid import FACES
    out = {}
    for face, bc in fl["boundary"].items():
        p = f"fluid.boundary.{face}"
        if face not in FACES:
            raise CaseError(f"{p}: unknown face; {_suggest(face, FACES)} (faces: {', '.join(FACES)})")
        if not isinstance(bc, dict):
            raise CaseError(f"{p} = {_fmt(bc)}: expected a table such as {{ velocity = 0.01 }} or "
                            f"{{ pressure = 0.0 }}")
        for key in bc:
            if key not in FLUID_BCS and key != "opening":
                raise CaseError(f"{p}.{key}: unknown condition; {_suggest(key, FLUID_BCS + ('opening',))}")
        conds = [k for k in bc if k != "opening"]
        if len(conds) != 1:
            raise CaseError(f"{p}: give exactly one of {', '.join(FLUID_BCS)} "
                            f"(got {', '.join(conds) or 'none'})")
        kind = conds[0]
        v = bc[kind]
        if kind == "impermeable":
            if v is not True:
                raise CaseError(f"{p}.impermeable = {_fmt(v)}: must be true (or leave the face out)")
        elif not _is_num(v) or not math.isfinite(v):
            unit = {"velocity": "m/s", "flow_rate": "m^3/s", "pressure": "Pa"}[kind]
            raise CaseError(f"{p}.{kind} = {_fmt(v)}: expected a finite number [{unit}]")
        opening = None
        if "opening" in bc:
            opening = _fluid_opening(p, kind, bc["opening"])
        out[face] = (kind, v if kind == "impermeable" else float(v), opening)
    return out


def _fluid_opening(p: str, kind: str, op) -> dict:
    """Validate ``fluid.boundary.<face>.opening`` (a round outlet in a pressure face)."""
    if kind != "pressure":
        raise CaseError(f"{p}.opening: only a pressure face can be partly open (got {kind!r}); an inflow "
                        f"spreads over its whole face")
    if not isinstance(op, dict):
        raise CaseError(f"{p}.opening = {_fmt(op)}: expected a table {{ center = [x, y, z], radius = r }}")
    allowed = ("center", "radius")
    for key in op:
        if key not in allowed:
            raise CaseError(f"{p}.opening.{key}: unknown key; {_suggest(key, allowed)}")
    for key in allowed:
        if key not in op:
            raise CaseError(f"{p}.opening.{key}: missing (an opening needs center = [x, y, z] [m] and "
                            f"radius [m])")
    c, r = op["center"], op["radius"]
    if not isinstance(c, list) or len(c) != 3 or not all(_is_num(x) and math.isfinite(x) for x in c):
        raise CaseError(f"{p}.opening.center = {_fmt(c)}: expected 3 finite numbers [m]")
    if not _is_num(r) or not math.isfinite(r) or r <= 0:
        raise CaseError(f"{p}.opening.radius = {_fmt(r)}: expected a finite number > 0 [m]")
    return {"center": [float(x) for x in c], "radius": float(r)}


def fluid_grid(case: dict):
    """The ``fluid.Grid`` of a resolved case's [fluid] section."""
    from ..fluid.grid import make_grid
    fl = case["fluid"]
    if fl["lo"] is not None:
        lo, hi = fl["lo"], fl["hi"]
    else:
        lo, hi = _container(case).bounds
    return make_grid(lo, hi, shape=fl["cells"], cell_size=fl["cell_size"])


def flow_axis(case: dict) -> tuple[int, bool]:
    """(axis, inlet at the min side) of a case's flow: the first face with an inflow condition
    (velocity or flow rate), else the first pressure face; the gravity axis without a fluid."""
    fl = case.get("fluid")
    if fl:
        from ..fluid.grid import face_axis
        bcs = fl["boundary"]
        faces = [f for f, bc in bcs.items() if next(iter(bc)) in ("velocity", "flow_rate")] or \
                [f for f, bc in bcs.items() if next(iter(bc)) == "pressure"]
        if faces:
            axis, side = face_axis(faces[0])
            bc = bcs[faces[0]]
            kind, v = next(iter(bc.items()))
            inflow = v > 0 if kind in ("velocity", "flow_rate") else side == 0
            return axis, (side == 0) == bool(inflow)
    g = np.abs(np.asarray(case["model"]["gravity"], float))
    return (int(np.argmax(g)) if np.any(g > 0) else 2), True


def _check_fluid(case: dict, warnings: list[str]) -> None:
    from ..fluid.grid import face_axis
    from ..fluid.porosity import CENTRE_MIN_RATIO as centre_min
    fl = case["fluid"]
    if fl["interpolate"] and fl["closure"] != "drag":
        raise CaseError(f"fluid.interpolate = true: only with closure 'drag' (got closure {fl['closure']!r})")
    if fl["porosity_source"] and fl["porosity_method"] == "centre":
        warnings.append("fluid.porosity_source with porosity_method 'centre': the source term is known to be "
                        "unstable with the centre method")
    if (fl["lo"] is None) != (fl["hi"] is None):
        raise CaseError(f"fluid.{'hi' if fl['hi'] is None else 'lo'}: missing (give lo and hi together, or "
                        f"neither for the specimen's box) [m]")
    if fl["lo"] is not None and any(h <= lo for lo, h in zip(fl["lo"], fl["hi"])):
        raise CaseError(f"fluid.hi = {fl['hi']}: must exceed fluid.lo = {fl['lo']} on every axis [m]")
    if (fl["cells"] is None) == (fl["cell_size"] is None):
        raise CaseError("fluid: give exactly one of cells (counts per axis) and cell_size [m]")
    if fl["permeability"] == "constant" and fl["permeability_value"] is None:
        raise CaseError("fluid.permeability_value: missing (required for permeability = 'constant') [m^2]")
    if fl["permeability"] != "constant" and fl["permeability_value"] is not None:
        raise CaseError(f"fluid.permeability_value = {fl['permeability_value']!r}: only used with "
                        f"permeability = 'constant' (got {fl['permeability']!r})")
    if fl["correction"] and fl["porosity_method"] != "centre":
        raise CaseError("fluid.correction = true: the porosity correction factor belongs to "
                        "porosity_method = 'centre'")
    if fl["follow"] is not None:
        if not 1 <= len(fl["follow"]) <= 2:
            raise CaseError(f"fluid.follow = {fl['follow']!r}: give [top] or [top, bottom] wall names")
        walls = _wall_names(case)
        for wname in fl["follow"]:
            if wname not in walls:
                raise CaseError(f"fluid.follow: wall {wname!r} is unknown; {_suggest(wname, walls)}")
    bcs = _fluid_boundary(fl)
    grid = fluid_grid(case)
    for face, (kind, v, opening) in bcs.items():
        if opening is None:
            continue
        axis = "xyz"[face_axis(face)[0]]
        if fl["follow"] is not None and fl["follow_axis"] != axis:
            raise CaseError(f"fluid.boundary.{face}.opening: the grid follows walls along "
                            f"{fl['follow_axis']}, across the face, and the opening's cells would move; "
                            f"follow along {axis} or drop the opening")
        if not np.any(grid.opening_fraction(face, opening["center"], opening["radius"]) > 0.0):
            raise CaseError(f"fluid.boundary.{face}.opening: the disc of radius {opening['radius']:g} m at "
                            f"{opening['center']} misses the face (the fluid grid spans "
                            f"{grid.lo.tolist()} .. {grid.hi.tolist()})")
    if not any(kind == "pressure" for kind, _, _ in bcs.values()):
        flows = [v * grid.face_area(f) if kind == "velocity" else v for f, (kind, v, _) in bcs.items()
                 if kind in ("velocity", "flow_rate")]
        net, scale = sum(flows), sum(abs(v) for v in flows)
        if abs(net) > 1e-9 * max(scale, 1e-300):
            raise CaseError(f"fluid.boundary: no pressure face and a net inflow of {net:.4g} m^3/s; give one "
                            f"face a pressure, or balance inflow and outflow")
    fl["boundary"] = {f: {kind: v, **({} if op is None else {"opening": op})} for f, (kind, v, op) in bcs.items()}
    if "fluid" in {m["name"] for m in case["measurements"]}:
        raise CaseError("measurements: the name 'fluid' is taken by the [fluid] columns; rename the "
                        "measurement")
    rmax = max(g.rmax for g in _size_groups(case))
    ratio = float(grid.spacing.min()) / (2.0 * rmax)
    if fl["porosity_method"] == "centre" and ratio < centre_min:
        warnings.append(f"fluid.porosity_method = 'centre' with R = cell size / largest diameter = "
                        f"{ratio:.3g} < {centre_min:g}: the goaf study found the centre method inaccurate there (a big "
                        f"ball lands whole in one cell); use 'exact' or larger cells")
    elif ratio < 1.0:
        warnings.append(f"fluid: cells ({float(grid.spacing.min()):g} m) smaller than the largest ball "
                        f"({2 * rmax:g} m across, R = {ratio:.3g}): the porosity is then a local volume "
                        f"fraction, not the average the permeability and drag laws assume")
    blo, bhi = (np.asarray(v, float) for v in _container(case).bounds)
    if np.any(grid.lo > blo + 1e-12) or np.any(grid.hi < bhi - 1e-12):
        warnings.append(f"fluid: the grid [{grid.lo.tolist()}, {grid.hi.tolist()}] does not cover the "
                        f"specimen [{blo.tolist()}, {bhi.tolist()}]: balls outside it get no fluid force")


def _cross_check(case: dict, warnings: list[str]) -> None:
    sp = case["specimen"]
    if sp["container"] == "box":
        for key in ("lo", "hi"):
            if sp[key] is None:
                raise CaseError(f"specimen.{key}: missing (required for container 'box')")
        if any(h <= lo for lo, h in zip(sp["lo"], sp["hi"])):
            raise CaseError(f"specimen.hi = {sp['hi']}: must exceed specimen.lo = {sp['lo']} on every axis [m]")
    else:
        for key in ("center", "radius", "zmin", "zmax"):
            if sp[key] is None:
                raise CaseError(f"specimen.{key}: missing (required for container 'cylinder')")
        if sp["zmax"] <= sp["zmin"]:
            raise CaseError(f"specimen.zmax = {sp['zmax']!r}: must exceed specimen.zmin = {sp['zmin']!r} [m]")
    for key in ("hole_radius", "hole_center"):
        if sp[key] is not None and (sp["container"] != "cylinder" or not sp["walls"]):
            raise CaseError(f"specimen.{key}: only for container 'cylinder' with walls = true (the floor "
                            f"opening); got container {sp['container']!r}, "
                            f"walls = {str(sp['walls']).lower()}")
    if sp["hole_center"] is not None and sp["hole_radius"] is None:
        raise CaseError("specimen.hole_center: give hole_radius too (the opening's radius) [m]")
    if sp["hole_radius"] is not None:
        c = sp["center"] if sp["hole_center"] is None else sp["hole_center"]
        reach = math.hypot(c[0] - sp["center"][0], c[1] - sp["center"][1]) + sp["hole_radius"]
        if reach > sp["radius"] or sp["hole_radius"] >= sp["radius"]:
            key = "hole_radius" if sp["hole_center"] is None else "hole_center"
            raise CaseError(f"specimen.{key} = {_fmt(sp[key])}: the floor opening must lie inside the "
                            f"cylinder (its edge reaches {reach:g} m from the axis, the radius is "
                            f"{sp['radius']:g} m)")
    if sp["method"] == "insertion" and sp["porosity"] < 0.45:
        raise CaseError(f"specimen.porosity = {sp['porosity']!r}: must lie in [0.45, 1) for method 'insertion' "
                        f"(random insertion jams above this; use 'auto' or 'expansion')")

    groups = case["groups"]
    if not groups:
        raise CaseError("groups: no groups; give at least one [groups.<name>] table")
    for name, g in groups.items():
        p = f"groups.{name}"
        if name == "wall":
            raise CaseError(f"{p}: the name 'wall' is reserved for walls")
        given = [k for k in ("radius", "rmin", "rmax", "mean", "std") if g[k] is not None]
        if g["radius"] is not None:
            if len(given) > 1:
                raise CaseError(f"{p}: give radius alone, or rmin + rmax, or mean + std (got {', '.join(given)})")
        elif g["mean"] is not None or g["std"] is not None:
            if g["mean"] is None or g["std"] is None:
                raise CaseError(f"{p}: a normal distribution needs both mean and std [m]")
        elif g["rmin"] is None or g["rmax"] is None:
            raise CaseError(f"{p}: give a size: radius, or rmin + rmax, or mean + std [m]")
        elif g["rmax"] < g["rmin"]:
            raise CaseError(f"{p}.rmax = {g['rmax']!r}: must be >= rmin = {g['rmin']!r} [m]")
    total = sum(g["fraction"] for g in groups.values())
    if abs(total - 1.0) > 1e-6:
        raise CaseError(f"groups.*.fraction: the fractions sum to {total:.6g}; they must sum to 1")
    try:
        gr = _size_groups(case)
        cont = _container(case)
    except ValueError as exc:
        raise CaseError(f"groups: {exc}") from None
    rmax = max(g.rmax for g in gr)
    if not cont.fits(rmax):
        raise CaseError(f"specimen: the largest radius {rmax:g} m needs a container at least {2 * rmax:g} m "
                        f"across, got {cont.size_text()}")
    vs = (1.0 - sp["porosity"]) * cont.volume
    for g in gr:
        if g.fraction * vs < 0.5 * g.mean_volume():
            raise CaseError(f"groups.{g.name}.fraction = {g.fraction!r}: less than half a ball in this "
                            f"container; raise it or drop the group")
        if g.fraction * vs / g.mean_volume() > 5_000_000:
            raise CaseError(f"groups.{g.name}: about {g.fraction * vs / g.mean_volume():.3g} balls; the limit "
                            f"is 5,000,000")

    names = set(groups) | {"wall"}
    defaults = 0
    for i, c in enumerate(case["contacts"]):
        p = f"contacts[{i}]"
        if c["between"] is None:
            defaults += 1
        else:
            if len(c["between"]) != 2:
                raise CaseError(f"{p}.between = {c['between']!r}: expected two group names")
            for gname in c["between"]:
                if gname not in names:
                    raise CaseError(f"{p}.between: group {gname!r} is unknown; {_suggest(gname, names)}")
        _contact_model(p, c)
    for label, mat in case["materials"].items():
        if label not in names:
            raise CaseError(f"materials.{label}: group {label!r} is unknown; {_suggest(label, names)}")
        _material(f"materials.{label}", mat)
    if not case["contacts"] and not case["materials"]:
        raise CaseError("contacts: no contact model; give at least one [[contacts]] table or [materials.<group>]")
    if case["materials"]:
        # every pair of groups (walls included) needs a model: a default, a named pair or two materials
        labels = sorted(names)
        pairs = {tuple(sorted(c["between"])) for c in case["contacts"] if c["between"] is not None}
        has_default = defaults > 0
        for a in labels:
            for b in labels:
                if a > b or has_default or tuple(sorted((a, b))) in pairs:
                    continue
                if a not in case["materials"] or b not in case["materials"]:
                    missing = a if a not in case["materials"] else b
                    raise CaseError(f"materials: groups {a!r} and {b!r} have no contact model: give "
                                    f"[materials.{missing}], a default [[contacts]] or one with "
                                    f"between = [{a!r}, {b!r}]")
                try:
                    mix(_material("", case["materials"][a]), _material("", case["materials"][b]), (a, b))
                except ValueError as exc:
                    raise CaseError(f"materials: {exc}") from None
    if defaults > 1:
        raise CaseError("contacts: more than one [[contacts]] without `between`; only one default is allowed")

    walls = _wall_names(case)
    for i, w in enumerate(case["walls"]):
        p = f"walls[{i}]"
        if w["kind"] == "box":
            for key in ("lo", "hi"):
                if w[key] is None:
                    raise CaseError(f"{p}.{key}: missing (required for kind 'box')")
            if any(h <= lo for lo, h in zip(w["lo"], w["hi"])):
                raise CaseError(f"{p}.hi = {w['hi']}: must exceed {p}.lo = {w['lo']} on every axis [m]")
            if w["screen"] is not None:
                raise CaseError(f"{p}.screen: not a key of kind 'box' (a screen is one wall: give it as a "
                                f"kind 'plane' or 'rectangle')")
        elif w["kind"] == "cylinder":
            for key in ("name", "point", "radius"):
                if w[key] is None:
                    raise CaseError(f"{p}.{key}: missing (required for kind 'cylinder')")
            for key in ("normal", "size", "hole_radius", "hole_size", "hole_center", "lo", "hi", "screen"):
                if w[key] is not None:
                    raise CaseError(f"{p}.{key}: not a key of kind 'cylinder' (point, axis, radius, zmin, "
                                    f"zmax)")
            if w["axis"] is not None and not any(w["axis"]):
                raise CaseError(f"{p}.axis = {w['axis']}: must be a non-zero vector")
            if w["zmin"] is not None and w["zmax"] is not None and w["zmax"] <= w["zmin"]:
                raise CaseError(f"{p}.zmax = {w['zmax']!r}: must exceed {p}.zmin = {w['zmin']!r} [m]")
        else:
            for key in ("name", "point", "normal"):
                if w[key] is None:
                    raise CaseError(f"{p}.{key}: missing (required for kind {w['kind']!r})")
            for key in ("radius", "zmin", "zmax"):
                if w[key] is not None:
                    raise CaseError(f"{p}.{key}: only for kind 'cylinder'")
            if w["kind"] == "rectangle" and w["size"] is None:
                raise CaseError(f"{p}.size: missing (required for kind 'rectangle')")
            if w["kind"] == "plane" and w["size"] is not None:
                raise CaseError(f"{p}.size: a plane is infinite; use kind = 'rectangle' for a finite wall")
            if not any(w["normal"]):
                raise CaseError(f"{p}.normal = {w['normal']}: must be a non-zero vector")
    seen = set()
    for n in walls:
        if n in seen:
            raise CaseError(f"walls: two walls are named {n!r}")
        seen.add(n)
    for i, s in enumerate(case["servos"]):
        if s["wall"] not in walls:
            raise CaseError(f"servos[{i}].wall = {s['wall']!r}: no such wall; {_suggest(s['wall'], walls)}")
        if s["wall"] in _cylinder_walls(case):
            raise CaseError(f"servos[{i}].wall = {s['wall']!r}: a servo on the cylinder wall is not "
                            f"supported; servo a plane such as the piston")
        if s["area"] is None and walls[s["wall"]] is None:
            raise CaseError(f"servos[{i}].area: missing (required for the infinite plane {s['wall']!r}) [m^2]")
    for i, o in enumerate(case["outlets"]):
        if any(h <= lo for lo, h in zip(o["lo"], o["hi"])):
            raise CaseError(f"outlets[{i}].hi = {o['hi']}: must exceed outlets[{i}].lo = {o['lo']} on every axis")
    cols = set()
    for i, m in enumerate(case["measurements"]):
        p = f"measurements[{i}]"
        if m["name"] in cols or m["name"] in ("step", "time"):
            raise CaseError(f"{p}.name = {m['name']!r}: must be unique and not 'step' or 'time'")
        cols.add(m["name"])
        if m["kind"] in ("porosity", "coordination"):
            if (m["lo"] is None) != (m["hi"] is None) or (m["kind"] == "porosity" and m["lo"] is None):
                raise CaseError(f"{p}: kind {m['kind']!r} needs lo and hi (the region grid) [m]")
            if m["lo"] is not None and any(h <= lo for lo, h in zip(m["lo"], m["hi"])):
                raise CaseError(f"{p}.hi = {m['hi']}: must exceed {p}.lo = {m['lo']} on every axis")
            if m["follow"] is not None:
                if m["lo"] is None or not 1 <= len(m["follow"]) <= 2:
                    raise CaseError(f"{p}.follow = {m['follow']!r}: give [top] or [top, bottom] wall names, "
                                    f"with lo and hi")
                for wname in m["follow"]:
                    if wname not in walls:
                        raise CaseError(f"{p}.follow: wall {wname!r} is unknown; "
                                        f"{_suggest(wname, walls) if walls else 'there are no walls'}")
        if m["kind"] == "wall" and m["wall"] not in walls:
            raise CaseError(f"{p}.wall = {m['wall']!r}: no such wall; "
                            f"{_suggest(str(m['wall']), walls) if walls else 'there are no walls'}")
        if m["kind"] == "wall" and m["quantity"] == "stress" and m["wall"] in _cylinder_walls(case):
            raise CaseError(f"{p}.quantity = 'stress': the cylinder wall {m['wall']!r} has no normal stress "
                            f"here (its radial pushes cancel); measure the piston or floor")
        if m["kind"] == "wall" and m["quantity"] == "stress" and walls[m["wall"]] is None:
            if not any(s["wall"] == m["wall"] and s["area"] is not None for s in case["servos"]):
                raise CaseError(f"{p}.quantity = 'stress': the plane {m['wall']!r} has no area; give it a servo "
                                f"with an area, or use normal_force")
        if m["group"] is not None and m["group"] not in groups:
            raise CaseError(f"{p}.group = {m['group']!r}: no such group; {_suggest(m['group'], groups)}")

    run = case["run"]
    modes = [k for k in ("steps", "time", "until") if run[k] is not None]
    if len(modes) != 1:
        raise CaseError(f"run: give exactly one of steps, time or until = 'equilibrium' "
                        f"(got {', '.join(modes) if modes else 'none'})")
    if run["group"] is not None and run["group"] not in groups:
        raise CaseError(f"run.group = {run['group']!r}: no such group; {_suggest(run['group'], groups)}")
    if run["dt"] is None and run["dt_factor"] > 0.8:
        warnings.append(f"run.dt_factor = {run['dt_factor']:g}: close to the critical time step; "
                        f"0.5 or less is safer with many contacts per ball")
    if case["model"]["local_damping"] == 0.0 and run["until"] == "equilibrium" \
            and not any(c["damping"] for c in case["contacts"]) \
            and not any(mt["restitution"] is not None for mt in case["materials"].values()):
        warnings.append("model.local_damping = 0 and no contact damping: the run may never reach equilibrium")
    if case["fluid"] is not None:
        _check_fluid(case, warnings)


def _wall_names(case) -> dict[str, float | None]:
    """Wall name -> loaded area for a servo [m^2] (None: an infinite plane without one)."""
    out: dict[str, float | None] = {}

    def box(prefix, lo, hi):
        d = np.subtract(hi, lo)
        for ax, a in enumerate("xyz"):
            face = float(np.prod(np.delete(d, ax)))
            out[prefix + a + "min"] = face
            out[prefix + a + "max"] = face

    sp = case["specimen"]
    if sp["walls"]:
        if sp["container"] == "box":
            box("", sp["lo"], sp["hi"])
        else:
            area = math.pi * sp["radius"] ** 2
            hole = math.pi * sp["hole_radius"] ** 2 if sp["hole_radius"] is not None else 0.0
            out["floor"], out["side"], out["piston"] = area - hole, None, area
    for w in case["walls"]:
        if w["kind"] == "box":
            if w["lo"] is not None and w["hi"] is not None:
                box(w["prefix"], w["lo"], w["hi"])
        elif w["name"] is not None:
            if w["name"] in out:
                raise CaseError(f"walls: two walls are named {w['name']!r}")
            out[w["name"]] = (w["size"][0] * w["size"][1]) if w["size"] is not None else None
    return out


def _cylinder_walls(case) -> set[str]:
    """Names of the case's cylinder walls (a servo or a normal stress makes no sense on them)."""
    sp = case["specimen"]
    out = {"side"} if sp["walls"] and sp["container"] == "cylinder" else set()
    return out | {w["name"] for w in case["walls"] if w["kind"] == "cylinder" and w["name"] is not None}


def _contact_model(path: str, c: dict) -> ContactModel:
    slots = {}
    for slot in SLOTS:
        if c[slot] is not None:
            slots[slot] = _submodel(f"{path}.{slot}", slot, c[slot])
    try:
        return ContactModel(**slots, no_tension=c["no_tension"])
    except (ValueError, TypeError) as exc:
        raise CaseError(f"{path}: {exc}") from None


def _size_groups(case):
    from ..generate import SizeGroup
    out = []
    for name, g in case["groups"].items():
        if g["radius"] is not None:
            out.append(SizeGroup.fixed(name, g["radius"], g["fraction"]))
        elif g["mean"] is not None:
            out.append(SizeGroup.normal(name, g["mean"], g["std"], g["fraction"], g["rmin"], g["rmax"]))
        else:
            out.append(SizeGroup.uniform(name, g["rmin"], g["rmax"], g["fraction"]))
    return out


def _container(case):
    from ..generate import Box, Cylinder
    sp = case["specimen"]
    if sp["container"] == "box":
        return Box(tuple(sp["lo"]), tuple(sp["hi"]))
    return Cylinder(tuple(sp["center"]), sp["radius"], sp["zmin"], sp["zmax"])


# ---------------------------------------------------------------------------- building
@dataclass
class BuiltCase:
    """What build_case made: the model, the specimen report, the recorder and its helpers."""

    model: Any
    case: dict
    specimen: Any
    recorder: Any
    critical_dt: float
    warnings: list
    coupling: Any = None


def _contacts_probe_dt(case, threads=1) -> float:
    """Critical time step estimated on a probe model: one ball of each group's smallest radius,
    apart, with the case's contact models (PFC rates a ball without contacts as if it had one
    contact of its own kind).  A packed specimen has more contacts per ball: its own critical
    step is smaller, and ``run`` takes it from the built model."""
    from ..model import Model
    m = Model(threads=threads)
    gr = _size_groups(case)
    x = 0.0
    for g in gr:
        dens = case["groups"][g.name]["density"]
        m.add_balls([[x, 0.0, 0.0]], g.rmin, dens, group=g.name)
        x += 4.0 * g.rmax + 1.0
    _set_contacts(m, case)
    return m.critical_timestep()


def _material(path: str, spec: dict) -> Material:
    try:
        return Material(**spec)
    except (ValueError, TypeError) as exc:
        raise CaseError(f"{path}: {exc}") from None


def _set_contacts(m, case) -> None:
    for i, c in enumerate(case["contacts"]):
        if c["between"] is None:
            m.set_contact(_contact_model(f"contacts[{i}]", c))
    for i, c in enumerate(case["contacts"]):
        if c["between"] is not None:
            m.set_contact(_contact_model(f"contacts[{i}]", c), between=tuple(c["between"]))
    for label, spec in case["materials"].items():     # after the named pairs, which take precedence
        m.set_material(label, _material(f"materials.{label}", spec))


def build_case(case: dict, threads: int | None = None, log=None) -> BuiltCase:
    """Build the model of a resolved case through the public API (generation included)."""
    from .. import generate as gen
    from .. import measure
    from ..model import Model

    say = log or (lambda s: None)
    mc = case["model"]
    threads = threads if threads is not None else mc["threads"]
    m = Model(threads=threads, skin=mc["skin"])
    cont = _container(case)
    sp = case["specimen"]
    say(f"generating the specimen ({sp['method']}, porosity {sp['porosity']:g}) ...")
    try:
        spec = gen.generate(cont, _size_groups(case), sp["porosity"], seed=case["case"]["seed"],
                            method=sp["method"], max_overlap=sp["max_overlap"], threads=threads)
    except ValueError as exc:
        raise CaseError(f"specimen: {exc}") from None
    density = {name: g["density"] for name, g in case["groups"].items()}
    gen.add_specimen(m, spec, density=density, walls=False)
    if sp["walls"]:
        hole = {}
        if sp["hole_radius"] is not None:
            hole = {"hole_radius": sp["hole_radius"], "hole_center": sp["hole_center"]}
        try:
            cont.add_walls(m, **hole)
        except ValueError as exc:
            raise CaseError(f"specimen: {exc}") from None
    for i, w in enumerate(case["walls"]):
        try:
            if w["kind"] == "box":
                m.add_box_walls(w["lo"], w["hi"], prefix=w["prefix"])
            elif w["kind"] == "cylinder":
                m.add_cylinder_wall(w["name"], w["point"], w["radius"], axis=w["axis"] or (0.0, 0.0, 1.0),
                                    zmin=w["zmin"], zmax=w["zmax"])
            else:
                m.add_wall(w["name"], w["point"], w["normal"], size=w["size"], axis=w["axis"],
                           hole_radius=w["hole_radius"], hole_size=w["hole_size"], hole_center=w["hole_center"],
                           screen=w["screen"])
        except ValueError as exc:
            raise CaseError(f"walls[{i}]: {exc}") from None
    _set_contacts(m, case)
    m.gravity = mc["gravity"]
    m.local_damping = mc["local_damping"]
    for gname, g in case["groups"].items():
        if g["body_force"] is not None:
            m.set_body_force(gname, g["body_force"])
    areas = _wall_names(case)
    for s in case["servos"]:
        area = s["area"] if s["area"] is not None else (areas[s["wall"]] if m.walls[s["wall"]].kind == "plane"
                                                        else None)
        m.walls[s["wall"]].servo(s["stress"], area=area, gain=s["gain"], max_velocity=s["max_velocity"])
    run = case["run"]
    m.outlet_interval = run["outlet_interval"]
    for o in case["outlets"]:
        m.add_outlet(o["lo"], o["hi"])
    crit = m.critical_timestep()
    warnings = []
    if run["dt"] is not None:
        if run["dt"] > crit and run["allow_large_dt"]:
            warnings.append(f"run.dt = {run['dt']:g}: {run['dt'] / crit:.2f} times the critical time step "
                            f"{crit:.4g} s (allowed by run.allow_large_dt)")
            m.allow_large_timestep = True
        elif run["dt"] > crit:
            raise CaseError(f"run.dt = {run['dt']!r}: exceeds the critical time step {crit:.4g} s of the built "
                            f"model; lower it (or use dt_factor, or set run.allow_large_dt)")
        elif run["dt"] > 0.8 * crit:
            warnings.append(f"run.dt = {run['dt']:g}: {run['dt'] / crit:.2f} of the critical time step "
                            f"{crit:.4g} s; 0.5 or less is safer")
        m.dt = run["dt"]
    else:
        m.dt = run["dt_factor"] * crit
    coupling = _coupling(m, case) if case["fluid"] is not None else None
    rec = measure.Recorder(m, interval=case["recorder"]["interval"])
    for q in case["measurements"]:
        rec.add(q["name"], _quantity(m, q, areas))
    if coupling is not None:
        rec.add("fluid", _fluid_quantity(coupling, *flow_axis(case)))
    return BuiltCase(m, case, spec, rec, crit, warnings, coupling)


def _coupling(m, case):
    """The ``Coupling`` of the [fluid] section (public constructor only)."""
    from ..coupling import Coupling
    from ..fluid import FlowRate, Fluid, Impermeable, Pressure, Velocity
    fl = case["fluid"]
    make = {"velocity": Velocity, "flow_rate": FlowRate, "pressure": Pressure}
    boundary = {}
    grid = fluid_grid(case)
    for face, bc in fl["boundary"].items():
        kind, v = next(iter(bc.items()))
        if "opening" in bc:
            op = bc["opening"]
            boundary[face] = Pressure(v, open_fraction=grid.opening_fraction(face, op["center"], op["radius"]))
        else:
            boundary[face] = Impermeable() if kind == "impermeable" else make[kind](v)
    medium = {"model": fl["permeability"], "cap": fl["porosity_cap"]}
    if fl["permeability"] == "constant":
        medium["permeability"] = fl["permeability_value"]
    porosity = {"overlap": fl["overlap"]}
    if fl["correction"]:
        porosity["correction"] = True
    try:
        return Coupling(m, grid, boundary, fluid=Fluid(fl["density"], fl["viscosity"]),
                        drag=fl["drag"], velocity=fl["velocity"], closure=fl["closure"],
                        porosity_every=fl["porosity_interval"], solve_every=fl["solve_interval"],
                        porosity_method=fl["porosity_method"], porosity_options=porosity, medium_options=medium,
                        flow_options={"regime": fl["regime"]}, gravity="model" if fl["gravity"] else None,
                        interpolate=fl["interpolate"], porosity_source=fl["porosity_source"],
                        follow=fl["follow"], follow_axis="xyz".index(fl["follow_axis"]))
    except (ValueError, TypeError) as exc:
        raise CaseError(f"fluid: {exc}") from None


def _fluid_quantity(c, axis: int, inlet_min: bool):
    """Recorder quantity of the coupled flow (columns fluid.*; NaN before the first solve)."""
    return partial(_q_fluid, c, axis, inlet_min)


def _q_fluid(c, axis: int, inlet_min: bool, mm):
    layers = c.grid.shape[axis]
    across = tuple(a for a in range(3) if a != axis)
    f = c.flow
    if f is None:
        nan = float("nan")
        return {"pressure_drop": nan, "flow_rate": nan, "relative_imbalance": nan, "max_reynolds": nan,
                "mean_porosity": nan, "pressure_profile": np.full(layers, nan)}
    dyn = f.dynamic_pressure.mean(axis=across)
    return {"pressure_drop": float(dyn[0] - dyn[-1]) if inlet_min else float(dyn[-1] - dyn[0]),
            "flow_rate": float(sum(v for v in f.boundary_inflow.values() if v > 0)),
            "relative_imbalance": c.solves[-1].relative_imbalance if c.solves else float("nan"),
            "max_reynolds": f.max_reynolds, "mean_porosity": float(np.mean(c.medium.porosity)),
            "pressure_profile": f.pressure.mean(axis=across)}


# The recorder's quantities are module-level functions bound with functools.partial (not
# lambdas), so that a run's state pickles whole into a checkpoint.
def _q_coordination(group, mm):
    from .. import measure
    return measure.coordination_number(mm, group=group)


def _q_grid_coordination(grid, group, mm):
    return grid.coordination_number(mm, group=group)


def _q_displacement(disp, mm):
    return disp.stats()


def _q_mass(tracker, mm):
    return {"remaining": tracker.remaining(), "lost": tracker.lost()}


def _q_kinetic_energy(mm):
    return mm.kinetic_energy()


def _q_unbalanced(mm):
    from .. import measure
    return measure.unbalanced_force_ratio(mm)


def _q_weight(mm):
    return float(np.sum(mm.balls.mass)) * float(np.linalg.norm(mm.gravity))


def _q_wall_component(name, attr, i, mm):
    return float(getattr(mm.walls[name], attr)[i])


def _q_wall_normal_force(name, mm):
    return mm.walls[name].normal_force


def _q_wall_stress(name, area, mm):
    return mm.walls[name].normal_force / (mm.walls[name].area or area)


def _quantity(m, q, areas):
    from .. import measure
    kind = q["kind"]
    if kind in ("porosity", "coordination"):
        if q["lo"] is None:
            return partial(_q_coordination, q["group"])
        if q["follow"] is not None:
            top, bottom = (list(q["follow"]) + [None])[:2]
            grid = measure.FollowingGrid(m, q["lo"], q["hi"], q["shape"], axis="xyz".index(q["follow_axis"]),
                                         hi_wall=top, lo_wall=bottom, kind=q["region"], radius=q["radius"])
        else:
            grid = measure.region_grid(q["lo"], q["hi"], q["shape"], kind=q["region"], radius=q["radius"])
        if kind == "porosity":
            return grid.porosity
        return partial(_q_grid_coordination, grid, q["group"])
    if kind == "displacement":
        return partial(_q_displacement, measure.Displacements(m))
    if kind == "mass":
        return partial(_q_mass, measure.MassTracker(m))
    if kind == "kinetic_energy":
        return _q_kinetic_energy
    if kind == "unbalanced_force_ratio":
        return _q_unbalanced
    if kind == "weight":
        return _q_weight
    name, quant = q["wall"], q["quantity"]
    if quant.startswith("position_") or quant.startswith("force_"):
        attr, ax = quant.split("_")
        return partial(_q_wall_component, name, attr, "xyz".index(ax))
    if quant == "normal_force":
        return partial(_q_wall_normal_force, name)
    return partial(_q_wall_stress, name, areas.get(name))


# ---------------------------------------------------------------------------- check and run
def planned_steps(case: dict, dt: float) -> tuple[int, bool]:
    """(steps, exact): the run's length, or its max_steps for a run until equilibrium."""
    run = case["run"]
    if run["steps"] is not None:
        return run["steps"], True
    if run["time"] is not None:
        return int(math.ceil(run["time"] / dt - 1e-9)), True
    return run["max_steps"], False


def check_case(case: dict, threads: int | None = None) -> dict:
    """The summary `seepdem check` prints, without generating the specimen: expected ball
    counts per group, the critical time step (probe estimate), dt, steps, run time, memory."""
    from ..model import default_threads
    if case.get("validation") is not None:
        return {"name": case["case"]["name"], "validation": dict(case["validation"]), "warnings": []}
    cont = _container(case)
    sp = case["specimen"]
    vs = (1.0 - sp["porosity"]) * cont.volume
    counts = {g.name: int(round(g.fraction * vs / g.mean_volume())) for g in _size_groups(case)}
    crit = _contacts_probe_dt(case)
    run = case["run"]
    dt = run["dt"] if run["dt"] is not None else run["dt_factor"] * crit
    warnings = []
    if run["dt"] is not None:
        if dt > crit:
            raise CaseError(f"run.dt = {dt!r}: exceeds the critical time step estimate {crit:.4g} s; lower it "
                            f"(or use dt_factor)")
        if dt > 0.8 * crit:
            warnings.append(f"run.dt = {dt:g}: {dt / crit:.2f} of the critical time step estimate {crit:.4g} s "
                            f"(a packed specimen's is smaller); 0.5 or less is safer")
    steps, exact = planned_steps(case, dt)
    n = sum(counts.values())
    th = threads or case["model"]["threads"] or default_threads()
    fluid = None
    if case["fluid"] is not None:
        fl, grid = case["fluid"], fluid_grid(case)
        rmax = max(g.rmax for g in _size_groups(case))
        fluid = {"cells": list(grid.shape), "spacing": grid.spacing.tolist(),
                 "ratio": float(grid.spacing.min()) / (2.0 * rmax), "solve_interval": fl["solve_interval"],
                 "porosity_interval": fl["porosity_interval"] or fl["solve_interval"],
                 "solves": -(-steps // fl["solve_interval"]), "axis": "xyz"[flow_axis(case)[0]]}
    return {"name": case["case"]["name"], "balls": counts, "total_balls": n, "critical_dt": crit, "dt": dt,
            "steps": steps, "steps_exact": exact, "simulated_time": steps * dt, "threads": th,
            "estimated_seconds": n * steps / (SPEED_PER_THREAD * th), "estimated_bytes": n * BYTES_PER_BALL,
            "fluid": fluid, "warnings": warnings}


def format_check(s: dict) -> str:
    lines = [f"case {s['name']!r}: valid"]
    if "validation" in s:
        v = dict(s["validation"])
        lines.append(f"  validation check    {v.pop('check')!r}")
        lines += [f"    {k:18s}{val!r}" for k, val in v.items()]
        return "\n".join(lines)
    lines.append(f"  balls (expected)    {s['total_balls']}  (" +
                 ", ".join(f"{k} {v}" for k, v in s["balls"].items()) + ")")
    lines.append(f"  time step           dt = {s['dt']:.4g} s, critical {s['critical_dt']:.4g} s "
                 f"(ratio {s['dt'] / s['critical_dt']:.2f}; probe estimate)")
    if s["steps_exact"]:
        lines.append(f"  steps               {s['steps']} ({s['simulated_time']:.4g} s simulated)")
    else:
        lines.append(f"  steps               until equilibrium, at most {s['steps']} "
                     f"({s['simulated_time']:.4g} s simulated)")
    f = s.get("fluid")
    if f:
        lines.append(f"  fluid grid          {' x '.join(map(str, f['cells']))} cells of "
                     f"{' x '.join(f'{h:.3g}' for h in f['spacing'])} m (R = cell / largest diameter "
                     f"{f['ratio']:.3g}), flow along {f['axis']}")
        lines.append(f"  coupling            flow solved every {f['solve_interval']} steps "
                     f"({'at most ' if not s['steps_exact'] else ''}{f['solves']} solves), porosity every "
                     f"{f['porosity_interval']}")
    lines.append(f"  estimated run time  {_duration(s['estimated_seconds'])} on {s['threads']} thread(s)"
                 f"{' (at most)' if not s['steps_exact'] else ''}")
    lines.append(f"  estimated memory    {s['estimated_bytes'] / 2**20:.1f} MiB")
    return "\n".join(lines)


def _duration(sec: float) -> str:
    if sec < 120:
        return f"{sec:.3g} s"
    if sec < 7200:
        return f"{sec / 60:.3g} min"
    return f"{sec / 3600:.3g} h"


def run_case(case: dict, out_dir, threads: int | None = None, quiet: bool = False, log=None,
             progress: bool | None = None, _stop_at: int | None = None) -> dict:
    """Build and run a resolved case (the loop, checkpoints and faults: :mod:`seepdem.io.runner`)."""
    chk = validation_check(case)
    if chk is not None:
        from ..validation.checks import run_check
        res = run_check(chk, out_dir, threads=threads or 1, case=case)
        return {"validation": res, "out_dir": str(out_dir)}
    from .runner import run_case as _run
    return _run(case, out_dir, threads=threads, quiet=quiet, log=log, progress=progress, _stop_at=_stop_at)


# ---------------------------------------------------------------------------- documentation
def _default_text(k: Key) -> str:
    if k.default is REQUIRED:
        return "**required**"
    if k.default is None:
        return "—"
    if isinstance(k.default, bool):
        return "true" if k.default else "false"
    if isinstance(k.default, str):
        return f'"{k.default}"'
    return f"{k.default}"


def _allowed_text(k: Key) -> str:
    if k.kind == "float/str":
        return " or ".join([_range_text(k).replace("must be ", "")] + [f'"{c}"' for c in k.choices])
    if k.choices:
        return ", ".join(f'"{c}"' for c in k.choices)
    if k.lo is not None or k.hi is not None:
        return _range_text(k).replace("must lie in ", "").replace("must be ", "")
    return ""


def schema_markdown() -> str:
    """docs/case-files.md, generated from SCHEMA and SUBMODELS."""
    out = ["# Case files", "",
           "<!-- Generated by seepdem.io.case.schema_markdown(); tests/io/test_case.py checks it. -->", "",
           "A case file is TOML (read with Python's `tomllib`). `seepdem check CASE.toml` validates it and "
           "prints a summary; `seepdem run CASE.toml [--out DIR] [--set key=value ...] [--threads N] "
           "[--quiet]` runs it and writes a CSV time series with a JSON sidecar (the resolved case, the "
           "seepdem version and the seed; the steps, wall and set-up seconds; and, under `performance`, "
           "the run's end figures: ball-ball contacts, neighbour pairs and engine bytes per ball, the "
           "process's peak resident set and the neighbour builds).", "",
           "**Units are SI throughout**: lengths m, times s, stresses Pa, densities kg/m^3, "
           "velocities m/s. The unit of every key is listed below.", "",
           "Validation happens before anything runs. Every error is one line on stderr that names the key, "
           "the value and what is allowed (`run.stepz: unknown key; did you mean 'steps'?`), and the exit "
           "code is 2. Physically dubious but legal choices (a time step near the critical one) are printed "
           "as warnings.", "",
           "Exit codes: 0 success, 2 invalid case or argument, 1 the run failed (or a validation case missed its tolerance), 3 the run diverged, 130 interrupted.", "",
           "`--set section.key=value` overrides a key before validation; the value is read as TOML "
           "(`--set run.steps=2000`, `--set groups.small.fraction=0.2`, `--set walls.0.lo=[0,0,0]`); "
           "setting one of `run.steps`, `run.time`, `run.until` replaces the other two.", "",
           "`[output]` chooses the results besides the time series: VTK frames for ParaView "
           "(`vtk_interval`), PNG plots of the standard results (`plots`) and the progress line "
           "(`seepdem run --quiet` turns it off).", "",
           "`[fluid]` couples the DEM to a coarse-grid seepage flow; without it the run is DEM only. "
           "The estimated run time of `check` counts the DEM only.", "",
           "`output.checkpoint_interval` writes checkpoints of the whole run; `seepdem run --resume DIR` "
           "continues an interrupted run.", "",
           "A case with a `[validation]` table is a **validation case** instead: it runs one of the "
           "analytic checks below and reads only `[case]`, `[validation]` and `[output]` (see the end "
           "of this page and `docs/validation.md`).", ""]
    for name, sec in SCHEMA.items():
        head = {"table": f"[{name}]", "array": f"[[{name}]]", "named": f"[{name}.<name>]"}[sec.form]
        state = " (required)" if sec.required else " (optional: off without it)" if _switchable(sec) else ""
        out += [f"## `{head}`" + state, "", sec.doc, "",
                "| key | type | unit | default | allowed | meaning |", "|---|---|---|---|---|---|"]
        for key, k in sec.keys.items():
            out.append(f"| `{key}` | {k.kind} | {k.unit or ''} | {_default_text(k)} | {_allowed_text(k)} | "
                       f"{k.doc} |")
        out.append("")
        if name == "contacts":
            out += ["### Contact sub-models", "",
                    "Ranges are checked by the sub-model classes in `seepdem.contact` (see their docstrings "
                    "for units). `normal` is required; the others are off when left out.", "",
                    "| slot | model | parameters (default) |", "|---|---|---|"]
            for slot, models in SUBMODELS.items():
                for kw, cls in models.items():
                    ps = ", ".join(f"`{p}`" + ("" if d is REQUIRED else f" ({d})")
                                   for p, d in submodel_params(cls).items())
                    out.append(f"| {slot} | `\"{kw}\"` ({cls.__name__}) | {ps} |")
            out.append("")
    from ..validation.checks import CHECKS, check_params
    out += ["## `[validation]` (validation cases)", "",
            "`check` names the check; its parameters are the other keys (all optional, SI units). The run "
            "writes the check's CSV and PNG and `validation.json` (simulated value, reference, error, "
            "tolerance); `seepdem run` prints one line and exits 1 when the error exceeds the tolerance.", "",
            "| check | what it compares | parameters (default) |", "|---|---|---|"]
    for kw, cls in CHECKS.items():
        ps = ", ".join(f"`{p}` ({d})" for p, d in check_params(kw).items())
        out.append(f"| `\"{kw}\"` | {' '.join((cls.__doc__ or '').split('.')[0].split())} | {ps} |")
    out.append("")
    out += ["## Example", "", "See `cases/validation/settle_column.toml` and `cases/goaf/goaf_small.toml`.", ""]
    return "\n".join(out)


if __name__ == "__main__":          # python -m seepdem.io.case > docs/case-files.md
    sys.stdout.write(schema_markdown())
