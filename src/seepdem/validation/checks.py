"""Validation checks as runnable cases (issue 7: ``cases/validation/``, ``docs/validation.md``).

Each check is a dataclass whose fields are its parameters (the keys of a case file's
``[validation]`` table next to ``check = "<name>"``) and whose ``run(out_dir, threads)`` builds the
problem through the public API, runs it, writes a CSV of what it measured and a PNG figure, and
returns a ``CheckResult``: the simulated and the reference value, the signed relative error and
the tolerance it must stay within. ``CHECKS`` maps the case keyword to the class.

The references are analytic (METHOD.md and the textbooks named in each docstring); no check
compares against a stored output of seepdem itself.
"""
from __future__ import annotations

import csv
import json
import math
from dataclasses import MISSING, asdict, dataclass, field, fields
from pathlib import Path

import numpy as np

__all__ = ["CHECKS", "CheckResult", "check_params", "make_check", "run_check"]


@dataclass
class CheckResult:
    """What a validation check measured against its reference."""

    check: str
    quantity: str
    unit: str
    simulated: float
    reference: float
    error: float                  # (simulated − reference) / reference, signed
    tolerance: float              # |error| must stay within it
    reference_text: str           # the formula or the source of the reference
    details: dict = field(default_factory=dict)
    files: list = field(default_factory=list)

    @property
    def passed(self) -> bool:
        return bool(abs(self.error) <= self.tolerance)

    def line(self) -> str:
        u = f" {self.unit}" if self.unit not in ("", "-") else ""
        return (f"{self.check}: {self.quantity} {self.simulated:.6g}{u}, reference "
                f"{self.reference:.6g}{u} ({self.reference_text}); error {100 * self.error:+.3f} % "
                f"(tolerance {100 * self.tolerance:g} %): {'PASS' if self.passed else 'FAIL'}")


def _positive(name, v):
    if not (isinstance(v, (int, float)) and math.isfinite(v) and v > 0):
        raise ValueError(f"{name} = {v!r}: must be a number > 0")


def _in(name, v, lo, hi):
    if not (isinstance(v, (int, float)) and lo < v < hi):
        raise ValueError(f"{name} = {v!r}: must lie in ({lo:g}, {hi:g})")


def _write_rows(path: Path, names, rows) -> Path:
    from ..io.atomic import atomic_write

    def w(fh):
        cw = csv.writer(fh)
        cw.writerow(names)
        cw.writerows(rows)
    return atomic_write(path, w, binary=False)


def _plot(path: Path, title, xlabel, ylabel, curves, hline=None, hlabel=None) -> Path:
    """One panel: curves = [(x, y, label, style)], an optional reference line."""
    from ..io.plots import _figure, save_png
    fig, (ax,) = _figure(title, xlabel, ylabel)
    for x, y, label, style in curves:
        ax.plot(x, y, style, label=label)
    if hline is not None:
        ax.axhline(hline, color="k", lw=0.8, ls="--", label=hlabel)
    ax.legend(loc="best", fontsize=8)
    return save_png(fig, path)


def _mass(r, rho):
    return rho * 4.0 / 3.0 * math.pi * r**3


# ----------------------------------------------------------------------------------- contacts
@dataclass
class RollingResistance:
    """A sphere rolling without slip on a flat wall under the PFC rolling-resistance linear
    model decelerates under the constant limiting moment μr R̄ Fn (R̄ = R at a wall), a = μr g /
    1.4 for a solid sphere (I = 2/5 m R²), and stops after s = 0.7 v0² / (μr g) (issue 3)."""

    rolling_friction: float = 0.2
    velocity: float = 0.05          # initial rolling speed [m/s]
    radius: float = 0.005           # [m]
    kn: float = 1e5                 # normal stiffness [N/m]
    friction: float = 0.8
    density: float = 2600.0
    gravity: float = 9.81
    dt: float = 2e-6
    tolerance: float = 0.02

    def __post_init__(self):
        for n in ("rolling_friction", "velocity", "radius", "kn", "friction", "density", "gravity", "dt",
                  "tolerance"):
            _positive(n, getattr(self, n))

    def run(self, out: Path, threads: int = 1) -> CheckResult:
        import seepdem
        from seepdem import ContactModel, Linear, LinearSpring, RRLinear, Viscous
        r, g, v0 = self.radius, self.gravity, self.velocity
        m = seepdem.Model(threads=threads)
        m.add_wall("floor", [0, 0, 0], [0, 0, 1])
        m.set_contact(ContactModel(normal=Linear(kn=self.kn, ks=self.kn / 2), damping=Viscous(0.5, 0.0),
                                   tangential=LinearSpring(self.friction), rolling=RRLinear(self.rolling_friction)))
        ov = _mass(r, self.density) * g / self.kn
        m.add_balls([[0, 0, r - ov]], r, self.density, velocity=[[v0, 0, 0]])
        m.balls.angular_velocity = [[0, v0 / r, 0]]
        m.gravity = [0, 0, -g]
        m.dt = self.dt
        x0 = float(m.balls.position[0, 0])
        s_ref = 0.7 * v0**2 / (self.rolling_friction * g)
        t_ref = v0 / (self.rolling_friction * g / 1.4)
        rows = [(0.0, 0.0, v0)]
        while m.balls.velocity[0, 0] > 0.0:
            m.cycle(50)
            rows.append((m.time, float(m.balls.position[0, 0]) - x0, float(m.balls.velocity[0, 0])))
            if m.time > 10 * t_ref:
                raise RuntimeError(f"rolling_resistance: the ball still rolls after {m.time:.3g} s "
                                   f"(10 x the analytic stopping time)")
        s = rows[-1][1]
        t = np.array([x[0] for x in rows])
        files = [_write_rows(out / "rolling_resistance.csv", ["time", "distance", "velocity"], rows),
                 _plot(out / "rolling_resistance.png", "Rolling resistance: a sphere rolling to rest", "time [s]",
                       "speed [m/s]", [(t, [x[2] for x in rows], "seepdem", "-"),
                                       (t, np.maximum(v0 - self.rolling_friction * g / 1.4 * t, 0.0),
                                        "analytic v0 − μr g t / 1.4", "k:")])]
        return CheckResult("rolling_resistance", "stopping distance", "m", s, s_ref, s / s_ref - 1.0,
                           self.tolerance, "0.7 v0² / (μr g)", {"stopping_time": float(m.time),
                                                                "stopping_time_reference": t_ref}, files)


@dataclass
class HertzImpact:
    """Head-on impact of two equal elastic spheres under Hertz–Mindlin: the contact lasts
    t = 2.87 (m*² / (R* E*² v))^(1/5) (Johnson 1985, Contact Mechanics §11.4), m* = m/2,
    R* = R/2, E* = E / (2 (1 − ν²)), v the approach speed; restitution 1 (issue 3)."""

    young: float = 1e8              # [Pa]
    poisson: float = 0.3
    radius: float = 0.005           # [m]
    velocity: float = 0.5           # speed of each sphere [m/s]
    density: float = 2600.0
    steps_per_contact: float = 2000.0
    tolerance: float = 0.02

    def __post_init__(self):
        for n in ("young", "radius", "velocity", "density", "steps_per_contact", "tolerance"):
            _positive(n, getattr(self, n))
        _in("poisson", self.poisson, -1.0, 0.5)

    def run(self, out: Path, threads: int = 1) -> CheckResult:
        import seepdem
        from seepdem import ContactModel, Hertz, Mindlin
        r, v, nu = self.radius, self.velocity, self.poisson
        es = self.young / (2 * (1 - nu**2))
        ms, rs = _mass(r, self.density) / 2, r / 2
        t_ref = 2.87 * (ms**2 / (rs * es**2 * 2 * v)) ** 0.2
        m = seepdem.Model(threads=threads)
        m.add_balls([[-r - 1e-5, 0, 0], [r + 1e-5, 0, 0]], r, self.density, velocity=[[v, 0, 0], [-v, 0, 0]])
        m.set_contact(ContactModel(normal=Hertz(self.young, nu), tangential=Mindlin(0.5)))
        m.dt = t_ref / self.steps_per_contact
        touched, n, rows = False, 0, []
        while True:
            m.cycle(1)
            c = m.contacts()
            if len(c["overlap"]):
                touched, n = True, n + 1
                rows.append((m.time, float(c["overlap"][0]), float(np.linalg.norm(c["fn"][0]))))
            elif touched:
                break
            if m.step > 100 * self.steps_per_contact:
                raise RuntimeError("hertz_impact: no impact within 100 contact times")
        vel = m.balls.velocity[:, 0]
        e = float((vel.max() - vel.min()) / (2 * v))
        duration = n * m.dt
        ov = np.array([x[1] for x in rows])
        files = [_write_rows(out / "hertz_impact.csv", ["time", "overlap", "normal_force"], rows),
                 _plot(out / "hertz_impact.png", "Hertz impact: normal force against overlap", "overlap [m]",
                       "normal force [N]", [(ov, [x[2] for x in rows], "seepdem", "-"),
                                            (ov, 4 / 3 * es * math.sqrt(rs) * ov**1.5, "4/3 E* √R* δ^1.5", "k:")])]
        return CheckResult("hertz_impact", "contact duration", "s", duration, t_ref, duration / t_ref - 1.0,
                           self.tolerance, "2.87 (m*² / (R* E*² v))^(1/5)", {"restitution": e}, files)


# -------------------------------------------------------------------------------------- fluid
@dataclass
class TerminalVelocity:
    """A single sphere settling in still water reaches the terminal velocity of its drag law:
    |F_drag(v_t)| = (4/3) π r³ (ρ_p − ρ_f) g (issue 5). The drag is applied from Python every
    step through ``balls.applied_force`` (the drag laws of ``seepdem.fluid.drag``)."""

    radius: float = 0.003
    density: float = 2600.0
    law: str = "di_felice"
    fluid_density: float = 1000.0
    viscosity: float = 1e-3
    gravity: float = 9.81
    tolerance: float = 0.02

    def __post_init__(self):
        from ..fluid import drag
        for n in ("radius", "density", "fluid_density", "viscosity", "gravity", "tolerance"):
            _positive(n, getattr(self, n))
        if self.law not in drag.DRAG_LAWS:
            raise ValueError(f"law = {self.law!r}: must be one of {', '.join(map(repr, drag.DRAG_LAWS))}")
        if self.density <= self.fluid_density:
            raise ValueError(f"density = {self.density!r}: must exceed fluid_density = {self.fluid_density!r} "
                             f"(the sphere must sink)")

    def run(self, out: Path, threads: int = 1) -> CheckResult:
        import seepdem
        from ..fluid import drag
        r, g, rho, mu = self.radius, self.gravity, self.fluid_density, self.viscosity
        v_t = drag.terminal_velocity(r, self.density, rho, mu, gravity=g, law=self.law, porosity=1.0)
        tau = v_t / g
        m = seepdem.Model(threads=threads)
        m.add_balls([[0.0, 0.0, 0.0]], r, density=self.density)
        m.gravity = (0.0, 0.0, -g)
        m.local_damping = 0.0
        m.allow_large_timestep = True          # no contacts: only the drag limits the step
        m.dt = tau / 200.0
        f_law = drag.DRAG_LAWS[self.law]
        buoy = drag.buoyancy_force([r], rho, [0.0, 0.0, -g])
        rows = []
        for i in range(int(12 * tau / m.dt)):
            v = m.balls.velocity
            m.balls.applied_force = f_law([r], -v, 1.0, rho, mu) + buoy
            m.cycle(1)
            if i % 10 == 0:
                rows.append((m.time, -float(m.balls.velocity[0, 2])))
        vz = -float(m.balls.velocity[0, 2])
        rows.append((m.time, vz))
        t = [x[0] for x in rows]
        files = [_write_rows(out / "terminal_velocity.csv", ["time", "settling_velocity"], rows),
                 _plot(out / "terminal_velocity.png", f"Settling sphere, {self.law} drag", "time [s]",
                       "settling velocity [m/s]", [(t, [x[1] for x in rows], "seepdem", "-")], v_t, "v_t")]
        return CheckResult("terminal_velocity", "settling velocity after 12 v_t/g", "m/s", vz, v_t, vz / v_t - 1.0,
                           self.tolerance, f"root of |F_{self.law}(v)| = (4/3) π r³ (ρp − ρf) g",
                           {"time": m.time, "reynolds": rho * v_t * 2 * r / mu}, files)


@dataclass
class DarcyLayers:
    """Steady Darcy flow through two porous layers in series along z (Kozeny–Carman K from each
    layer's porosity and grain diameter): q = Δp / (μ (L1/K1 + L2/K2)) (issue 5)."""

    porosity1: float = 0.3
    porosity2: float = 0.5
    diameter: float = 0.001
    length: float = 0.2             # of each layer [m]
    width: float = 0.1
    cells: int = 10                 # along each layer
    pressure: float = 500.0         # inlet [Pa]; outlet 0
    viscosity: float = 1e-3
    tolerance: float = 0.005

    def __post_init__(self):
        for n in ("diameter", "length", "width", "pressure", "viscosity", "tolerance"):
            _positive(n, getattr(self, n))
        _in("porosity1", self.porosity1, 0.0, 1.0)
        _in("porosity2", self.porosity2, 0.0, 1.0)
        if not (isinstance(self.cells, int) and self.cells >= 1):
            raise ValueError(f"cells = {self.cells!r}: must be a whole number >= 1")

    def run(self, out: Path, threads: int = 1) -> CheckResult:
        from ..fluid import Pressure, make_grid, make_medium, solve_flow
        from ..fluid.permeability import kozeny_carman
        from ..fluid.properties import Fluid
        n, L, w = self.cells, self.length, self.width
        g = make_grid([0, 0, 0], [w, w, 2 * L], shape=(2, 2, 2 * n))
        phi = np.empty(g.shape)
        phi[..., :n], phi[..., n:] = self.porosity1, self.porosity2
        med = make_medium(phi, self.diameter)
        fl = Fluid(1000.0, self.viscosity)
        f = solve_flow(g, med, {"zmin": Pressure(self.pressure), "zmax": Pressure(0.0)}, fluid=fl)
        k1, k2 = (float(kozeny_carman(np.array(p), self.diameter)) for p in (self.porosity1, self.porosity2))
        q_ref = self.pressure / (self.viscosity * (L / k1 + L / k2))
        q = float(f.boundary_inflow["zmin"]) / (w * w)
        z = (np.arange(2 * n) + 0.5) * (L / n)
        p = f.pressure[0, 0, :]
        p_ref = np.where(z < L, self.pressure - q_ref * self.viscosity * z / k1,
                         q_ref * self.viscosity * (2 * L - z) / k2)
        files = [_write_rows(out / "darcy_layers.csv", ["z", "pressure", "pressure_analytic"],
                             zip(z.tolist(), p.tolist(), p_ref.tolist())),
                 _plot(out / "darcy_layers.png", "Darcy flow through two layers in series", "z [m]",
                       "pressure [Pa]", [(z, p, "seepdem (cell centres)", "o"), (z, p_ref, "analytic", "k-")])]
        return CheckResult("darcy_layers", "superficial velocity", "m/s", q, q_ref, q / q_ref - 1.0, self.tolerance,
                           "Δp / (μ (L1/K1 + L2/K2)), Kozeny–Carman K", {"K1": k1, "K2": k2}, files)


# ------------------------------------------------------------------------------ error analysis
@dataclass
class ErrorAnalysis:
    """The goaf study's error analysis of the coarse-grid fluid (``error_analysis`` module):
    simulated superficial velocity and Di Felice drag against Darcy/Kozeny–Carman/Di Felice theory
    for each R = cell size / particle diameter, porosity and porosity method. Writes the whole
    table (CSV and Markdown) and the error plots; the checked figure is the largest |error| of the
    exact-volume method over R >= ``check_min_ratio`` and porosity in [``check_porosity_min``,
    ``check_porosity_max``] (issue 5: under 5 % for R >= 2 and porosity 0.2–0.6)."""

    ratios: list = field(default_factory=lambda: [1.0, 2.0, 3.0, 5.0, 10.0, 20.0])
    porosities: list = field(default_factory=lambda: [0.1, 0.2, 0.3, 0.4, 0.5, 0.6])
    methods: list = field(default_factory=lambda: ["centre", "centre+correction", "exact"])
    radius: float = 0.025
    inlet_pressure: float = 500.0
    width_d: float = 20.0           # box width in particle diameters
    length_d: float = 40.0          # box length along the flow in particle diameters
    jitter: float = 0.03
    seed: int = 0
    overlap: str = "subtract"
    check_min_ratio: float = 2.0
    check_porosity_min: float = 0.2
    check_porosity_max: float = 0.6
    tolerance: float = 0.05

    def __post_init__(self):
        from .error_analysis import METHODS
        for n in ("radius", "inlet_pressure", "width_d", "length_d", "tolerance"):
            _positive(n, getattr(self, n))
        for n, lo, hi in (("ratios", 0.0, math.inf), ("porosities", 0.0, 1.0)):
            v = getattr(self, n)
            if not (isinstance(v, list) and v and all(isinstance(x, (int, float)) and lo < x < hi for x in v)):
                raise ValueError(f"{n} = {v!r}: must be a non-empty list of numbers in ({lo:g}, {hi:g})")
            setattr(self, n, [float(x) for x in v])
        bad = [x for x in self.methods if x not in METHODS] if isinstance(self.methods, list) else [self.methods]
        if bad or not self.methods:
            raise ValueError(f"methods = {self.methods!r}: a non-empty list of {', '.join(map(repr, METHODS))}")
        if self.overlap not in ("subtract", "report"):
            raise ValueError(f"overlap = {self.overlap!r}: must be 'subtract' or 'report'")
        if "exact" not in self.methods:
            raise ValueError(f"methods = {self.methods!r}: must include 'exact' (the checked figure)")

    def run(self, out: Path, threads: int = 1) -> CheckResult:
        from . import error_analysis as ea
        rows = ea.error_table(tuple(self.ratios), tuple(self.porosities), tuple(self.methods), radius=self.radius,
                              inlet_pressure=self.inlet_pressure, jitter=self.jitter, seed=self.seed,
                              overlap=self.overlap, width_d=self.width_d, length_d=self.length_d)
        files = [ea.write_csv(rows, out / "error_analysis.csv"), ea.write_markdown(rows, out / "error_analysis.md"),
                 *ea.plot_errors(rows, out)]
        window = [r for r in rows if r.ratio >= self.check_min_ratio
                  and self.check_porosity_min <= r.target_porosity <= self.check_porosity_max]
        sel = [r for r in window if r.method == "exact"]
        if not sel:
            raise ValueError("validation: no exact-method row has R >= check_min_ratio and a porosity in "
                             "[check_porosity_min, check_porosity_max]; widen ratios or porosities")
        worst = max(sel, key=lambda r: max(abs(r.velocity_error), abs(r.drag_error)))
        err = worst.velocity_error if abs(worst.velocity_error) >= abs(worst.drag_error) else worst.drag_error
        by_method = {m: max(max(abs(r.velocity_error), abs(r.drag_error)) for r in window if r.method == m)
                     for m in self.methods}
        # the checked quantity is an error itself: simulated = 1 + error against a reference of 1
        return CheckResult("error_analysis", f"worst exact-method ratio to theory (R {worst.ratio:g}, porosity "
                           f"{worst.target_porosity:g})", "-", 1.0 + err, 1.0, err, self.tolerance,
                           "Darcy / Kozeny–Carman / Di Felice theory",
                           {"worst_abs_error_by_method": by_method, "rows": len(rows)}, files)


CHECKS = {"rolling_resistance": RollingResistance, "hertz_impact": HertzImpact,
          "terminal_velocity": TerminalVelocity, "darcy_layers": DarcyLayers, "error_analysis": ErrorAnalysis}


def check_params(name: str) -> dict:
    """Parameter -> default of a check."""
    cls = CHECKS[name]
    out = {}
    for f in fields(cls):
        out[f.name] = f.default if f.default_factory is MISSING else f.default_factory()
    return out


def make_check(name: str, params: dict):
    """The check ``name`` with ``params`` (ValueError naming the parameter when one is wrong)."""
    cls = CHECKS[name]
    known = check_params(name)
    for key, v in params.items():
        if key not in known:
            raise KeyError(key)
        d = known[key]
        if isinstance(d, float) and isinstance(v, int) and not isinstance(v, bool):
            params[key] = float(v)
        elif isinstance(d, bool) != isinstance(v, bool) or (not isinstance(d, bool) and
                                                           not isinstance(v, type(d))):
            want = {float: "a number", int: "a whole number", str: "a string", list: "a list"}[type(d)]
            raise ValueError(f"{key} = {v!r}: expected {want}")
    return cls(**params)


def run_check(check, out_dir, threads: int = 1, case: dict | None = None) -> CheckResult:
    """Run a check into ``out_dir``; writes ``validation.json`` (the result, the parameters and the
    case) beside the check's CSV and PNG."""
    from ..io.atomic import atomic_write
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    res = check.run(out, threads)
    res.files = [str(Path(f).relative_to(out)) for f in res.files]
    doc = {"result": {**asdict(res), "passed": res.passed}, "parameters": asdict(check), "case": case}
    atomic_write(out / "validation.json", lambda fh: json.dump(doc, fh, indent=2, default=float), binary=False)
    res.files.append("validation.json")
    return res
