"""Steady Darcy and Forchheimer flow on a structured grid (cell-centred finite volumes).

Equations (METHOD.md, "Coarse-grid fluid"), q the superficial (Darcy) velocity:

    Darcy:        q = −(K/μ) ∇P
    Forchheimer:  −∇P = (μ/K) q + ρ β |q| q          (Forchheimer 1901; β from Ergun)
    mass:         ∇·q = s                            (s = 0 by default; see porosity_rate_source)

P = p − ρ g·(x − lo) is the pressure less its hydrostatic part (P = p without gravity), so the
hydrostatics enter once: the solver works with P, reports both P and the total p, and the particle
forces (``forces.py``) take either the total gradient or the dynamic one plus buoyancy — the same
force, never both.

Discretisation. Unknown P per cell. On the face between cells i and j (distance h along the
axis) the half-cell resistances add in series, which is exact in 1-D:

    a_f = (μ/K_i + μ/K_j)/2   (harmonic mean of K),   b_f = (ρβ_i + ρβ_j)/2,
    a_f q_f + b_f |q|_f q_f = (P_i − P_j)/h,

with |q|_f = √(q_f² + t_f²), t_f the tangential velocity interpolated from the two cells (lagged
one iteration). A boundary face with a pressure condition uses its cell's coefficients and the
distance h/2; a velocity or flow-rate face has a fixed flux; an impermeable face none. Darcy is
the case b = 0: the face flux is T_f (P_i − P_j), T_f = A_f 2K_iK_j/(μ h (K_i + K_j)).

Non-linear solve. Newton's method on the cell mass balances (the Jacobian is a weighted graph
Laplacian, symmetric positive definite) with a backtracking line search, or Picard iteration on
the face mobilities 1/(a_f + b_f |q|_f) with under-relaxation of |q|_f. Both converge to the same
discrete solution. A Darcy solve is one Newton step (plus a check of its residual).

Linear solves. A direct sparse LU for small grids; otherwise conjugate gradients preconditioned
by a geometric multigrid V-cycle on the grid's own 2×2×2 cell aggregates. The coarse operators
are re-discretised from the face conductances (a coarse face gets the sum of the fine ones it
covers over the coarsening factor: the Galerkin product of piecewise-constant aggregates is too
stiff by that factor and costs the V-cycle a factor ~2 per level), smoothed by symmetric
Gauss–Seidel from pyamg's compiled relaxation, or by damped Jacobi without pyamg. Set-up is a
few array sums, so re-solving after every porosity update stays cheap; about 12 CG iterations
for 10⁶ cells with a factor-25 spread of K. A solve that misses its tolerance raises
``ConvergenceError``.

Per-cell outputs (``FlowField``): pressure, pressure gradient, Darcy flux, interstitial velocity
q/φ and particle Reynolds number Re = ρ |q| d / μ (d the cell's grain diameter); a
``FlowRegimeWarning`` when Darcy is used where Re > 10 (METHOD.md: Darcy holds for Re ≲ 1–10).
"""

from __future__ import annotations

import functools
import time
import warnings
from dataclasses import dataclass, field

import numpy as np
import scipy.sparse as sp
import scipy.sparse.linalg as spla

from .._validate import finite_array, in_range, positive, one_of
from .errors import ConvergenceError, FlowRegimeWarning
from .grid import FACES, Grid, face_axis
from .permeability import Medium
from .properties import WATER, Fluid

REGIMES = ("darcy", "forchheimer", "auto")
METHODS = ("newton", "picard")
LINEAR_SOLVERS = ("auto", "direct", "amg", "cg")
DARCY_RE_LIMIT = 10.0
DIRECT_MAX_CELLS = 2_000
# Direct solves up to this many cells are dense (LAPACK), beyond it sparse (SuperLU).  A solve of
# 64 cells took 260 us dense, 610 sparse here; of 128, 470 and 840, but OpenBLAS ran that LU on
# two threads, which then spin beside the DEM's own.
DENSE_MAX_CELLS = 64


# ----------------------------------------------------------------------------------------
# Boundary conditions
# ----------------------------------------------------------------------------------------
@dataclass(frozen=True)
class Pressure:
    """Fixed (total) pressure on a face [Pa]: a number or an array of the face's cell layer
    shape (``Grid.face_shape``).

    ``open_fraction`` (optional, same shapes, each in [0, 1]) is the open share of each face
    cell's area: an outlet that is only part of a face (a channel in an otherwise impermeable
    floor; ``Grid.opening_fraction`` gives it for a round opening). The flux through a face cell
    is its open share times the face law's superficial velocity, so the water leaving through a
    small opening crosses it at the speed the half-cell pressure gradient drives."""

    value: object = 0.0
    open_fraction: object = None


@dataclass(frozen=True)
class Velocity:
    """Fixed superficial velocity [m/s] through a face, positive INTO the domain (an inlet);
    negative for an outlet."""

    velocity: float


@dataclass(frozen=True)
class FlowRate:
    """Fixed volumetric flow rate [m³/s] INTO the domain through a face, spread over the face as
    a uniform superficial velocity rate / face area."""

    rate: float


@dataclass(frozen=True)
class Impermeable:
    """No flow through a face (q·n = 0). The default for faces not named."""


# ----------------------------------------------------------------------------------------
# Result
# ----------------------------------------------------------------------------------------
@dataclass
class FlowField:
    """Steady flow on a grid. Cell arrays have shape grid.shape (+ (3,) for vectors).

    Attributes:
        pressure: total pressure p [Pa].
        dynamic_pressure: P = p − ρ g·(x − lo) [Pa] (= p without gravity).
        grad_p: total pressure gradient ∇p [Pa/m].
        grad_p_dynamic: ∇P [Pa/m] = −(μ/K + ρβ|q|) q, the gradient the cell's own law gives for
            its flux (equal to the pressure difference across a homogeneous region).
        flux: superficial (Darcy) velocity q [m/s], the mean of the face fluxes of each cell.
        velocity: interstitial velocity q/φ [m/s].
        reynolds: particle Reynolds number ρ |q| d / μ [-].
        face_velocity: per axis, the superficial velocity through every face along it
            (shape with n+1 along the axis) [m/s], positive towards +axis.
        boundary_inflow: face name -> volumetric flow INTO the domain [m³/s].
        regime: "darcy" or "forchheimer" (what was solved).
        iterations: non-linear iterations.
        linear_iterations: total inner (Krylov) iterations (0 for direct solves).
        residual: final mass imbalance, max over cells, relative to the largest face flow.
        solve_time: wall time of the solve [s].
        gravity: the gravity vector used [m/s²].
        fluid: the fluid.
    """

    pressure: np.ndarray
    dynamic_pressure: np.ndarray
    grad_p: np.ndarray
    grad_p_dynamic: np.ndarray
    flux: np.ndarray
    velocity: np.ndarray
    reynolds: np.ndarray
    face_velocity: list
    boundary_inflow: dict
    regime: str
    iterations: int
    linear_iterations: int
    residual: float
    solve_time: float
    gravity: np.ndarray
    fluid: Fluid = field(default=WATER)

    @property
    def max_reynolds(self) -> float:
        return float(self.reynolds.max()) if self.reynolds.size else 0.0


def porosity_rate_source(porosity_new, porosity_old, dt):
    """Source s [1/s] of ∇·q = s from the porosity change of the cells over ``dt`` [s]:
    s = −(φ_new − φ_old)/dt (fluid is expelled where the solid packs). Known to be unstable with
    the centre method of porosity (METHOD.md), hence off by default in ``solve_flow``."""
    positive("dt", dt)
    return -(np.asarray(porosity_new, float) - np.asarray(porosity_old, float)) / float(dt)


# ----------------------------------------------------------------------------------------
# Linear algebra
# ----------------------------------------------------------------------------------------
@functools.lru_cache(maxsize=64)
def _stencil(shape):
    """The 7-point matrix's entries on a grid of ``shape``, in CSR order (by row, then column):
    the row and column of each, where each value comes from in the vector
    [diagonal (cells), −cond[0], −cond[1], −cond[2]] (the axes with two cells or more), and the
    row offsets (indptr) with every entry kept."""
    n = int(np.prod(shape))
    cells = np.arange(n).reshape(shape)
    rows, cols, src = [np.arange(n)], [np.arange(n)], [np.arange(n)]
    base = n
    for d in range(3):
        if shape[d] < 2:
            continue
        lo = cells[_slab(d, slice(0, -1))].ravel()
        hi = cells[_slab(d, slice(1, None))].ravel()
        k = base + np.arange(lo.size)
        rows += [lo, hi]
        cols += [hi, lo]
        src += [k, k]
        base += lo.size
    rows, cols, src = (np.concatenate(v) for v in (rows, cols, src))
    order = np.lexsort((cols, rows))
    indptr = np.zeros(n + 1, dtype=np.int64)
    np.cumsum(np.bincount(rows, minlength=n), out=indptr[1:])
    return rows[order], cols[order], src[order], indptr


def _laplacian_entries(shape, cond, diag_extra):
    """The 7-point matrix's entries on a grid of ``shape``: (n, rows, cols, values, indptr) in
    the cached ``_stencil`` order, zero values kept."""
    shape = tuple(int(s) for s in shape)
    diag = np.array(diag_extra, dtype=float).reshape(shape)
    vals = [None]
    for d in range(3):
        if shape[d] < 2:
            continue
        c = cond[d]
        diag[_slab(d, slice(0, -1))] += c
        diag[_slab(d, slice(1, None))] += c
        vals.append(-np.broadcast_to(c, diag[_slab(d, slice(0, -1))].shape).ravel())
    vals[0] = diag.ravel()
    rows, cols, src, indptr = _stencil(shape)
    return int(np.prod(shape)), rows, cols, np.concatenate(vals)[src], indptr


def _laplacian_dense(shape, cond, diag_extra):
    """The same matrix as ``_laplacian``, dense (for the small grids of ``DENSE_MAX_CELLS``)."""
    n, rows, cols, data, _ = _laplacian_entries(shape, cond, diag_extra)
    a = np.zeros((n, n))
    a[rows, cols] = data
    return a


def _laplacian(shape, cond, diag_extra):
    """Sparse SPD matrix of the 7-point graph Laplacian with face conductances ``cond[d]``
    (interior faces, shape with n_d − 1 along d) plus ``diag_extra`` (cells) on the diagonal.
    Zero entries are left out.  Built straight in CSR form from a cached stencil (the same
    matrix as ``scipy.sparse.diags`` gives, at a fraction of the cost on small grids)."""
    n, rows, cols, data, indptr = _laplacian_entries(shape, cond, diag_extra)
    keep = data != 0.0
    if not keep.all():
        cols, data = cols[keep], data[keep]
        indptr = np.zeros(n + 1, dtype=np.int64)
        np.cumsum(np.bincount(rows[keep], minlength=n), out=indptr[1:])
    return sp.csr_matrix((data, cols, indptr), shape=(n, n))


def _pair_sum(x, axis):
    """Sum neighbouring pairs along ``axis`` (an odd last entry stays alone)."""
    n = x.shape[axis]
    if n % 2:
        pad = [(0, 0)] * x.ndim
        pad[axis] = (0, 1)
        x = np.pad(x, pad)
    shp = list(x.shape)
    shp[axis : axis + 1] = [x.shape[axis] // 2, 2]
    return x.reshape(shp).sum(axis=axis + 1)


@dataclass
class _Conductances:
    """The SPD flow matrix in structured form: interior face conductances per axis, boundary
    conductances per face (arrays over the face's cell layer) and a gauge pin on cell 0. Kept
    structured so that multigrid can re-discretise it on coarser grids."""

    shape: tuple
    cond: list
    bnd: dict
    pin: float = 0.0

    def diagonal_extra(self):
        diag = np.zeros(self.shape)
        for face, c in self.bnd.items():
            d, side = face_axis(face)
            diag[_slab(d, 0 if side == 0 else -1)] += c
        diag.flat[0] += self.pin
        return diag

    def matrix(self):
        return _laplacian(self.shape, self.cond, self.diagonal_extra())

    def dense(self):
        return _laplacian_dense(self.shape, self.cond, self.diagonal_extra())

    def coarsen(self):
        """Coarse problem on 2×2×2 aggregates (2 along every axis with more than one cell) and the
        piecewise-constant prolongation P.

        Re-discretisation, not Galerkin: a coarse face conductance is the sum of the fine ones it
        covers divided by the coarsening factor along its normal (the Galerkin product PᵀAP would
        be too stiff by that factor, which makes the V-cycle lose a factor 2 per level)."""
        fac = [2 if s > 1 else 1 for s in self.shape]
        nxt = tuple((s + 1) // 2 if f == 2 else s for s, f in zip(self.shape, fac))
        cond = []
        for d in range(3):
            c = self.cond[d]
            if nxt[d] < 2:
                cond.append(np.zeros(0))
                continue
            if fac[d] == 2:
                c = c[_slab(d, slice(1, None, 2))]
            for e in range(3):
                if e != d and fac[e] == 2:
                    c = _pair_sum(c, e)
            cond.append(c / fac[d])
        bnd = {}
        for face, c in self.bnd.items():
            d, _ = face_axis(face)
            others = [e for e in range(3) if e != d]
            for k, e in enumerate(others):
                if fac[e] == 2:
                    c = _pair_sum(c, k)
            bnd[face] = c / fac[d]
        idx = [np.arange(s) // f for s, f in zip(self.shape, fac)]
        i, j, k = np.meshgrid(*idx, indexing="ij")
        col = ((i * nxt[1] + j) * nxt[2] + k).ravel()
        n = col.size
        prolong = sp.csr_matrix((np.ones(n), (np.arange(n), col)), shape=(n, int(np.prod(nxt))))
        return _Conductances(nxt, cond, bnd, self.pin), prolong


class _GridMultigrid:
    """Symmetric V-cycle on the structured grid hierarchy, for use as a CG preconditioner:
    symmetric Gauss–Seidel smoothing (pyamg's compiled kernel) or, without pyamg, two sweeps of
    damped Jacobi; a sparse LU on the coarsest grid."""

    def __init__(self, cond: _Conductances, coarse_size: int = 1000):
        try:
            from pyamg.relaxation.relaxation import gauss_seidel
        except ImportError:  # without pyamg: damped Jacobi
            gauss_seidel = None
        self._gs = gauss_seidel
        self.levels = []
        c = cond
        a = c.matrix()
        while a.shape[0] > coarse_size and any(s > 1 for s in c.shape):
            cc, prolong = c.coarsen()
            self.levels.append((a, prolong, prolong.T.tocsr(), 1.0 / a.diagonal()))
            c = cc
            a = c.matrix()
        self.coarse = spla.splu(a.tocsc())

    def _smooth(self, a, x, b, dinv, backward):
        if self._gs is not None:
            self._gs(a, x, b, iterations=1, sweep="symmetric")
            return x
        for _ in range(2):
            x += 0.8 * dinv * (b - a @ x)
        return x

    def _cycle(self, lvl, b):
        if lvl == len(self.levels):
            return self.coarse.solve(b)
        a, prolong, restrict, dinv = self.levels[lvl]
        x = np.zeros_like(b)
        x = self._smooth(a, x, b, dinv, False)
        x += prolong @ self._cycle(lvl + 1, restrict @ (b - a @ x))
        return self._smooth(a, x, b, dinv, True)

    def operator(self):
        n = self.levels[0][0].shape[0] if self.levels else self.coarse.shape[0]
        return spla.LinearOperator((n, n), matvec=lambda b: self._cycle(0, np.ascontiguousarray(b, float)))


def _solve_linear(cond: _Conductances, b, kind, rtol, maxiter=500):
    """Solve the SPD flow system. Returns (x, Krylov iterations)."""
    n = int(np.prod(cond.shape))
    bnorm = float(np.linalg.norm(b))
    if bnorm == 0.0:
        return np.zeros(n), 0
    if kind == "auto":
        kind = "direct" if n <= DIRECT_MAX_CELLS else "amg"
    if kind == "direct":
        if n <= DENSE_MAX_CELLS:
            # a small grid: LAPACK's dense LU (a sparse solve's set-up costs several times as much)
            what, a = "dense", cond.dense()
            try:
                x = np.linalg.solve(a, b)
            except np.linalg.LinAlgError:   # exactly singular
                x = np.full(n, np.nan)
        else:
            what, a = "sparse", cond.matrix()
            x = spla.spsolve(a.tocsc(), b)
        res = float(np.linalg.norm(b - a @ x)) / bnorm
        if not np.all(np.isfinite(x)) or res > max(rtol, 1e-8) * 10:
            raise ConvergenceError(f"direct {what} solve of the flow system failed", iterations=1,
                                   residual=res, tolerance=rtol)
        return x, 0
    a = cond.matrix()
    if kind == "amg":
        m = _GridMultigrid(cond).operator()
    else:
        m = sp.diags(1.0 / a.diagonal())
    count = [0]

    def cb(_):
        count[0] += 1

    x, info = spla.cg(a, b, rtol=rtol, atol=0.0, maxiter=maxiter, M=m, callback=cb)
    res = float(np.linalg.norm(b - a @ x)) / bnorm
    if info != 0 or not np.all(np.isfinite(x)) or res > 10 * rtol:
        raise ConvergenceError(f"conjugate gradients ({kind}) did not converge on the flow system",
                               iterations=count[0], residual=res, tolerance=rtol)
    return x, count[0]


# ----------------------------------------------------------------------------------------
# The discrete problem
# ----------------------------------------------------------------------------------------
def _slab(d, sl):
    s = [slice(None)] * 3
    s[d] = sl
    return tuple(s)


def _face_law(g, a, b, t, starts=(0,)):
    """Superficial face velocity q solving a q + b √(q² + t²) q = g, and dq/dg.

    For t = 0 the root is q = 2g / (a + √(a² + 4 b |g|)); otherwise Newton's method from that
    value (above the root of the convex increasing function, so it converges monotonically).
    The faces may come in sets (set k from flat index ``starts[k]``): each set iterates until
    all its faces have converged, as when solved alone (the same numbers), in one loop."""
    shape = np.shape(g)
    if len(shape) != 1 or any(np.shape(v) != shape for v in (a, b, t)):
        shape = np.broadcast_shapes(shape, np.shape(a), np.shape(b), np.shape(t))
        g, a, b, t = (np.broadcast_to(v, shape).ravel() for v in (g, a, b, t))
    s = np.abs(g)
    x = 2.0 * s / (a + np.sqrt(a * a + 4.0 * b * s))
    t2 = t * t

    def slope(x2, rt):
        # d(a q + b √(q² + t²) q)/dq; x² / rt is 0 where rt is 0, and where rt < 1e-300 (x <= rt:
        # x² underflows there)
        return a + b * (rt + x2 / np.maximum(rt, 1e-300))

    starts = np.asarray(starts)
    active = np.logical_or.reduceat(t > 0, starts) & np.logical_or.reduceat(b > 0, starts)
    if active.any():
        sizes = np.diff(np.append(starts, s.size))
        for _ in range(60):
            x2 = x * x
            rt = np.sqrt(x2 + t2)
            dx = (a * x + b * x * rt - s) / slope(x2, rt)
            xn = np.maximum(x - dx, 0.0)
            x = np.where(np.repeat(active, sizes), xn, x) if not active.all() else xn
            active &= ~np.logical_and.reduceat(np.abs(dx) <= 4e-15 * np.maximum(xn, 1e-300), starts)
            if not active.any():
                break
    x2 = x * x
    return (np.sign(g) * x).reshape(shape), (1.0 / slope(x2, np.sqrt(x2 + t2))).reshape(shape)


class _Problem:
    def __init__(self, grid: Grid, medium: Medium, boundary: dict, fluid: Fluid, gravity, source):
        self.grid = grid
        self.shape = grid.shape
        self.h = grid.spacing
        self.area = grid.face_areas
        self.vcell = grid.cell_volume
        mu, rho = fluid.viscosity, fluid.density
        k = np.broadcast_to(np.asarray(medium.permeability, float), self.shape)
        if np.any(~np.isfinite(k)) or np.any(k <= 0):
            raise ValueError("medium.permeability: every cell needs a finite K > 0")
        self.a_cell = mu / k
        self.b_cell = rho * np.broadcast_to(np.asarray(medium.beta, float), self.shape)
        self.gravity = np.zeros(3) if gravity is None else np.asarray(gravity, float)
        self.rho = rho
        self.source = None if source is None else np.broadcast_to(
            finite_array("source", source), self.shape).astype(float)
        self.bcs = {}
        for face in FACES:
            bc = boundary.get(face, Impermeable())
            if not isinstance(bc, (Pressure, Velocity, FlowRate, Impermeable)):
                raise TypeError(f"boundary[{face!r}]: expected Pressure, Velocity, FlowRate or Impermeable, "
                                f"got {bc!r}")
            self.bcs[face] = bc
        unknown = set(boundary) - set(FACES)
        if unknown:
            raise ValueError(f"boundary: unknown face(s) {sorted(unknown)}; faces are {', '.join(FACES)}")
        self.has_pressure = any(isinstance(b, Pressure) for b in self.bcs.values())
        # boundary data: dynamic pressure on pressure faces, inflow velocity on flux faces
        self.p_face = {}
        self.p_open = {}   # open share of each face cell of a partly open pressure face
        self.q_in = {}
        for face, bc in self.bcs.items():
            fshape = grid.face_shape(face)
            if isinstance(bc, Pressure):
                val = finite_array(f"boundary[{face!r}].value", bc.value)
                val = np.broadcast_to(val, fshape).astype(float)
                xf = self._face_centres(face)
                self.p_face[face] = val - rho * (xf - grid.lo) @ self.gravity
                if bc.open_fraction is not None:
                    name = f"boundary[{face!r}].open_fraction"
                    w = finite_array(name, bc.open_fraction)
                    try:
                        w = np.broadcast_to(w, fshape).astype(float)
                    except ValueError:
                        raise ValueError(f"{name}: shape {w.shape} does not fit the face's cell layer "
                                         f"{fshape}") from None
                    if np.any(w < 0.0) or np.any(w > 1.0):
                        raise ValueError(f"{name}: every value must lie in [0, 1] (got {w.min():.6g} .. "
                                         f"{w.max():.6g})")
                    if not np.any(w > 0.0):
                        raise ValueError(f"{name}: no face cell is open (all zero); make the face "
                                         "Impermeable instead")
                    self.p_open[face] = w
            elif isinstance(bc, Velocity):
                self.q_in[face] = float(finite_array(f"boundary[{face!r}].velocity", bc.velocity))
            elif isinstance(bc, FlowRate):
                rate = float(finite_array(f"boundary[{face!r}].rate", bc.rate))
                self.q_in[face] = rate / grid.face_area(face)
        if not self.has_pressure:
            net = sum(self.q_in[f] * grid.face_area(f) for f in self.q_in)
            if self.source is not None:
                net -= float(self.source.sum()) * self.vcell
            scale = sum(abs(self.q_in[f]) * grid.face_area(f) for f in self.q_in) + (
                0.0 if self.source is None else float(np.abs(self.source).sum()) * self.vcell)
            if abs(net) > 1e-9 * max(scale, 1e-300):
                raise ValueError(f"no pressure boundary and a net inflow of {net:.6e} m³/s: an "
                                 "incompressible steady flow needs inflow = outflow (or a Pressure face)")
            self.pin = float(self.a_cell.mean()) ** -1 * float(self.area.mean() / self.h.mean())
        else:
            self.pin = 0.0
        # interior face coefficients (half-cell resistances in series)
        self.a_int, self.b_int = [], []
        for d in range(3):
            lo, hi = _slab(d, slice(0, -1)), _slab(d, slice(1, None))
            self.a_int.append(0.5 * (self.a_cell[lo] + self.a_cell[hi]))
            self.b_int.append(0.5 * (self.b_cell[lo] + self.b_cell[hi]))

    def _face_centres(self, face):
        d, side = face_axis(face)
        c = self.grid.centers()
        sl = _slab(d, 0 if side == 0 else -1)
        x = c[sl].copy()
        x[..., d] = self.grid.lo[d] if side == 0 else self.grid.hi[d]
        return x

    # --- face velocities for given cell pressures ---------------------------------------
    def faces(self, p, tang, forch):
        """Face velocities per axis (full arrays, n+1 along the axis), and the derivatives
        dq/dG on interior faces and on pressure boundary faces.  With Forchheimer's law, the
        faces of every axis and boundary are solved in one call of the face law (on a small grid
        the cost is per call, not per face)."""
        F, dint, dbnd = [], [], {}
        law = []   # (G, a, b, tangential speed, where the result goes) of each set of faces
        for d in range(3):
            n = self.shape[d]
            full_shape = list(self.shape)
            full_shape[d] = n + 1
            f = np.zeros(full_shape)
            h = self.h[d]
            dint.append(None)
            if n > 1:
                g = (p[_slab(d, slice(0, -1))] - p[_slab(d, slice(1, None))]) / h
                if forch:
                    law.append((g, self.a_int[d], self.b_int[d], tang[d][_slab(d, slice(1, -1))], (d, f, None, None)))
                else:
                    f[_slab(d, slice(1, -1))] = g / self.a_int[d]
                    dint[d] = np.broadcast_to(1.0 / self.a_int[d], g.shape)
            for side, face in ((0, FACES[2 * d]), (1, FACES[2 * d + 1])):
                cell = _slab(d, 0 if side == 0 else -1)
                fidx = _slab(d, 0 if side == 0 else n)
                bc = self.bcs[face]
                if isinstance(bc, Pressure):
                    pc = p[cell]
                    dp = self.p_face[face] - pc if side == 0 else pc - self.p_face[face]
                    g = dp / (0.5 * h)
                    if forch:
                        law.append((g, self.a_cell[cell], self.b_cell[cell], tang[d][fidx], (d, f, face, fidx)))
                        continue
                    q, dq = g / self.a_cell[cell], 1.0 / self.a_cell[cell]
                    if face in self.p_open:
                        q, dq = self.p_open[face] * q, self.p_open[face] * dq
                    f[fidx] = q
                    dbnd[face] = np.broadcast_to(dq, g.shape)
                elif face in self.q_in:
                    f[fidx] = self.q_in[face] if side == 0 else -self.q_in[face]
            F.append(f)
        if law:
            shapes = [np.shape(item[0]) for item in law]
            cat = [np.concatenate([(v if np.shape(v) == sh else np.broadcast_to(v, sh)).ravel()
                                   for v, sh in zip((item[k] for item in law), shapes)])
                   for k in range(4)]
            q_all, dq_all = _face_law(*cat, starts=np.cumsum([0] + [item[0].size for item in law[:-1]]))
            at = 0
            for (g, _, _, _, (d, f, face, fidx)), sh in zip(law, shapes):
                size = g.size
                q, dq = q_all[at:at + size].reshape(sh), dq_all[at:at + size].reshape(sh)
                at += size
                if face is None:
                    f[_slab(d, slice(1, -1))] = q
                    dint[d] = dq
                    continue
                if face in self.p_open:
                    q, dq = self.p_open[face] * q, self.p_open[face] * dq
                f[fidx] = q
                dbnd[face] = dq
        return F, dint, dbnd

    def residual(self, p, F):
        """Cell mass imbalance: outflow − V s [m³/s] (+ the gauge pin without pressure faces)."""
        r = np.zeros(self.shape)
        for d in range(3):
            r += self.area[d] * np.diff(F[d], axis=d)
        if self.source is not None:
            r -= self.vcell * self.source
        if self.pin:
            r.flat[0] += self.pin * p.flat[0]
        return r

    def flow_scale(self, F, p):
        """The largest face flow [m³/s], floored by the round-off level of the flux arithmetic
        (largest Darcy conductance × largest pressure × 1e-13) so that a still fluid converges."""
        flow = max(float(np.abs(F[d]).max()) * self.area[d] for d in range(3))
        pmax = max([float(np.abs(p).max())] + [float(np.abs(v).max()) for v in self.p_face.values()])
        cmax = float(np.max(self.area / self.h)) / float(self.a_cell.min())
        return max(flow, 1e-13 * cmax * pmax, 1e-300)

    def jacobian(self, dint, dbnd):
        cond = [np.zeros(0) if dint[d] is None else self.area[d] * dint[d] / self.h[d] for d in range(3)]
        bnd = {}
        for face, dq in dbnd.items():
            d, _ = face_axis(face)
            bnd[face] = self.area[d] * dq / (0.5 * self.h[d])
        return _Conductances(self.shape, cond, bnd, self.pin)

    def cell_flux(self, F):
        return np.stack([0.5 * (F[d][_slab(d, slice(0, -1))] + F[d][_slab(d, slice(1, None))])
                         for d in range(3)], axis=-1)

    def tangential(self, F):
        """Per axis, the tangential speed on every face (full face arrays), from the cell fluxes."""
        qc = self.cell_flux(F)
        out = []
        for d in range(3):
            others = [e for e in range(3) if e != d]
            tc2 = np.sum(qc[..., others] ** 2, axis=-1)
            n = self.shape[d]
            full_shape = list(self.shape)
            full_shape[d] = n + 1
            t = np.zeros(full_shape)
            tc = np.sqrt(tc2)
            t[_slab(d, 0)] = tc[_slab(d, 0)]
            t[_slab(d, n)] = tc[_slab(d, -1)]
            if n > 1:
                qm = 0.5 * (qc[_slab(d, slice(0, -1))] + qc[_slab(d, slice(1, None))])
                t[_slab(d, slice(1, -1))] = np.sqrt(np.sum(qm[..., others] ** 2, axis=-1))
            out.append(t)
        return out


def solve_flow(grid: Grid, medium: Medium, boundary: dict, *, fluid: Fluid = WATER, gravity=None,
               source=None, regime: str = "darcy", method: str = "newton", re_threshold: float = 1.0,
               rtol: float = 1e-8, max_iter: int = 50, linear_solver: str = "auto",
               linear_rtol: float | None = None, relaxation: float = 0.5, initial_pressure=None,
               warn: bool = True) -> FlowField:
    """Steady Darcy or Forchheimer flow through ``medium`` on ``grid``.

    Args:
        grid: the fluid grid.
        medium: per-cell porosity, diameter, K [m²] and β [1/m] (``permeability.make_medium``).
        boundary: face name ("xmin" ... "zmax") -> Pressure [Pa] | Velocity [m/s, into the
            domain] | FlowRate [m³/s, into the domain] | Impermeable (the default).
        fluid: density [kg/m³] and viscosity [Pa·s].
        gravity: (3,) [m/s²] or None. With gravity, Pressure values are total pressures and the
            hydrostatic part ρ g·(x − lo) is carried separately (see the module notes).
        source: per-cell s [1/s] of ∇·q = s, or None (see ``porosity_rate_source``).
        regime: "darcy", "forchheimer" or "auto" (Darcy first, Forchheimer where the largest cell
            Reynolds number exceeds ``re_threshold``).
        method: "newton" or "picard" for the Forchheimer iteration.
        rtol: tolerance on the cell mass imbalance relative to the largest face flow.
        max_iter: non-linear iteration limit; ``ConvergenceError`` beyond it.
        linear_solver: "auto" ("direct" up to 2,000 cells, "amg" beyond), "direct" (a dense LAPACK
            LU up to 64 cells, a sparse SuperLU one beyond), "amg" (multigrid-preconditioned CG) or
            "cg" (Jacobi-preconditioned CG, slow; for checks).
        linear_rtol: relative tolerance of each linear solve (default min(1e-9, rtol/10)).
        relaxation: Picard under-relaxation of the face speeds, in (0, 1].
        initial_pressure: optional starting (dynamic) pressure per cell [Pa] (e.g. the previous
            solve's ``dynamic_pressure``); with regime "auto" the Forchheimer iteration starts
            from it too, not from the Darcy solution.
        warn: issue ``FlowRegimeWarning`` when Darcy is used where Re > 10.

    Returns:
        FlowField.
    """
    t0 = time.perf_counter()
    one_of("regime", regime, REGIMES)
    one_of("method", method, METHODS)
    one_of("linear_solver", linear_solver, LINEAR_SOLVERS)
    positive("rtol", rtol)
    relaxation = in_range("relaxation", relaxation, 0.0, 1.0, lo_open=True)
    if gravity is not None:
        gravity = finite_array("gravity", gravity).reshape(-1)
        if gravity.shape != (3,):
            raise ValueError(f"gravity: expected 3 numbers, got shape {gravity.shape}")
    lin_rtol = min(1e-9, rtol / 10.0) if linear_rtol is None else positive("linear_rtol", linear_rtol)
    prob = _Problem(grid, medium, boundary, fluid, gravity, source)
    p0 = None if initial_pressure is None else np.array(
        np.broadcast_to(finite_array("initial_pressure", initial_pressure), grid.shape), dtype=float)
    p = np.zeros(grid.shape) if p0 is None else p0.copy()

    stats = {"iterations": 0, "linear": 0}
    forch = regime == "forchheimer"
    p, F, res = _iterate(prob, p, forch and method == "newton", forch and method == "picard", rtol, lin_rtol,
                         max_iter, linear_solver, relaxation, stats, warm=p0 is not None)
    solved = "forchheimer" if forch else "darcy"
    if regime == "auto":
        re = _reynolds(prob, F, medium, fluid)
        if float(re.max()) > re_threshold:
            # from the given start (a previous Forchheimer solution is closer than the Darcy one)
            start = p if p0 is None else p0
            p, F, res = _iterate(prob, start, method == "newton", method == "picard", rtol, lin_rtol, max_iter,
                                 linear_solver, relaxation, stats, warm=p0 is not None)
            solved = "forchheimer"
    out = _outputs(prob, p, F, medium, fluid, solved, stats, res, time.perf_counter() - t0)
    if warn and solved == "darcy" and out.max_reynolds > DARCY_RE_LIMIT:
        n_bad = int(np.count_nonzero(out.reynolds > DARCY_RE_LIMIT))
        warnings.warn(f"Darcy flow with particle Reynolds number up to {out.max_reynolds:.3g} "
                      f"(> {DARCY_RE_LIMIT:g} in {n_bad} of {grid.n_cells} cells): Darcy's law does not "
                      "hold there; use regime='forchheimer' or 'auto'", FlowRegimeWarning, stacklevel=2)
    return out


def _iterate(prob, p, newton, picard, rtol, lin_rtol, max_iter, linear_solver, relaxation, stats, warm=False):
    forch = newton or picard
    zero_t = [np.zeros(1)] * 3
    tang = zero_t
    if forch and warm:
        # a start near the Forchheimer solution: its first tangential speeds from that law too
        # (the Darcy law at that pressure would overstate them)
        zeros = []
        for d in range(3):
            full = list(prob.shape)
            full[d] += 1
            zeros.append(np.zeros(full))
        F, dint, dbnd = prob.faces(p, zeros, True)
    else:
        F, dint, dbnd = prob.faces(p, tang, False)
    if forch:
        tang = prob.tangential(F)
    speed = None
    picard_F = None
    for it in range(max_iter + 1):
        F, dint, dbnd = prob.faces(p, tang, forch)
        r = prob.residual(p, F)
        res = float(np.abs(r).max()) / prob.flow_scale(F, p)
        if res <= rtol:
            return p, F, res
        if it == max_iter:
            break
        stats["iterations"] += 1
        accepted = None   # the faces of the accepted line-search trial (Newton)
        if picard:
            # frozen mobilities 1/(a + b|q|) on every face, |q| under-relaxed
            Fp = F if picard_F is None else picard_F
            new_speed = [np.sqrt(Fp[d] ** 2 + tang[d] ** 2) for d in range(3)]
            for face, w in prob.p_open.items():
                # the speed through the open share of a partly open face
                d, side = face_axis(face)
                fidx = _slab(d, 0 if side == 0 else prob.shape[d])
                qo = np.divide(Fp[d][fidx], w, out=np.zeros_like(w), where=w > 0.0)
                new_speed[d][fidx] = np.sqrt(qo ** 2 + tang[d][fidx] ** 2)
            speed = new_speed if speed is None else [relaxation * s1 + (1 - relaxation) * s0
                                                     for s0, s1 in zip(speed, new_speed)]
            dint_p = []
            for d in range(3):
                if dint[d] is None:
                    dint_p.append(None)
                    continue
                s = speed[d][_slab(d, slice(1, -1))]
                dint_p.append(1.0 / (prob.a_int[d] + prob.b_int[d] * s))
            dbnd_p = {}
            for face in dbnd:
                d, side = face_axis(face)
                n = prob.shape[d]
                cell = _slab(d, 0 if side == 0 else -1)
                s = speed[d][_slab(d, 0 if side == 0 else n)]
                dbnd_p[face] = prob.p_open.get(face, 1.0) / (prob.a_cell[cell] + prob.b_cell[cell] * s)
            jac = prob.jacobian(dint_p, dbnd_p)
            # residual of the frozen (linear) problem at p, then one exact solve of it
            Fl = _linear_faces(prob, p, dint_p, dbnd_p)
            rl = prob.residual(p, Fl)
            dp, nlin = _solve_linear(jac, -rl.ravel(), linear_solver, lin_rtol)
            stats["linear"] += nlin
            p = p + dp.reshape(prob.shape)
            picard_F = _linear_faces(prob, p, dint_p, dbnd_p)
        else:
            jac = prob.jacobian(dint, dbnd)
            dp, nlin = _solve_linear(jac, -r.ravel(), linear_solver, lin_rtol)
            stats["linear"] += nlin
            dp = dp.reshape(prob.shape)
            if not forch:
                p = p + dp
            else:
                norm0 = float(np.linalg.norm(r))
                alpha = 1.0
                for _ in range(12):
                    trial = p + alpha * dp
                    Ft, _, _ = prob.faces(trial, tang, True)
                    if float(np.linalg.norm(prob.residual(trial, Ft))) <= (1.0 - 1e-4 * alpha) * norm0:
                        accepted = Ft
                        break
                    alpha *= 0.5
                p = p + alpha * dp
        if forch:
            # the accepted trial's faces are those at the new p (the same sum, the same tangential
            # speeds): no second evaluation of the face law
            Fn = accepted if accepted is not None else prob.faces(p, tang, True)[0]
            tang = prob.tangential(Fn)
    raise ConvergenceError(f"{'Forchheimer' if forch else 'Darcy'} flow solve did not converge",
                           iterations=max_iter, residual=res, tolerance=rtol)


def _linear_faces(prob, p, dint, dbnd):
    """Face velocities of the linear law q = λ G with the given face mobilities."""
    F = []
    for d in range(3):
        n = prob.shape[d]
        full_shape = list(prob.shape)
        full_shape[d] = n + 1
        f = np.zeros(full_shape)
        h = prob.h[d]
        if n > 1:
            g = (p[_slab(d, slice(0, -1))] - p[_slab(d, slice(1, None))]) / h
            f[_slab(d, slice(1, -1))] = dint[d] * g
        for side, face in ((0, FACES[2 * d]), (1, FACES[2 * d + 1])):
            cell = _slab(d, 0 if side == 0 else -1)
            fidx = _slab(d, 0 if side == 0 else n)
            if face in dbnd:
                pc = p[cell]
                dp = prob.p_face[face] - pc if side == 0 else pc - prob.p_face[face]
                g = dp / (0.5 * h)
                f[fidx] = dbnd[face] * g
            elif face in prob.q_in:
                f[fidx] = prob.q_in[face] if side == 0 else -prob.q_in[face]
        F.append(f)
    return F


def _reynolds(prob, F, medium, fluid):
    q = np.linalg.norm(prob.cell_flux(F), axis=-1)
    d = np.broadcast_to(np.asarray(medium.diameter, float), prob.shape)
    return fluid.density * q * d / fluid.viscosity


def _outputs(prob, p, F, medium, fluid, regime, stats, res, elapsed):
    grid = prob.grid
    qc = prob.cell_flux(F)
    qmag = np.linalg.norm(qc, axis=-1)
    b = prob.b_cell if regime == "forchheimer" else 0.0
    grad_dyn = -((prob.a_cell + b * qmag)[..., None]) * qc
    g = prob.gravity
    hyd = prob.rho * (grid.centers() - grid.lo) @ g
    phi = np.broadcast_to(np.asarray(medium.porosity, float), prob.shape)
    inflow = {}
    for face in FACES:
        d, side = face_axis(face)
        n = prob.shape[d]
        f = F[d][_slab(d, 0 if side == 0 else n)]
        inflow[face] = float(f.sum() * prob.area[d]) * (1.0 if side == 0 else -1.0)
    return FlowField(
        pressure=p + hyd,
        dynamic_pressure=p.copy(),
        grad_p=grad_dyn + prob.rho * g,
        grad_p_dynamic=grad_dyn,
        flux=qc,
        velocity=qc / np.maximum(phi, 1e-300)[..., None],
        reynolds=_reynolds(prob, F, medium, fluid),
        face_velocity=F,
        boundary_inflow=inflow,
        regime=regime,
        iterations=stats["iterations"],
        linear_iterations=stats["linear"],
        residual=res,
        solve_time=elapsed,
        gravity=g.copy(),
        fluid=fluid,
    )
