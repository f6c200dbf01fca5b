"""Two-way CFD–DEM coupling: coarse-grid porosity and flow, fluid forces in the C++ cycle.

The loop (issue 5; METHOD.md "Coarse-grid fluid"):

* every ``porosity_every`` (M) steps the particles' porosity is deposited on the fluid grid
  (``fluid.porosity.compute_porosity``, exact sphere–box volumes by default) and pushed into the
  engine (the drag law's φ);
* every ``solve_every`` (N, default 100) steps the flow is re-solved on the latest porosity
  (``fluid.darcy.solve_flow``) and its per-cell superficial velocity q, porosity and dynamic
  pressure gradient ∇P are pushed into the engine;
* in between the C++ core cycles on its own: in every force evaluation each ball whose centre
  lies in the grid gets the fluid force of its cell (``cpp/seepdem/coupling/fluid_force.hpp``),
  the same formulas as ``fluid.forces.particle_forces``; balls outside the grid get none.

Closures: ``"drag"`` (a drag law on u − v plus −V_p ∇P: ``drag="di_felice"`` is the goaf study's
combination, not momentum-consistent; ``"gidaspow"``, ``"koch_hill"`` and ``"beetstra"`` are the
other laws of ``fluid.drag``, in the C++ kernel too) and ``"momentum"`` (the cell's −V_cell ∇P shared by particle volume). The
fluid velocity fed to the drag law is ``velocity="superficial"`` (q, as PFC) or
``"interstitial"`` (q/φ). Buoyancy −V_p ρ_f g is added when the flow carries gravity (by default
the model's), so the hydrostatic part is counted once.

With ``porosity_source=True`` (off by default) the flow is solved with the solid-volume change as
a mass source (METHOD.md: ∇·q = −∂φ/∂t): s = −(φ − φ_prev)/Δt from the porosity of the previous
solve, Δt the model time between the two (``fluid.darcy.porosity_rate_source``; the first solve has
none). Fluid is expelled where the solid packs. The centre method makes this term noisy.

Every solve is recorded (``Coupling.solves``): step, solve time, iterations, largest Reynolds
number, and the momentum imbalance Σ F_fluid,dynamic − (−Σ V_cell ∇P) over the particles at that
moment. ``Coupling.timers`` splits the wall time into fluid (porosity, solve, push) and DEM
(cycling, which includes the per-step fluid force). A solve that fails raises ``CouplingError``
naming the step; what was recorded stays on the ``Coupling``.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field

import numpy as np

from . import _core
from .fluid.darcy import FlowField, porosity_rate_source, solve_flow
from .fluid.forces import CLOSURES, VELOCITIES
from .fluid.grid import Grid, make_grid
from .fluid.permeability import Medium, make_medium
from .fluid.porosity import PorosityField, compute_porosity
from .fluid.properties import WATER, Fluid
from .measure import followed_extent
from ._validate import one_of, whole_number

DRAGS = ("di_felice", "gidaspow", "koch_hill", "beetstra")
"""The drag laws of ``fluid.drag.DRAG_LAWS`` that the C++ force kernel has (all of them)."""
_DRAG_CODES = {"di_felice": _core.DRAG_DI_FELICE, "gidaspow": _core.DRAG_GIDASPOW,
               "koch_hill": _core.DRAG_KOCH_HILL, "beetstra": _core.DRAG_BEETSTRA}


class CouplingError(RuntimeError):
    """The coupled run stopped (a flow solve failed). ``step`` is the model step it happened at."""

    def __init__(self, message: str, step: int):
        super().__init__(message)
        self.step = step


@dataclass
class SolveRecord:
    """One flow solve of a coupled run.

    Attributes:
        step: model step at which the fields were computed.
        solve_time: wall time of the flow solve [s].
        iterations: non-linear iterations of the solve.
        max_reynolds: largest cell Reynolds number [-].
        pressure_drop_force: (3,) −Σ_cells V_cell ∇P [N] (what the fluid gives up).
        fluid_on_solid: (3,) Σ over balls in the grid of the fluid force less buoyancy [N].
        imbalance: fluid_on_solid − pressure_drop_force [N].
        relative_imbalance: |imbalance| / |pressure_drop_force| (0 without flow).
        inflow: face name -> volumetric inflow [m³/s].
        source_rate: Σ_cells s V_cell [m³/s] of the porosity source (0 without one).
    """

    step: int
    solve_time: float
    iterations: int
    max_reynolds: float
    pressure_drop_force: np.ndarray
    fluid_on_solid: np.ndarray
    imbalance: np.ndarray
    relative_imbalance: float
    inflow: dict
    source_rate: float = 0.0


@dataclass
class Coupling:
    """A two-way coupled run on ``model`` (see the module notes). Build with ``couple(...)`` or
    directly, then ``run(steps)`` as often as needed.

    ``follow`` (a wall name, or [top] / [top, bottom]) makes the grid follow walls along
    ``follow_axis``: at every solve the grid's upper (and lower) face moves with the named
    wall's displacement since the coupling was made, keeping its cell counts, so a roof servo
    that compacts the specimen drags the fluid cells with it (no empty cells above the roof);
    the porosity is deposited again on the moved grid before the solve.

    Attributes:
        porosity, medium, flow: the latest porosity field, medium and flow solution.
        solves: a ``SolveRecord`` per flow solve.
        timers: wall time [s] by part: "porosity", "solve", "push", "dem", and "fluid" (their sum
            without "dem").
    """

    model: object
    grid: Grid
    boundary: dict
    fluid: Fluid = WATER
    drag: str = "di_felice"
    velocity: str = "superficial"
    closure: str = "drag"
    porosity_every: int | None = None
    solve_every: int = 100
    porosity_method: str = "exact"
    porosity_options: dict = field(default_factory=dict)
    medium_options: dict = field(default_factory=dict)
    flow_options: dict = field(default_factory=dict)
    gravity: object = "model"
    warn: bool = True
    porosity_source: bool = False
    interpolate: bool = False
    follow: object = None
    follow_axis: int = 2

    porosity: PorosityField | None = field(default=None, init=False)
    medium: Medium | None = field(default=None, init=False)
    flow: FlowField | None = field(default=None, init=False)
    solves: list = field(default_factory=list, init=False)
    timers: dict = field(default_factory=lambda: {"porosity": 0.0, "solve": 0.0, "push": 0.0, "dem": 0.0},
                         init=False)

    def __post_init__(self):
        if self.velocity not in VELOCITIES:
            raise ValueError(f"velocity = {self.velocity!r}: must be one of {', '.join(VELOCITIES)}")
        if self.closure not in CLOSURES:
            raise ValueError(f"closure = {self.closure!r}: must be one of {', '.join(CLOSURES)}")
        if self.closure == "drag":
            one_of("drag", self.drag, DRAGS)
        self.solve_every = _count("solve_every", self.solve_every)
        if self.porosity_every is None:
            self.porosity_every = self.solve_every
        self.porosity_every = _count("porosity_every", self.porosity_every)
        if not isinstance(self.grid, Grid):
            raise TypeError(f"grid: expected a seepdem.fluid.Grid, got {type(self.grid).__name__}")
        if not isinstance(self.porosity_source, bool):
            raise ValueError(f"porosity_source = {self.porosity_source!r}: must be True or False")
        if not isinstance(self.interpolate, bool):
            raise ValueError(f"interpolate = {self.interpolate!r}: must be True or False")
        if self.interpolate and self.closure != "drag":
            raise ValueError("interpolate = True: only with closure 'drag' (the momentum closure shares each "
                             "cell's -V grad p among its balls)")
        if self.porosity_source and "source" in self.flow_options:
            raise ValueError("porosity_source = True: cannot be combined with flow_options['source']")
        self._follow = self._follow_walls()
        self._next_porosity = self.model.step
        self._next_solve = self.model.step
        self._previous = None        # (porosity, model time) of the last solve, for porosity_source

    def _follow_walls(self) -> dict:
        """{side: (wall name, its initial position along the axis)} of ``follow``."""
        if self.follow is None:
            return {}
        names = [self.follow] if isinstance(self.follow, str) else list(self.follow)
        if not 1 <= len(names) <= 2 or not all(isinstance(n, str) for n in names):
            raise ValueError(f"follow = {self.follow!r}: give a wall name, or [top] / [top, bottom] wall names")
        if self.follow_axis not in (0, 1, 2):
            raise ValueError(f"follow_axis = {self.follow_axis!r}: must be 0, 1 or 2")
        out = {}
        for side, name in zip(("hi", "lo"), names):
            if name not in self.model.walls:
                raise ValueError(f"follow: no wall named {name!r}; walls: {', '.join(self.model.walls)}")
            out[side] = (name, float(self.model.walls[name].position[self.follow_axis]))
        self._grid0 = (self.grid.lo.copy(), self.grid.hi.copy())
        return out

    def move_grid(self) -> bool:
        """Move the grid with the followed walls (see the class notes); True when it moved."""
        if not getattr(self, "_follow", None):       # (a coupling pickled before follow existed)
            return False
        a = self.follow_axis
        lo, hi = followed_extent(self.model, self._follow, *self._grid0, a)
        if np.array_equal(lo, self.grid.lo) and np.array_equal(hi, self.grid.hi):
            return False
        if hi[a] <= lo[a]:
            raise CouplingError(f"follow: the walls {', '.join(n for n, _ in self._follow.values())} crossed "
                                f"(grid {lo[a]:.6g} .. {hi[a]:.6g} m along axis {a})", self.model.step)
        self.grid = make_grid(lo, hi, shape=self.grid.shape)
        return True

    # ------------------------------------------------------------------ parts
    @property
    def flow_gravity(self) -> np.ndarray | None:
        if isinstance(self.gravity, str) and self.gravity == "model":
            g = np.asarray(self.model.gravity, float)
            return g if np.any(g != 0) else None
        return None if self.gravity is None else np.asarray(self.gravity, float)

    def deposit(self) -> PorosityField:
        """Deposit the porosity now and push it into the engine."""
        t0 = time.perf_counter()
        b = self.model.balls
        # the engine's neighbour list holds every overlapping pair: no k-d tree needed
        options = {"pairs": self.model._engine.neighbor_pairs(), "threads": self.model.threads,
                   **self.porosity_options}
        self.porosity = compute_porosity(self.grid, b.position, b.radius, method=self.porosity_method,
                                         warn=self.warn, **options)
        self.medium = make_medium(self.porosity, **self.medium_options)
        t1 = time.perf_counter()
        self.timers["porosity"] += t1 - t0
        if self.flow is not None and _core.fluid_enabled(self.model._engine):
            _core.set_fluid_porosity(self.model._engine, np.ascontiguousarray(self.medium.porosity.ravel()))
        self.timers["push"] += time.perf_counter() - t1
        return self.porosity

    def solve(self) -> FlowField:
        """Re-solve the flow on the latest porosity and push the fields into the engine."""
        if self.medium is None:
            self.deposit()
        step = self.model.step
        t0 = time.perf_counter()
        options = dict(self.flow_options)
        now = self.model.time
        source = None
        if self.porosity_source and self._previous is not None and now > self._previous[1]:
            source = porosity_rate_source(self.porosity.porosity, self._previous[0], now - self._previous[1])
            options["source"] = source
        if self.flow is not None and "initial_pressure" not in options \
                and self.flow.dynamic_pressure.shape == self.grid.shape:
            options["initial_pressure"] = self.flow.dynamic_pressure   # warm start from the last solve
        try:
            flow = solve_flow(self.grid, self.medium, self.boundary, fluid=self.fluid, gravity=self.flow_gravity,
                              warn=self.warn, **options)
        except Exception as exc:
            self.timers["solve"] += time.perf_counter() - t0
            raise CouplingError(f"flow solve at step {step} failed: {exc}", step) from exc
        t1 = time.perf_counter()
        self.timers["solve"] += t1 - t0
        self.flow = flow
        if self.porosity_source:
            self._previous = (self.porosity.porosity.copy(), now)
        push_fields(self.model, self.grid, flow, self.medium, velocity=self.velocity, closure=self.closure,
                    drag=self.drag, interpolate=self.interpolate)
        self.timers["push"] += time.perf_counter() - t1
        rec = self._record(step, flow)
        if source is not None:
            rec.source_rate = float(np.sum(source) * self.grid.cell_volume)
        self.solves.append(rec)
        return flow

    def _record(self, step, flow):
        # Σ F over the balls in the grid and their volume, summed in C++ (threaded)
        total, vp_sum = _core.fluid_force_sum(self.model._engine)
        g = np.zeros(3) if flow.gravity is None else np.asarray(flow.gravity, float)
        on_solid = np.asarray(total, float) + (vp_sum * self.fluid.density) * g
        expected = -self.grid.cell_volume * flow.grad_p_dynamic.reshape(-1, 3).sum(axis=0)
        imb = on_solid - expected
        norm = float(np.linalg.norm(expected))
        return SolveRecord(step=step, solve_time=flow.solve_time, iterations=flow.iterations,
                           max_reynolds=flow.max_reynolds, pressure_drop_force=expected, fluid_on_solid=on_solid,
                           imbalance=imb, relative_imbalance=float(np.linalg.norm(imb)) / norm if norm > 0 else 0.0,
                           inflow=dict(flow.boundary_inflow))

    # ------------------------------------------------------------------ loop
    def run(self, steps: int) -> "Coupling":
        """Cycle ``steps`` steps, depositing porosity every M steps and re-solving every N."""
        steps = _count("steps", steps, allow_zero=True)
        end = self.model.step + steps
        while self.model.step < end:
            s = self.model.step
            moved = s >= self._next_solve and self.move_grid()
            if s >= self._next_porosity or moved:
                self.deposit()
                self._next_porosity = s + self.porosity_every
            if s >= self._next_solve:
                self.solve()
                self._next_solve = s + self.solve_every
            k = min(self._next_porosity, self._next_solve, end) - s
            t0 = time.perf_counter()
            self.model.cycle(int(k))
            self.timers["dem"] += time.perf_counter() - t0
        return self

    @property
    def fluid_share(self) -> float:
        """Fluid time (porosity + solve + push) as a share of the DEM cycling time."""
        dem = self.timers["dem"]
        return self.fluid_time / dem if dem > 0 else 0.0

    @property
    def fluid_time(self) -> float:
        return self.timers["porosity"] + self.timers["solve"] + self.timers["push"]

    def detach(self) -> None:
        """Switch the fluid force off in the engine."""
        _core.clear_fluid(self.model._engine)


def push_fields(model, grid: Grid, flow: FlowField, medium: Medium, *, velocity: str, closure: str,
                drag: str = "di_felice", interpolate: bool = False) -> None:
    """Put a solved flow into the engine: from now on every force evaluation adds the fluid force
    (``closure`` "drag" with the ``drag`` law, one of ``DRAGS``, on the ``velocity``
    "superficial"/"interstitial" slip, or "momentum"), with buoyancy when the flow was solved with
    gravity.  ``interpolate`` (drag closure): the fluid velocity and the pressure gradient are
    trilinear between the cell centres at each ball's centre (constant beyond the outermost
    centres); the drag law's porosity is the ball's own cell's."""
    one_of("velocity", velocity, VELOCITIES)
    one_of("closure", closure, CLOSURES)
    if closure == "drag":
        one_of("drag", drag, DRAGS)
    e = model._engine
    g = np.zeros(3) if flow.gravity is None else np.asarray(flow.gravity, float)
    rho = flow.fluid.density
    _core.set_fluid_grid(e, grid.lo.tolist(), grid.spacing.tolist(), list(grid.shape), rho, flow.fluid.viscosity,
                         (rho * g).tolist(), _core.CLOSURE_MOMENTUM if closure == "momentum" else _core.CLOSURE_DRAG,
                         velocity == "interstitial", _DRAG_CODES.get(drag, _core.DRAG_DI_FELICE))
    phi = np.broadcast_to(np.asarray(medium.porosity, float), grid.shape)
    _core.set_fluid_interpolation(e, bool(interpolate) and closure == "drag")
    _core.set_fluid_fields(e, np.ascontiguousarray(flow.flux.reshape(-1, 3), dtype=float),
                           np.ascontiguousarray(phi.ravel(), dtype=float),
                           np.ascontiguousarray(flow.grad_p_dynamic.reshape(-1, 3), dtype=float))


def fluid_forces(model) -> np.ndarray:
    """(N, 3) fluid force on every ball from the fields in the engine [N] (zero without them)."""
    return _core.fluid_forces(model._engine)


def couple(model, grid: Grid, boundary: dict, *, steps: int, fluid: Fluid = WATER, drag: str = "di_felice",
           velocity: str = "superficial", closure: str = "drag", porosity_every: int | None = None,
           solve_every: int = 100, **options) -> Coupling:
    """Run ``steps`` two-way coupled steps and return the ``Coupling`` (to continue: ``.run(n)``).

    Args:
        model: the ``Model``.
        grid: the fluid grid (``fluid.make_grid``).
        boundary: face -> ``Pressure`` / ``Velocity`` / ``FlowRate`` / ``Impermeable`` (``solve_flow``).
        steps: DEM steps to run.
        fluid: density and viscosity.
        drag: "di_felice", "gidaspow", "koch_hill" or "beetstra" (closure="drag"; ``fluid.drag``).
        velocity: "superficial" (q) or "interstitial" (q/φ) fed to the drag law.
        closure: "drag" or "momentum" (see ``fluid.forces``).
        porosity_every: M, steps between porosity deposits (default N).
        solve_every: N, steps between flow solves (default 100).
        **options: porosity_method ("exact" | "centre"), porosity_options, medium_options
            (``make_medium``), flow_options (``solve_flow``), gravity ("model": the model's, None
            or a vector, for the flow's hydrostatics and the buoyancy), warn (the fluid package's
            accuracy and regime warnings, default on), porosity_source (the −∂φ/∂t mass source in
            the flow solve, default off).
    """
    c = Coupling(model, grid, boundary, fluid=fluid, drag=drag, velocity=velocity, closure=closure,
                 porosity_every=porosity_every, solve_every=solve_every, **options)
    return c.run(steps)


def _count(name, n, allow_zero=False):
    whole_number(name, n, 0 if allow_zero else 1)
    return int(n)
