"""Fluid–particle force laws, vectorised over particles.

Every drag law has the signature ``law(radius, rel_velocity, porosity, density, viscosity)`` and
returns the (N, 3) drag force [N] on each particle:

    radius:        (N,) particle radius r [m] (d = 2r)
    rel_velocity:  (N, 3) w = u − v, fluid minus particle velocity [m/s]. Which fluid velocity u
                   is (superficial q, as PFC passes it, or interstitial q/φ) is the caller's
                   explicit choice (``forces.particle_forces(velocity=...)``). Gidaspow, Koch–Hill
                   and Beetstra are defined with the interstitial slip.
    porosity:      (N,) or scalar φ = ε of the particle's cell [-]
    density:       fluid density ρ [kg/m³]
    viscosity:     dynamic viscosity μ [Pa·s]

Gidaspow, Koch–Hill and Beetstra give the drag *excluding* the pressure-gradient (generalised
buoyancy) force; add ``pressure_gradient_force`` for the total. In a fixed bed the sum
F_drag + V_p(−∇p) over the particles of a volume then equals the pressure drop × area.
Di Felice is implemented exactly as METHOD.md states it (the goaf study's combination adds the
pressure-gradient force on top).
"""

from __future__ import annotations

import numpy as np

__all__ = [
    "DRAG_LAWS",
    "beetstra",
    "buoyancy_force",
    "di_felice",
    "di_felice_coefficients",
    "gidaspow",
    "koch_hill",
    "pressure_gradient_force",
    "terminal_velocity",
]


def _prep(radius, rel_velocity, porosity):
    r = np.asarray(radius, dtype=float).reshape(-1)
    w = np.asarray(rel_velocity, dtype=float).reshape(-1, 3)
    eps = np.broadcast_to(np.asarray(porosity, dtype=float), r.shape)
    wmag = np.linalg.norm(w, axis=1)
    return r, w, eps, wmag


def di_felice_coefficients(re):
    """Di Felice's C_d(Re) = (0.63 + 4.8/√Re)² and χ(Re) = 3.7 − 0.65 exp(−(1.5 − log10 Re)²/2)
    (Di Felice, Int. J. Multiphase Flow 20 (1994) 153–159, doi:10.1016/0301-9322(94)90011-6).
    Re = 0 gives C_d = inf and χ = 3.7."""
    re = np.asarray(re, dtype=float)
    with np.errstate(divide="ignore"):
        cd = (0.63 + 4.8 / np.sqrt(re)) ** 2
        lg = np.log10(np.where(re > 0, re, 1.0))
    chi = np.where(re > 0, 3.7 - 0.65 * np.exp(-0.5 * (1.5 - lg) ** 2), 3.7)
    return cd, chi


def di_felice(radius, rel_velocity, porosity, density, viscosity):
    """Di Felice (1994) drag, as METHOD.md:

        Re = 2 ρ r |w| / μ,   C_d = (0.63 + 4.8/√Re)²,
        χ = 3.7 − 0.65 exp(−(1.5 − log10 Re)²/2),
        F = ½ C_d ρ π r² |w| w φ^(−χ).

    C_d |w| is evaluated as (0.63 √|w| + 4.8 √(μ/(2ρr)))², finite as |w| → 0, where
    F → 5.76 π μ r w φ^(−3.7) (Stokes: 6 π μ r w).
    """
    r, w, eps, wmag = _prep(radius, rel_velocity, porosity)
    re = 2.0 * density * r * wmag / viscosity
    _, chi = di_felice_coefficients(re)
    cd_w = (0.63 * np.sqrt(wmag) + 4.8 * np.sqrt(viscosity / (2.0 * density * r))) ** 2
    coef = 0.5 * cd_w * density * np.pi * r * r * eps ** (-chi)
    return coef[:, None] * w


def gidaspow(radius, rel_velocity, porosity, density, viscosity):
    """Gidaspow's combination of Ergun (φ ≤ 0.8) and Wen–Yu (φ > 0.8), w the interstitial slip:

        φ ≤ 0.8:  β = 150 (1−φ)² μ / (φ d²) + 1.75 (1−φ) ρ |w| / d
        φ > 0.8:  β = ¾ C_d φ (1−φ) ρ |w| φ^(−2.65) / d,
                  C_d = 24/Re_φ (1 + 0.15 Re_φ^0.687) for Re_φ < 1000, else 0.44,
                  Re_φ = φ ρ d |w| / μ,
        F = β V_p / (1 − φ) w.

    Gidaspow, Multiphase Flow and Fluidization, Academic Press (1994); Ergun, Chem. Eng. Prog. 48
    (1952) 89; Wen & Yu, Chem. Eng. Prog. Symp. Ser. 62 (1966) 100.
    """
    r, w, eps, wmag = _prep(radius, rel_velocity, porosity)
    # β / (1 − φ) per branch, written without the division
    with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
        return _gidaspow(r, w, eps, wmag, density, viscosity)


def _gidaspow(r, w, eps, wmag, density, viscosity):
    d = 2.0 * r
    vp = np.pi * d**3 / 6.0
    ergun = 150.0 * (1.0 - eps) * viscosity / (eps * d * d) + 1.75 * density * wmag / d
    re = eps * density * d * wmag / viscosity
    cd_w = np.where(re < 1000.0, 24.0 * viscosity / (eps * density * d) * (1.0 + 0.15 * re**0.687),
                    0.44 * wmag)
    wen_yu = 0.75 * cd_w * eps * density * eps ** (-2.65) / d
    coef = np.where(eps <= 0.8, ergun, wen_yu) * vp
    return coef[:, None] * w


def koch_hill(radius, rel_velocity, porosity, density, viscosity):
    """Koch–Hill drag (Hill, Koch & Ladd, J. Fluid Mech. 448 (2001) 213–241 and 243–278; in the
    form used by CFD–DEM codes, e.g. Benyahia, Syamlal & O'Brien, Powder Technol. 162 (2006)
    166), w the interstitial slip, φ_s = 1 − φ:

        Re = φ ρ d |w| / μ,
        F0 = [1 + 3√(φ_s/2) + (135/64) φ_s ln φ_s + 16.14 φ_s] / [1 + 0.681 φ_s − 8.48 φ_s²
             + 8.16 φ_s³]  for φ_s < 0.4,   10 φ_s / φ³ otherwise,
        F3 = 0.0673 + 0.212 φ_s + 0.0232 / φ⁵,
        F = 3π μ d φ² (F0 + ½ F3 Re) w     (β = 18 μ φ² φ_s (F0 + ½ F3 Re) / d²).
    """
    r, w, eps, wmag = _prep(radius, rel_velocity, porosity)
    d = 2.0 * r
    phis = 1.0 - eps
    re = eps * density * d * wmag / viscosity
    with np.errstate(divide="ignore", invalid="ignore"):
        plog = np.where(phis > 0, phis * np.log(np.where(phis > 0, phis, 1.0)), 0.0)
    f0_dilute = (1.0 + 3.0 * np.sqrt(np.maximum(phis, 0.0) / 2.0) + 135.0 / 64.0 * plog + 16.14 * phis) / (
        1.0 + 0.681 * phis - 8.48 * phis**2 + 8.16 * phis**3)
    f0 = np.where(phis < 0.4, f0_dilute, 10.0 * phis / eps**3)
    f3 = 0.0673 + 0.212 * phis + 0.0232 / eps**5
    coef = 3.0 * np.pi * viscosity * d * eps**2 * (f0 + 0.5 * f3 * re)
    return coef[:, None] * w


def beetstra(radius, rel_velocity, porosity, density, viscosity):
    """Beetstra, van der Hoef & Kuipers, AIChE J. 53 (2007) 489–501, doi:10.1002/aic.11065,
    monodisperse form, w the interstitial slip, φ_s = 1 − φ:

        Re = φ ρ d |w| / μ,
        F_B = 10 φ_s/φ² + φ² (1 + 1.5 √φ_s)
              + 0.413 Re / (24 φ²) · (1/φ + 3 φ φ_s + 8.4 Re^(−0.343)) / (1 + 10^(3 φ_s) Re^(−(1 + 4 φ_s)/2)),
        F = 3π μ d φ F_B w.
    The last term is evaluated multiplied through by Re^((1+4φ_s)/2), finite at Re = 0.
    """
    r, w, eps, wmag = _prep(radius, rel_velocity, porosity)
    d = 2.0 * r
    phis = 1.0 - eps
    re = eps * density * d * wmag / viscosity
    m = 0.5 + 2.0 * phis
    rem = re**m
    inertial = 0.413 / (24.0 * eps**2) * rem * (re / eps + 3.0 * eps * phis * re + 8.4 * re**0.657) / (
        rem + 10.0 ** (3.0 * phis))
    fb = 10.0 * phis / eps**2 + eps**2 * (1.0 + 1.5 * np.sqrt(np.maximum(phis, 0.0))) + inertial
    coef = 3.0 * np.pi * viscosity * d * eps * fb
    return coef[:, None] * w


DRAG_LAWS = {
    "di_felice": di_felice,
    "gidaspow": gidaspow,
    "koch_hill": koch_hill,
    "beetstra": beetstra,
}
"""Keyword -> drag law (the value a case file uses: ``drag = "di_felice"``). To add a law, write
a function with the signature above (docstring with the equation and its source) and register it
here."""


def pressure_gradient_force(radius, grad_p):
    """Pressure-gradient force −(4/3) π r³ ∇p [N] (METHOD.md), ``grad_p`` (N, 3) [Pa/m]."""
    r = np.asarray(radius, dtype=float).reshape(-1)
    return -(4.0 / 3.0) * np.pi * (r**3)[:, None] * np.asarray(grad_p, dtype=float).reshape(-1, 3)


def buoyancy_force(radius, density, gravity):
    """Buoyancy −(4/3) π r³ ρ_f g [N] (METHOD.md); only when the hydrostatic part is not in p.
    ``gravity`` (3,) [m/s²], ``density`` [kg/m³]."""
    r = np.asarray(radius, dtype=float).reshape(-1)
    g = np.asarray(gravity, dtype=float).reshape(3)
    return -(4.0 / 3.0) * np.pi * (r**3)[:, None] * density * g[None, :]


def terminal_velocity(radius, particle_density, density, viscosity, gravity=9.81, law="di_felice",
                      porosity=1.0):
    """Settling speed [m/s] of a single sphere in still fluid: the root of
    |F_drag(v)| = (4/3) π r³ (ρ_p − ρ) g for the given drag law (bisection on a bracket)."""
    from scipy.optimize import brentq

    f = DRAG_LAWS[law] if isinstance(law, str) else law
    r = float(radius)
    weight = 4.0 / 3.0 * np.pi * r**3 * (particle_density - density) * gravity
    if weight <= 0:
        return 0.0

    def excess(v):
        return float(f(r, [[0.0, 0.0, v]], porosity, density, viscosity)[0, 2]) - weight

    hi = 1e-6
    while excess(hi) < 0:
        hi *= 2.0
    return brentq(excess, 0.0, hi, xtol=1e-14, rtol=1e-13)
