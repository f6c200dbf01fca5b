"""The goaf study's error analysis of the coarse-grid fluid (METHOD.md, Study G; issue 5).

Set-up (as the study, no DEM time stepping: the particles are a fixed bed):

* uniform packings of spheres of radius r = 0.025 m (d = 0.05 m) in a box about 20 d × 20 d
  across and 40 d long in the flow direction (z), cut into cubic fluid cells of size R d,
  R = cell size / particle diameter (the counts are rounded: n_xy = round(20 / R) ≥ 1,
  n_z = round(40 / R) ≥ 2, so the box is n R d on every side);
* water (ρ = 1000 kg/m³, μ = 1e-3 Pa·s), inlet pressure 500 Pa on zmin, outlet 0 on zmax, the
  side faces impermeable; steady Darcy flow with Kozeny–Carman permeability from each cell's
  porosity and Sauter-mean diameter (``seepdem.fluid``);
* simulated: the superficial velocity q = outflow / face area, and the mean axial Di Felice drag
  over the particles whose centres are in the box (each from its own cell's porosity and
  superficial velocity, as PFC passes it);
* theory: q_th = K_KC(φ, d) Δp / (μ L) at the model porosity φ, and the Di Felice drag on one
  sphere at φ and the Darcy velocity q_th;
* errors: (simulated − theory) / theory, signed.

Porosity methods compared (``METHODS``): ``"centre"`` (the study's centre method),
``"centre+correction"`` (the same, every cell multiplied by φ_model / mean(φ_cells), φ_model the
real porosity of the packing) and ``"exact"`` (exact sphere–box volumes).

Packings. Equal spheres cannot be packed at random below porosity ≈ 0.36 without overlapping,
and the union volume of randomly overlapping spheres has no closed form once three of them share
a point. So the packings are **jittered simple-cubic lattices**: spacing a, each centre displaced
by an independent uniform offset in [−δ a, δ a]³ (δ = 0.03 by default), the whole lattice shifted
by a uniform random offset and turned by a uniformly random rotation (``scipy.spatial.transform.
Rotation.random``), all from ``numpy.random.default_rng(seed)``. The rotation matters: an
axis-aligned lattice puts a whole number of lattice planes into each cell, so the centre-method
counts jump by a layer from cell to cell (an artefact random packings do not have). The spacing follows
from the porosity of the perfect lattice, 1 − φ = (4/3) π s³ − 3 · π (4 s + 1)(2 s − 1)² / 12 with
s = r / a (the second term, the six lenses with the axial neighbours, only for s > 1/2), solved
for s and then corrected twice by the difference between the target and the porosity measured
on the jittered packing. For φ ≥ 0.1 (s ≤ 0.653 < 1/√2) and δ = 0.03 only axial neighbours
overlap; that no three spheres share a point is checked (no triangle in the overlap graph), so
the union volume is exactly Σ V_sphere − Σ V_lens. The real porosity reported is
1 − (Σ_i |B_i ∩ box| − Σ V_lens) / V_box, with the exact sphere–box volumes and the lenses whose
centres lie in the box (a lens that straddles a box face counts wholly on the side of its
centre). Every lattice sphere that reaches into the box is kept, so the box is a window onto an
unbounded packing: the exact method sees the parts of the outer spheres inside the box, the
centre method only the spheres whose centres are inside.

Regime. With 500 Pa over a 2 m box the Kozeny–Carman Darcy velocity is 0.004–4.7 m/s (particle
Reynolds number 2e2–2e5): far beyond Darcy's range, but the study compares Darcy with Darcy, and
the velocity error does not depend on the pressure drop (the Darcy solve is linear in it); the
drag error does a little, through Di Felice's Re-dependent C_d and χ.

Overlaps in the porosity fields: by default (``overlap="subtract"``) every method removes each
lens volume from the cell holding the lens centre (``compute_porosity(overlap="subtract")``), so
the three methods differ only in where they put the solid; ``overlap="report"`` counts lenses
twice, as a plain centre-method code would. Counted twice, the lenses make a porosity-0.1
packing look solid (every cell at the 0.005 floor, velocity −100 %, drag +129 %, for the exact
method too) and a porosity-0.3 one look like 0.26 (both errors ≈ −41 %): double-counted overlaps
alone produce errors of the size the study reports at low porosity.

Every row also splits the error into the part the *mean* cell porosity explains
(``velocity_error_mean``, ``drag_error_mean``: the theory evaluated at mean(φ_cells) instead of φ)
and the rest, which is the cell-to-cell porosity scatter (``cell_porosity_std``) acting through
the non-linear K(φ) and φ^(−χ) and the series/parallel arrangement of the cells.

Run ``python -m seepdem.validation.error_analysis [OUTDIR]`` for the full table (CSV and
Markdown).
"""

from __future__ import annotations

import csv
import sys
import warnings
from dataclasses import asdict, dataclass, fields
from pathlib import Path

import numpy as np
import scipy.sparse as sp
from scipy.optimize import brentq

from .. import geometry
from ..fluid import (WATER, Fluid, Pressure, compute_porosity, di_felice, kozeny_carman, make_grid,
                     make_medium, pair_overlaps, particle_forces, solve_flow)
from ..fluid.errors import FlowRegimeWarning, FluidAccuracyWarning
from .._validate import one_of

METHODS = ("centre", "centre+correction", "exact")
RATIOS = (1.0, 2.0, 3.0, 5.0, 10.0, 20.0)
POROSITIES = (0.1, 0.2, 0.3, 0.4, 0.5, 0.6)
RADIUS = 0.025
INLET_PRESSURE = 500.0
WIDTH_D = 20.0
LENGTH_D = 40.0

_S_DIAG = 1.0 / np.sqrt(2.0)


# ----------------------------------------------------------------------------------------
# Packings
# ----------------------------------------------------------------------------------------
def lattice_solid_fraction(s: float) -> float:
    """Solid fraction of a simple-cubic lattice of spheres of radius s a, spacing a, s ≤ 1/√2
    (only the six axial neighbours overlap; each lens is shared by two spheres)."""
    f = 4.0 / 3.0 * np.pi * s**3
    if s > 0.5:
        f -= 3.0 * np.pi * (4.0 * s + 1.0) * (2.0 * s - 1.0) ** 2 / 12.0
    return float(f)


def lattice_ratio(porosity: float) -> float:
    """s = r / a of the perfect simple-cubic lattice of the given porosity (0.035 < φ < 1)."""
    lo = lattice_solid_fraction(_S_DIAG)
    if not 1.0 - lo < porosity < 1.0:
        raise ValueError(f"porosity = {porosity!r}: a simple-cubic lattice with only pairwise overlaps "
                         f"covers ({1.0 - lo:.3f}, 1)")
    return brentq(lambda s: lattice_solid_fraction(s) - (1.0 - porosity), 1e-6, _S_DIAG, xtol=1e-14)


@dataclass
class Packing:
    """A fixed bed of equal spheres seen through the box [lo, hi].

    Attributes:
        centers: (N, 3) all centres [m], including the lattice layer outside the box.
        radii: (N,) [m].
        inside: (N,) True where the centre lies in the box.
        lo, hi: box corners [m].
        spacing: lattice spacing a [m].
        jitter: δ (offsets uniform in [−δ a, δ a] per coordinate).
        target_porosity: the porosity asked for.
        porosity: the real porosity of the box from exact volumes (lenses counted once).
        overlap_volume: Σ of the lens volumes with centres in the box [m³].
        seed: the seed of the random generator.
    """

    centers: np.ndarray
    radii: np.ndarray
    inside: np.ndarray
    lo: np.ndarray
    hi: np.ndarray
    spacing: float
    jitter: float
    target_porosity: float
    porosity: float
    overlap_volume: float
    seed: object


def _in_box(x, lo, hi):
    return np.all((x >= lo) & (x < hi), axis=1)


def _jittered_lattice(lo, hi, a, r, jitter, seed):
    """Simple-cubic lattice of spacing a, randomly rotated and shifted, every node jittered,
    restricted to the spheres that reach into the box."""
    from scipy.spatial.transform import Rotation

    rng = np.random.default_rng(seed)
    rot = Rotation.random(random_state=rng).as_matrix()
    shift = rng.uniform(0.0, a, 3)
    mid = 0.5 * (lo + hi)
    reach = 0.5 * float(np.linalg.norm(hi - lo)) + r + 2.0 * a
    k = np.arange(-np.ceil(reach / a), np.ceil(reach / a) + 1) * a
    g = np.stack(np.meshgrid(k, k, k, indexing="ij"), axis=-1).reshape(-1, 3) + shift
    g = g + rng.uniform(-jitter * a, jitter * a, g.shape)
    g = g @ rot.T + mid
    keep = np.all((g > lo - r) & (g < hi + r), axis=1)   # spheres that reach into the box
    c = g[keep]
    return c, np.full(c.shape[0], float(r))


def _real_porosity(c, rad, lo, hi):
    """(porosity, lens volume in the box); raises if three spheres overlap (then Σ V − Σ lens is
    not the union volume)."""
    i, j, lens, lens_c = pair_overlaps(c, rad)
    if i.size:
        n = c.shape[0]
        adj = sp.csr_matrix((np.ones(i.size), (i, j)), shape=(n, n))
        adj = adj + adj.T
        if (adj @ adj).multiply(adj).sum() > 0:
            raise ValueError("three spheres overlap one another: the jitter is too large for this porosity")
    vbox = float(np.prod(hi - lo))
    solid = float(geometry.sphere_box_volume(c, rad, lo, hi).sum())
    lens_in = float(lens[_in_box(lens_c, lo, hi)].sum()) if lens.size else 0.0
    return 1.0 - (solid - lens_in) / vbox, lens_in


def lattice_packing(lo, hi, porosity: float, radius: float = RADIUS, *, jitter: float = 0.03, seed=0,
                    corrections: int = 2) -> Packing:
    """A reproducible jittered simple-cubic packing of spheres of ``radius`` [m] whose real
    porosity in the box [lo, hi] is close to ``porosity`` (see the module notes).

    Args:
        lo, hi: box corners [m].
        porosity: target porosity, 0.04 … 0.95.
        radius: sphere radius [m].
        jitter: δ, the random offset of every centre as a fraction of the spacing.
        seed: anything ``numpy.random.default_rng`` takes.
        corrections: times the spacing is corrected by the measured porosity error.
    """
    lo = np.asarray(lo, float)
    hi = np.asarray(hi, float)
    target = float(porosity)
    aim = target
    for it in range(corrections + 1):
        a = radius / lattice_ratio(aim)
        c, rad = _jittered_lattice(lo, hi, a, radius, jitter, seed)
        phi, lens_in = _real_porosity(c, rad, lo, hi)
        if it < corrections:
            aim = float(np.clip(aim + (target - phi), 1.0 - lattice_solid_fraction(_S_DIAG) + 1e-6, 0.999))
    return Packing(centers=c, radii=rad, inside=_in_box(c, lo, hi), lo=lo, hi=hi, spacing=a, jitter=jitter,
                   target_porosity=target, porosity=phi, overlap_volume=lens_in, seed=seed)


# ----------------------------------------------------------------------------------------
# One case
# ----------------------------------------------------------------------------------------
@dataclass
class ErrorRow:
    """One line of the error table (errors signed, relative to the theory)."""

    ratio: float                 # R = cell size / particle diameter
    target_porosity: float
    porosity: float              # real porosity of the packing (exact volumes)
    method: str
    cells: str                   # nx×ny×nz
    particles: int               # centres in the box
    cell_porosity_mean: float
    cell_porosity_std: float     # cell-to-cell scatter
    velocity: float              # simulated superficial velocity [m/s]
    velocity_theory: float       # Darcy–Kozeny–Carman at the real porosity [m/s]
    velocity_error: float
    velocity_error_mean: float   # part explained by mean(φ_cells) ≠ φ
    drag: float                  # mean axial Di Felice drag, simulated [N]
    drag_theory: float           # Di Felice at φ and q_th [N]
    drag_error: float
    drag_error_mean: float       # part explained by mean(φ_cells) ≠ φ
    drag_spread: float           # std of the particle drags / theory
    correction: float            # porosity correction factor applied (1 if none)
    reynolds: float              # ρ q_th d / μ

    @property
    def velocity_error_scatter(self) -> float:
        """The part of the velocity error not explained by the mean porosity: cell-to-cell scatter."""
        return self.velocity_error - self.velocity_error_mean

    @property
    def drag_error_scatter(self) -> float:
        return self.drag_error - self.drag_error_mean


def box_for_ratio(ratio: float, radius: float = RADIUS, width_d: float = WIDTH_D, length_d: float = LENGTH_D):
    """(shape, lo, hi) of the study box for a ratio R: cubic cells of R d, about width_d × width_d ×
    length_d diameters."""
    d = 2.0 * radius
    nxy = max(1, int(round(width_d / ratio)))
    nz = max(2, int(round(length_d / ratio)))
    shape = (nxy, nxy, nz)
    h = ratio * d
    return shape, np.zeros(3), np.asarray(shape, float) * h


def _theory(phi, d, r, dp, length, fluid):
    q = float(kozeny_carman(phi, d)) * dp / (fluid.viscosity * length)
    f = float(di_felice(r, [[0.0, 0.0, q]], phi, fluid.density, fluid.viscosity)[0, 2])
    return q, f


def error_case(packing: Packing, shape, method: str, *, inlet_pressure: float = INLET_PRESSURE,
               fluid: Fluid = WATER, overlap: str = "subtract") -> ErrorRow:
    """Simulated against theoretical superficial velocity and Di Felice drag for one packing,
    grid and porosity method (one of ``METHODS``)."""
    one_of("method", method, METHODS)
    lo, hi = packing.lo, packing.hi
    grid = make_grid(lo, hi, shape=shape)
    c, rad = packing.centers, packing.radii
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", FluidAccuracyWarning)
        if method == "exact":
            por = compute_porosity(grid, c, rad, method="exact", overlap=overlap, warn=False)
        else:
            corr = packing.porosity if method == "centre+correction" else False
            por = compute_porosity(grid, c, rad, method="centre", overlap=overlap, correction=corr,
                                   warn=False)
    med = make_medium(por)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", FlowRegimeWarning)
        flow = solve_flow(grid, med, {"zmin": Pressure(inlet_pressure), "zmax": Pressure(0.0)}, fluid=fluid,
                          regime="darcy", warn=False)
    area = grid.face_area("zmax")
    q_sim = -flow.boundary_inflow["zmax"] / area
    xin, rin = c[packing.inside], rad[packing.inside]
    forces = particle_forces(grid, flow, med, xin, rin, velocity="superficial", closure="drag",
                             drag="di_felice")
    fz = forces.drag[:, 2]
    r = float(rad[0])
    d = 2.0 * r
    length = float(hi[2] - lo[2])
    q_th, f_th = _theory(packing.porosity, d, r, inlet_pressure, length, fluid)
    phi_mean = float(por.porosity.mean())
    q_mean, f_mean = _theory(phi_mean, d, r, inlet_pressure, length, fluid)
    return ErrorRow(
        ratio=round(float(grid.spacing.min() / d), 9), target_porosity=packing.target_porosity,
        porosity=packing.porosity,
        method=method, cells="×".join(str(s) for s in grid.shape), particles=int(xin.shape[0]),
        cell_porosity_mean=phi_mean, cell_porosity_std=float(por.porosity.std()),
        velocity=q_sim, velocity_theory=q_th, velocity_error=q_sim / q_th - 1.0,
        velocity_error_mean=q_mean / q_th - 1.0,
        drag=float(fz.mean()), drag_theory=f_th, drag_error=float(fz.mean()) / f_th - 1.0,
        drag_error_mean=f_mean / f_th - 1.0, drag_spread=float(fz.std()) / f_th,
        correction=float(por.correction), reynolds=fluid.density * q_th * d / fluid.viscosity)


def error_table(ratios=RATIOS, porosities=POROSITIES, methods=METHODS, *, radius: float = RADIUS,
                inlet_pressure: float = INLET_PRESSURE, fluid: Fluid = WATER, jitter: float = 0.03,
                seed: int = 0, overlap: str = "subtract", width_d: float = WIDTH_D,
                length_d: float = LENGTH_D) -> list[ErrorRow]:
    """The error table: one ``ErrorRow`` per (R, porosity, method). The packing of each (R, φ)
    is generated once, with the seed [seed, round(1000 φ), round(1000 R)], and shared by the
    methods."""
    rows = []
    for ratio in ratios:
        shape, lo, hi = box_for_ratio(ratio, radius, width_d, length_d)
        for phi in porosities:
            pk = lattice_packing(lo, hi, phi, radius, jitter=jitter,
                                 seed=[int(seed), int(round(1000 * phi)), int(round(1000 * ratio))])
            for m in methods:
                rows.append(error_case(pk, shape, m, inlet_pressure=inlet_pressure, fluid=fluid,
                                       overlap=overlap))
    return rows


# ----------------------------------------------------------------------------------------
# Output
# ----------------------------------------------------------------------------------------
def _row_dict(row: ErrorRow) -> dict:
    out = asdict(row)
    out["velocity_error_scatter"] = row.velocity_error_scatter
    out["drag_error_scatter"] = row.drag_error_scatter
    return out


def write_csv(rows, path) -> Path:
    """Write the table as CSV (all columns, errors as fractions)."""
    path = Path(path)
    names = [f.name for f in fields(ErrorRow)] + ["velocity_error_scatter", "drag_error_scatter"]
    with path.open("w", newline="", encoding="utf-8") as fh:
        w = csv.DictWriter(fh, fieldnames=names)
        w.writeheader()
        for row in rows:
            w.writerow(_row_dict(row))
    return path


def _pct(x: float) -> str:
    return f"{100.0 * x:+.1f}"


def to_markdown(rows) -> str:
    """The table in Markdown: errors in %, with the part explained by the mean cell porosity and
    the cell-to-cell porosity scatter."""
    head = ("| R | φ target | φ real | method | cells | φ cells mean ± std | velocity error % | "
            "of which mean φ % | drag error % | of which mean φ % | drag spread % |")
    lines = [head, "|" + "---|" * (head.count("|") - 1)]
    for r in rows:
        lines.append(
            f"| {r.ratio:g} | {r.target_porosity:.2f} | {r.porosity:.4f} | {r.method} | {r.cells} | "
            f"{r.cell_porosity_mean:.4f} ± {r.cell_porosity_std:.4f} | {_pct(r.velocity_error)} | "
            f"{_pct(r.velocity_error_mean)} | {_pct(r.drag_error)} | {_pct(r.drag_error_mean)} | "
            f"{100.0 * r.drag_spread:.1f} |")
    return "\n".join(lines) + "\n"


def write_markdown(rows, path) -> Path:
    path = Path(path)
    path.write_text(to_markdown(rows), encoding="utf-8")
    return path


def plot_errors(rows, out_dir) -> list[Path]:
    """``error_analysis.png``: velocity (top) and drag (bottom) error in % against R, one panel
    per method, one curve per porosity (the study's figures); ``error_vs_porosity.png``: the same
    against porosity, one curve per R."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    from ..io.plots import save_png
    out_dir = Path(out_dir)
    methods = list(dict.fromkeys(r.method for r in rows))
    files = []
    for name, key, other in (("error_analysis.png", "ratio", "target_porosity"),
                             ("error_vs_porosity.png", "target_porosity", "ratio")):
        fig = Figure(figsize=(4.0 * len(methods), 6.4), dpi=110, layout="constrained")
        FigureCanvasAgg(fig)
        axes = fig.subplots(2, len(methods), sharex=True, sharey="row", squeeze=False)
        for j, m in enumerate(methods):
            sel = [r for r in rows if r.method == m]
            for v in sorted({getattr(r, other) for r in sel}):
                line = sorted((getattr(r, key), r) for r in sel if getattr(r, other) == v)
                x = [a for a, _ in line]
                label = f"φ = {v:g}" if other == "target_porosity" else f"R = {v:g}"
                axes[0, j].plot(x, [100 * r.velocity_error for _, r in line], "o-", ms=3, label=label)
                axes[1, j].plot(x, [100 * r.drag_error for _, r in line], "o-", ms=3, label=label)
            axes[0, j].set_title(m)
            for i in range(2):
                ax = axes[i, j]
                ax.grid(True, alpha=0.3)
                ax.axhline(0.0, color="k", lw=0.8)
                for lim in (-5.0, 5.0):
                    ax.axhline(lim, color="k", lw=0.6, ls=":")
                if key == "ratio":
                    ax.set_xscale("log")
            axes[1, j].set_xlabel("R = cell size / particle diameter" if key == "ratio" else "porosity")
        axes[0, 0].set_ylabel("velocity error [%]")
        axes[1, 0].set_ylabel("drag error [%]")
        axes[0, -1].legend(fontsize=7, loc="best")
        fig.suptitle("Coarse-grid fluid against Darcy / Kozeny–Carman / Di Felice theory (dotted: ±5 %)")
        files.append(save_png(fig, out_dir / name))
    return files


def main(argv=None) -> int:
    argv = sys.argv[1:] if argv is None else argv
    out = Path(argv[0]) if argv else Path(".")
    out.mkdir(parents=True, exist_ok=True)
    rows = error_table()
    write_csv(rows, out / "error_analysis.csv")
    write_markdown(rows, out / "error_analysis.md")
    print(to_markdown(rows))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
