"""Permeability K and Forchheimer coefficient β of the cells, and the porous ``Medium``.

* Kozeny–Carman (METHOD.md): K(φ) = φ³ d² / (180 (1 − φ)²), with φ capped at 0.7 (K(φ > 0.7) =
  K(0.7)) and d the cell's Sauter-mean diameter. Carman, Trans. Inst. Chem. Eng. 15 (1937) 150.
* Ergun (METHOD.md): K = φ³ d² / (150 (1 − φ)²), β = 1.75 (1 − φ) / (φ³ d), the two
  coefficients of −∇p = (μ/K) q + ρ β |q| q. Ergun, Chem. Eng. Prog. 48 (1952) 89.
* A user constant K.

The porosity is floored (0.005 by default, the goaf study's floor) before any law is applied,
so a cell packed solid keeps a small positive K and the flow problem stays well posed. β is
always Ergun's (it is what the Forchheimer solve uses), whatever law gives K.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .._validate import finite_array, in_range, positive, one_of

MODELS = ("kozeny-carman", "ergun", "constant")


def _clip_porosity(porosity, cap, floor):
    phi = np.asarray(porosity, dtype=float)
    if cap is not None:
        phi = np.minimum(phi, cap)
    return np.clip(phi, floor, 1.0 - 1e-12)


def kozeny_carman(porosity, diameter, *, cap: float | None = 0.7, floor: float = 0.005,
                  constant: float = 180.0):
    """Kozeny–Carman permeability K [m²] = φ³ d² / (C (1 − φ)²), C = 180.

    Args:
        porosity: φ [-] (array).
        diameter: grain (Sauter-mean) diameter d [m], broadcast with ``porosity``.
        cap: φ above ``cap`` is taken as ``cap`` (METHOD.md: 0.7); None for no cap.
        floor: φ below ``floor`` is taken as ``floor``.
        constant: C (180 Carman; 150 gives Ergun's viscous term).
    """
    phi = _clip_porosity(porosity, cap, floor)
    d = np.asarray(diameter, dtype=float)
    return phi**3 * d * d / (constant * (1.0 - phi) ** 2)


def ergun(porosity, diameter, *, cap: float | None = 0.7, floor: float = 0.005):
    """Ergun's coefficients (K [m²], β [1/m]) for −∇p = (μ/K) q + ρ β |q| q:

        K = φ³ d² / (150 (1 − φ)²),   β = 1.75 (1 − φ) / (φ³ d).

    ``cap`` and ``floor`` limit φ as in ``kozeny_carman``.
    """
    phi = _clip_porosity(porosity, cap, floor)
    d = np.asarray(diameter, dtype=float)
    k = phi**3 * d * d / (150.0 * (1.0 - phi) ** 2)
    beta = 1.75 * (1.0 - phi) / (phi**3 * d)
    return k, beta


@dataclass
class Medium:
    """The porous medium seen by the flow solver: per-cell arrays of shape grid.shape.

    Attributes:
        porosity: φ [-].
        diameter: grain diameter used for Reynolds numbers and β [m].
        permeability: K [m²].
        beta: Forchheimer coefficient β [1/m].
        model: the law that gave K.
    """

    porosity: np.ndarray
    diameter: np.ndarray
    permeability: np.ndarray
    beta: np.ndarray
    model: str = "kozeny-carman"


def make_medium(porosity, diameter=None, *, model: str = "kozeny-carman", permeability=None,
                cap: float | None = 0.7, floor: float = 0.005, beta=None) -> Medium:
    """Build a ``Medium`` from porosity and diameter arrays (or a ``PorosityField``'s).

    Args:
        porosity: (nx, ny, nz) φ [-] or a ``PorosityField`` (then ``diameter`` may be None and its
            Sauter-mean diameter is used).
        diameter: (nx, ny, nz) or scalar grain diameter [m].
        model: "kozeny-carman", "ergun" or "constant" (then ``permeability`` [m²] is required).
        permeability: the user constant K [m²] (scalar or per cell) for model="constant".
        cap, floor: porosity limits (see ``kozeny_carman``).
        beta: override of the Forchheimer coefficient [1/m] (default: Ergun's).
    """
    if hasattr(porosity, "sauter_diameter"):
        if diameter is None:
            diameter = porosity.sauter_diameter
        porosity = porosity.porosity
    phi = finite_array("porosity", porosity)
    if np.any((phi < 0) | (phi > 1)):
        raise ValueError("porosity: every value must lie in [0, 1]")
    if diameter is None:
        raise ValueError("diameter: required unless a PorosityField is given")
    d = np.broadcast_to(finite_array("diameter", diameter), phi.shape).astype(float)
    if np.any(d <= 0):
        raise ValueError("diameter: every value must be > 0")
    floor = in_range("floor", floor, 0.0, 1.0, lo_open=True, hi_open=True)
    if cap is not None:
        cap = in_range("cap", cap, floor, 1.0, hi_open=True)
    one_of("model", model, MODELS)
    k_ergun, beta_ergun = ergun(phi, d, cap=cap, floor=floor)
    if model == "kozeny-carman":
        k = kozeny_carman(phi, d, cap=cap, floor=floor)
    elif model == "ergun":
        k = k_ergun
    else:
        if permeability is None:
            raise ValueError("permeability: required for model='constant' [m²]")
        k = np.broadcast_to(finite_array("permeability", permeability), phi.shape).astype(float)
        if np.any(k <= 0):
            raise ValueError("permeability: every value must be > 0")
    if beta is None:
        beta = beta_ergun
    else:
        beta = np.broadcast_to(finite_array("beta", beta), phi.shape).astype(float)
        if np.any(beta < 0):
            raise ValueError("beta: every value must be >= 0")
    return Medium(porosity=np.array(phi, dtype=float), diameter=np.array(d), permeability=np.array(k),
                  beta=np.array(beta, dtype=float), model=model)


def uniform_medium(shape, *, porosity: float, diameter: float, permeability: float | None = None,
                   beta: float | None = None) -> Medium:
    """A homogeneous medium of ``shape`` cells: Kozeny–Carman K unless ``permeability`` [m²] is
    given; Ergun β unless ``beta`` [1/m] is given."""
    positive("diameter", diameter)
    phi = np.full(tuple(shape), float(porosity))
    if permeability is None:
        return make_medium(phi, diameter, beta=beta)
    return make_medium(phi, diameter, model="constant", permeability=permeability, beta=beta)
