// Fluid force on the balls from per-cell fields of a coarse fluid grid (two-way coupling).
//
// The engine holds the fields of the last flow solve (pushed from Python every N steps,
// src/seepdem/coupling.py) and adds, in every force evaluation, the fluid force on each ball
// whose centre lies in the grid (balls outside get none). Per ball: one cell lookup and one
// closed formula, applied at the centroid, no torque. The formulas are those of
// src/seepdem/fluid/forces.py (METHOD.md), and the tests check them against it:
//
//   closure "drag":      F = F_DiFelice(u - v, phi) - V_p grad P - V_p rho_f g
//   closure "momentum":  F = (V_p / sum_cell V_p) (-V_cell grad P) - V_p rho_f g
//
// P is the pressure less its hydrostatic part and rho_f g the buoyancy term (zero when the flow
// was solved without gravity), so the hydrostatics are counted once. u is the cell's superficial
// velocity q, or q / phi when `interstitial` is set (an explicit choice). The momentum closure
// shares the cell's pressure-drop force among the balls whose centres are in the cell now, in
// proportion to their volumes, so the sum over balls equals -sum V_cell grad P exactly whenever
// every cell holds a ball.
#pragma once

#include <cmath>
#include <cstdint>
#include <vector>

#include "../common.hpp"

namespace seepdem {

enum FluidClosure : int { kClosureDrag = 0, kClosureMomentum = 1 };

// The fields, in a structured grid of n[0] x n[1] x n[2] cells of size h from lo; flat cell
// index (i * ny + j) * nz + k (C order, as seepdem.fluid.grid).
struct FluidField {
    bool enabled = false;
    Vec3 lo{0.0, 0.0, 0.0};
    Vec3 h{1.0, 1.0, 1.0};           // cell size [m]
    int n[3] = {0, 0, 0};
    double density = 1000.0;         // rho_f [kg/m^3]
    double viscosity = 1.0e-3;       // mu [Pa s]
    Vec3 rho_g{0.0, 0.0, 0.0};       // rho_f g used for buoyancy [N/m^3]
    int closure = kClosureDrag;
    bool interstitial = false;       // drag fed with q / phi instead of q
    std::vector<double> flux;        // (ncells, 3) superficial velocity q [m/s]
    std::vector<double> porosity;    // (ncells) phi [-]
    std::vector<double> grad_p;      // (ncells, 3) dynamic pressure gradient grad P [Pa/m]
    std::vector<double> log_porosity;  // (ncells) ln phi, kept with porosity (phi^-chi = exp(-chi ln phi))
    // scratch of the force evaluation
    std::vector<double> vsum;        // (ncells) ball volume per cell (momentum closure) [m^3]
    std::vector<double> vpart;       // (nthreads, ncells) per-thread partial sums of vsum
    std::vector<std::int32_t> ball_cell;   // (N) cell of each ball, -1 outside

    std::int64_t cells() const { return static_cast<std::int64_t>(n[0]) * n[1] * n[2]; }
    double cell_volume() const { return h.x * h.y * h.z; }
    void set_porosity(const double* phi) {
        const std::size_t nc = static_cast<std::size_t>(cells());
        porosity.assign(phi, phi + nc);
        log_porosity.resize(nc);
        for (std::size_t c = 0; c < nc; ++c) log_porosity[c] = std::log(porosity[c]);
    }
};

// Flat index of the cell holding x, or -1 outside the grid. Same arithmetic as
// Grid.cell_index: floor((x - lo) / h).
SEEPDEM_HD std::int64_t fluid_cell(Vec3 lo, Vec3 h, const int* n, Vec3 x) {
    const double fx = std::floor((x.x - lo.x) / h.x);
    const double fy = std::floor((x.y - lo.y) / h.y);
    const double fz = std::floor((x.z - lo.z) / h.z);
    if (!(fx >= 0.0 && fy >= 0.0 && fz >= 0.0 && fx < n[0] && fy < n[1] && fz < n[2])) return -1;
    return (static_cast<std::int64_t>(fx) * n[1] + static_cast<std::int64_t>(fy)) * n[2] +
           static_cast<std::int64_t>(fz);
}

// Di Felice (1994) drag exactly as METHOD.md (and fluid/drag.py:di_felice), w = u - v:
//   Re = 2 rho r |w| / mu, C_d = (0.63 + 4.8 / sqrt(Re))^2,
//   chi = 3.7 - 0.65 exp(-(1.5 - log10 Re)^2 / 2), F = 1/2 C_d rho pi r^2 |w| w phi^(-chi),
// with C_d |w| = (0.63 sqrt|w| + 4.8 sqrt(mu / (2 rho r)))^2, finite as |w| -> 0.
// phi^(-chi) is evaluated as exp(-chi ln phi) with ln phi given (kept per cell).
SEEPDEM_HD Vec3 di_felice_drag(double r, Vec3 w, double log_phi, double rho, double mu) {
    const double wmag = std::sqrt(norm2(w));
    const double re = 2.0 * rho * r * wmag / mu;
    double chi = 3.7;
    if (re > 0.0) {
        const double a = 1.5 - std::log10(re);
        chi = 3.7 - 0.65 * std::exp(-0.5 * a * a);
    }
    const double s = 0.63 * std::sqrt(wmag) + 4.8 * std::sqrt(mu / (2.0 * rho * r));
    const double coef = 0.5 * (s * s) * rho * kPi * r * r * std::exp(-chi * log_phi);
    return coef * w;
}

SEEPDEM_HD double sphere_volume(double r) { return 4.0 / 3.0 * kPi * (r * r * r); }

// Drag closure: Di Felice on the slip plus the pressure-gradient force and buoyancy.
SEEPDEM_HD Vec3 fluid_force_drag(double r, Vec3 v, Vec3 q, double phi, double log_phi, Vec3 grad, Vec3 rho_g,
                                 double rho, double mu, bool interstitial) {
    const Vec3 u = interstitial ? Vec3{q.x / phi, q.y / phi, q.z / phi} : q;
    const Vec3 fd = di_felice_drag(r, u - v, log_phi, rho, mu);
    const double c = -(4.0 / 3.0) * kPi * (r * r * r);
    const Vec3 pg = {c * grad.x, c * grad.y, c * grad.z};
    const Vec3 b = {c * rho_g.x, c * rho_g.y, c * rho_g.z};
    return (fd + pg) + b;
}

// Momentum closure: the ball's volume share of the cell's -V_cell grad P, plus buoyancy.
SEEPDEM_HD Vec3 fluid_force_momentum(double r, double vsum_cell, double vcell, Vec3 grad, Vec3 rho_g) {
    const double share = sphere_volume(r) / vsum_cell;
    const Vec3 fc = {-vcell * grad.x, -vcell * grad.y, -vcell * grad.z};
    const double c = -(4.0 / 3.0) * kPi * (r * r * r);
    return share * fc + Vec3{c * rho_g.x, c * rho_g.y, c * rho_g.z};
}

// Ball volume per cell (momentum closure), serial and in ball order (deterministic).
inline void fluid_cell_volumes(FluidField& f, std::int64_t nballs, const double* x, const double* r) {
    f.vsum.assign(static_cast<std::size_t>(f.cells()), 0.0);
    for (std::int64_t i = 0; i < nballs; ++i) {
        const std::int64_t c = fluid_cell(f.lo, f.h, f.n, load3(x, i));
        if (c >= 0) f.vsum[c] += sphere_volume(r[i]);
    }
}

// Fluid force on a ball in cell c (c >= 0). vsum must be current for the momentum closure.
inline Vec3 fluid_force_in_cell(const FluidField& f, std::int64_t c, Vec3 v, double r) {
    const Vec3 grad = load3(f.grad_p.data(), c);
    if (f.closure == kClosureMomentum)
        return fluid_force_momentum(r, f.vsum[c], f.cell_volume(), grad, f.rho_g);
    return fluid_force_drag(r, v, load3(f.flux.data(), c), f.porosity[c], f.log_porosity[c], grad, f.rho_g,
                            f.density, f.viscosity, f.interstitial);
}

// Fluid force on a ball at x (zero outside the grid).
inline Vec3 fluid_force_on(const FluidField& f, Vec3 x, Vec3 v, double r) {
    const std::int64_t c = fluid_cell(f.lo, f.h, f.n, x);
    if (c < 0) return {0.0, 0.0, 0.0};
    return fluid_force_in_cell(f, c, v, r);
}

}  // namespace seepdem
