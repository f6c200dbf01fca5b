// Fluid force on the balls from per-cell fields of a coarse fluid grid (two-way coupling).
//
// The engine holds the fields of the last flow solve (pushed from Python every N steps,
// src/seepdem/coupling.py) and adds, in every force evaluation, the fluid force on each ball
// whose centre lies in the grid (balls outside get none). Per ball: one cell lookup and one
// closed formula, applied at the centroid, no torque. The formulas are those of
// src/seepdem/fluid/forces.py (METHOD.md), and the tests check them against it:
//
//   closure "drag":      F = F_law(u - v, phi) - V_p grad P - V_p rho_f g
//   closure "momentum":  F = (V_p / sum_cell V_p) (-V_cell grad P) - V_p rho_f g
//
// with F_law one of fluid/drag.py's laws: Di Felice (1994), Gidaspow (Ergun / Wen-Yu), Koch-Hill
// and Beetstra (kDrag*).
//
// P is the pressure less its hydrostatic part and rho_f g the buoyancy term (zero when the flow
// was solved without gravity), so the hydrostatics are counted once. u is the cell's superficial
// velocity q, or q / phi when `interstitial` is set (an explicit choice). The momentum closure
// shares the cell's pressure-drop force among the balls whose centres are in the cell now, in
// proportion to their volumes, so the sum over balls equals -sum V_cell grad P exactly whenever
// every cell holds a ball.
//
// Cost: what depends on the cell alone (u = q or q / phi, grad P + rho_f g, and each law's
// porosity functions such as ln phi, phi^-2.65, Koch-Hill's F0 and F3) is computed once per
// cell when the fields are pushed (FluidField::refresh, kCellTerms doubles per cell), so the
// per-ball work is the slip, its magnitude and the Reynolds-number functions. The kernels take
// those per-cell terms as plain arguments (no hidden state).
#pragma once

#include <cmath>
#include <cstdint>
#include <vector>

#include "../common.hpp"
#include "fast_math.hpp"

namespace seepdem {

enum FluidClosure : int { kClosureDrag = 0, kClosureMomentum = 1 };
enum DragLaw : int { kDragDiFelice = 0, kDragGidaspow = 1, kDragKochHill = 2, kDragBeetstra = 3 };

// Per-cell terms (FluidField::cell_terms, kCellTerms per cell): the fluid velocity u fed to the
// drag law, G = grad P + rho_f g (so -V_p G is the pressure-gradient force plus buoyancy), and
// the drag law's porosity functions (kCellLaw onwards, see cell_law_terms).
constexpr int kCellTerms = 12;
constexpr int kCellU = 0, kCellG = 3, kCellLaw = 6;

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
    int drag = kDragDiFelice;        // drag law of the "drag" closure
    bool interstitial = false;       // drag fed with q / phi instead of q
    bool interpolate = false;        // drag closure: u and G trilinear between cell centres
    std::vector<double> flux;        // (ncells, 3) superficial velocity q [m/s]
    std::vector<double> porosity;    // (ncells) phi [-]
    std::vector<double> grad_p;      // (ncells, 3) dynamic pressure gradient grad P [Pa/m]
    std::vector<double> log_porosity;  // (ncells) ln phi
    std::vector<double> cell_terms;  // (ncells, kCellTerms) derived per-cell terms (refresh())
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
        refresh();
    }
    // Recompute the per-cell terms from flux, porosity, grad_p, rho_g and the options; call
    // after any of them changed (the setters and the bindings do).
    void refresh();
};

// Flat index of the cell holding x, or -1 outside the grid. Same arithmetic as
// Grid.cell_index: floor(t), t = (x - lo) / h. floor(t) >= 0 exactly when t >= 0 and
// floor(t) < n exactly when t < n (n whole), and for 0 <= t < n the integer conversion
// truncates to floor(t): no floor call (a library call without SSE4.1).
SEEPDEM_INLINE std::int64_t fluid_cell(Vec3 lo, Vec3 h, const int* n, Vec3 x) {
    const double tx = (x.x - lo.x) / h.x;
    const double ty = (x.y - lo.y) / h.y;
    const double tz = (x.z - lo.z) / h.z;
    if (!(tx >= 0.0 && ty >= 0.0 && tz >= 0.0 && tx < n[0] && ty < n[1] && tz < n[2])) return -1;
    return (static_cast<std::int64_t>(tx) * n[1] + static_cast<std::int64_t>(ty)) * n[2] +
           static_cast<std::int64_t>(tz);
}

constexpr double kLn10 = 2.302585092994045684;

// The porosity functions of each law, in t[0..5] (the kCellLaw slots of a cell):
//   Di Felice:  ln phi
//   Gidaspow:   phi, 150 (1 - phi) / phi, 0.75 phi^(1 - 2.65) (Wen-Yu), 24 / phi
//   Koch-Hill:  phi, 3 pi phi^2 F0, 3 pi phi^2 F3 / 2 (F0, F3 of koch_hill)
//   Beetstra:   phi, F_B at Re = 0, m = 1/2 + 2 phi_s, 10^(3 phi_s), 0.413 / (24 phi^2),
//               1 / phi + 3 phi phi_s
inline void cell_law_terms(int law, double phi, double log_phi, double* t) {
    for (int k = 0; k < kCellTerms - kCellLaw; ++k) t[k] = 0.0;
    const double phis = 1.0 - phi;
    if (law == kDragDiFelice) {
        t[0] = log_phi;
    } else if (law == kDragGidaspow) {
        t[0] = phi;
        t[1] = 150.0 * (1.0 - phi) / phi;
        t[2] = 0.75 * phi * std::pow(phi, -2.65);
        t[3] = 24.0 / phi;
    } else if (law == kDragKochHill) {
        const double plog = phis > 0.0 ? phis * std::log(phis) : 0.0;
        const double f0_dilute = (1.0 + 3.0 * std::sqrt(std::fmax(phis, 0.0) / 2.0) + 135.0 / 64.0 * plog + 16.14 * phis) /
                                 (1.0 + 0.681 * phis - 8.48 * (phis * phis) + 8.16 * (phis * phis * phis));
        const double f0 = phis < 0.4 ? f0_dilute : 10.0 * phis / (phi * phi * phi);
        const double f3 = 0.0673 + 0.212 * phis + 0.0232 / std::pow(phi, 5);
        t[0] = phi;
        t[1] = 3.0 * kPi * (phi * phi) * f0;
        t[2] = 0.5 * 3.0 * kPi * (phi * phi) * f3;
    } else if (law == kDragBeetstra) {
        t[0] = phi;
        t[1] = 10.0 * phis / (phi * phi) + (phi * phi) * (1.0 + 1.5 * std::sqrt(std::fmax(phis, 0.0)));
        t[2] = 0.5 + 2.0 * phis;
        t[3] = std::pow(10.0, 3.0 * phis);
        t[4] = 0.413 / (24.0 * (phi * phi));
        t[5] = 1.0 / phi + 3.0 * phi * phis;
    }
}

inline void FluidField::refresh() {
    const std::size_t nc = static_cast<std::size_t>(cells());
    if (porosity.size() != nc || flux.size() != 3 * nc || grad_p.size() != 3 * nc) return;
    cell_terms.assign(nc * kCellTerms, 0.0);
    for (std::size_t c = 0; c < nc; ++c) {
        double* t = cell_terms.data() + c * kCellTerms;
        const double phi = porosity[c];
        for (int a = 0; a < 3; ++a) {
            t[kCellU + a] = interstitial ? flux[3 * c + a] / phi : flux[3 * c + a];
            t[kCellG + a] = grad_p[3 * c + a];
        }
        t[kCellG] += rho_g.x;
        t[kCellG + 1] += rho_g.y;
        t[kCellG + 2] += rho_g.z;
        cell_law_terms(drag, phi, log_porosity[c], t + kCellLaw);
    }
}

// Di Felice (1994) drag exactly as METHOD.md (and fluid/drag.py:di_felice), w = u - v:
//   Re = 2 rho r |w| / mu, C_d = (0.63 + 4.8 / sqrt(Re))^2,
//   chi = 3.7 - 0.65 exp(-(1.5 - log10 Re)^2 / 2), F = 1/2 C_d rho pi r^2 |w| w phi^(-chi),
// with C_d |w| = (0.63 sqrt|w| + 4.8 sqrt(mu / (2 rho r)))^2 expanded as
// 0.3969 |w| + 6.048 sqrt(|w| mu / (2 rho r)) + 23.04 mu / (2 rho r) (one square root fewer),
// finite as |w| -> 0; log10 Re = ln Re / ln 10; phi^(-chi) = exp(-chi ln phi) with ln phi given
// (kept per cell); exp and ln inline (fast_math.hpp, ~1 ulp).
SEEPDEM_INLINE Vec3 di_felice_drag(double r, Vec3 w, double log_phi, double rho, double mu) {
    const double wmag = std::sqrt(norm2(w));
    const double m = mu / (2.0 * rho * r);
    const double re = wmag / m;                     // 2 rho r |w| / mu
    double chi = 3.7;
    if (re > 0.0) {
        const double a = 1.5 - fast_log(re) * (1.0 / kLn10);
        chi = 3.7 - 0.65 * fast_exp(-0.5 * a * a);
    }
    const double cdw = 0.3969 * wmag + 6.048 * std::sqrt(wmag * m) + 23.04 * m;
    const double coef = 0.5 * cdw * rho * kPi * r * r * fast_exp(-chi * log_phi);
    return coef * w;
}

// Gidaspow (drag.py:gidaspow; Re^0.687 as exp(0.687 ln Re)), t = its cell terms: Ergun for phi <= 0.8,
// F = V_p (150 (1 - phi) mu / (phi d^2) + 1.75 rho |w| / d) w; Wen-Yu above,
// F = V_p 0.75 C_d |w| phi^(1 - 2.65) rho / d w, C_d |w| = 24 mu / (phi rho d) (1 + 0.15 Re^0.687)
// for Re = phi rho d |w| / mu < 1000, else 0.44 |w|.
SEEPDEM_INLINE Vec3 gidaspow_drag(double r, Vec3 w, const double* t, double rho, double mu) {
    const double wmag = std::sqrt(norm2(w));
    const double d = 2.0 * r;
    const double vp = kPi * (d * d * d) / 6.0;
    const double phi = t[0];
    double beta;
    if (phi <= 0.8) {
        beta = t[1] * mu / (d * d) + 1.75 * rho * wmag / d;
    } else {
        const double re = phi * rho * d * wmag / mu;
        const double re687 = re > 0.0 ? fast_exp(0.687 * fast_log(re)) : 0.0;   // Re^0.687
        const double cdw = re < 1000.0 ? t[3] * mu / (rho * d) * (1.0 + 0.15 * re687) : 0.44 * wmag;
        beta = t[2] * cdw * rho / d;
    }
    return (beta * vp) * w;
}

// Koch-Hill (drag.py:koch_hill): F = 3 pi mu d phi^2 (F0 + F3 Re / 2) w, Re = phi rho d |w| / mu.
SEEPDEM_INLINE Vec3 koch_hill_drag(double r, Vec3 w, const double* t, double rho, double mu) {
    const double wmag = std::sqrt(norm2(w));
    const double d = 2.0 * r;
    const double re = t[0] * rho * d * wmag / mu;
    return (mu * d * (t[1] + t[2] * re)) * w;
}

// Beetstra (drag.py:beetstra): F = 3 pi mu d phi F_B w with the inertial part of F_B written
// multiplied through by Re^m, m = (1 + 4 phi_s) / 2 (zero at Re = 0); Re^m and Re^0.657 as
// exp(. ln Re).
SEEPDEM_INLINE Vec3 beetstra_drag(double r, Vec3 w, const double* t, double rho, double mu) {
    const double wmag = std::sqrt(norm2(w));
    const double d = 2.0 * r;
    const double phi = t[0];
    const double re = phi * rho * d * wmag / mu;
    double fb = t[1];
    if (re > 0.0) {
        const double lre = fast_log(re);
        const double rem = fast_exp(t[2] * lre);
        fb += t[4] * rem * (t[5] * re + 8.4 * fast_exp(0.657 * lre)) / (rem + t[3]);
    }
    return (3.0 * kPi * mu * d * phi * fb) * w;
}

SEEPDEM_INLINE Vec3 drag_law_force(int law, double r, Vec3 w, const double* t, double rho, double mu) {
    switch (law) {
        case kDragGidaspow: return gidaspow_drag(r, w, t, rho, mu);
        case kDragKochHill: return koch_hill_drag(r, w, t, rho, mu);
        case kDragBeetstra: return beetstra_drag(r, w, t, rho, mu);
        default: return di_felice_drag(r, w, t[0], rho, mu);
    }
}

SEEPDEM_HD double sphere_volume(double r) { return 4.0 / 3.0 * kPi * (r * r * r); }

// Drag closure from the cell terms t (kCellTerms): the drag law on the slip u - v, plus the
// pressure-gradient force and buoyancy, -V_p (grad P + rho_f g).
SEEPDEM_INLINE Vec3 fluid_force_drag_terms(int law, double r, Vec3 v, const double* t, double rho, double mu) {
    const Vec3 u = {t[kCellU], t[kCellU + 1], t[kCellU + 2]};
    const Vec3 fd = drag_law_force(law, r, u - v, t + kCellLaw, rho, mu);
    const double c = -(4.0 / 3.0) * kPi * (r * r * r);
    return fd + Vec3{c * t[kCellG], c * t[kCellG + 1], c * t[kCellG + 2]};
}

// Momentum closure: the ball's volume share of the cell's -V_cell grad P, plus buoyancy.
SEEPDEM_INLINE Vec3 fluid_force_momentum(double r, double vsum_cell, double vcell, Vec3 grad, Vec3 rho_g) {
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
// Forced inline (with the laws): called per ball inside the engine's force loop, where a call
// costs register spills and hides the independent work of neighbouring balls.
SEEPDEM_INLINE Vec3 fluid_force_in_cell(const FluidField& f, std::int64_t c, Vec3 v, double r) {
    if (f.closure == kClosureMomentum)
        return fluid_force_momentum(r, f.vsum[c], f.cell_volume(), load3(f.grad_p.data(), c), f.rho_g);
    return fluid_force_drag_terms(f.drag, r, v, f.cell_terms.data() + c * kCellTerms, f.density, f.viscosity);
}

// The drag-closure velocity u and G = grad P + rho_f g at x, trilinear between the cell
// centres (constant beyond the outermost centres, and along an axis of one cell).
SEEPDEM_INLINE void interpolate_cell_terms(const FluidField& f, Vec3 x, Vec3& u, Vec3& g) {
    const double xs[3] = {x.x, x.y, x.z}, los[3] = {f.lo.x, f.lo.y, f.lo.z}, hs[3] = {f.h.x, f.h.y, f.h.z};
    int i0[3];
    double w1[3];
    for (int a = 0; a < 3; ++a) {
        const double t = (xs[a] - los[a]) / hs[a] - 0.5;
        int i = t < 0.0 ? 0 : static_cast<int>(t);
        if (i > f.n[a] - 2) i = f.n[a] > 1 ? f.n[a] - 2 : 0;
        double fr = f.n[a] > 1 ? t - i : 0.0;
        fr = fr < 0.0 ? 0.0 : (fr > 1.0 ? 1.0 : fr);
        i0[a] = i;
        w1[a] = fr;
    }
    u = {0.0, 0.0, 0.0};
    g = {0.0, 0.0, 0.0};
    for (int c = 0; c < 8; ++c) {
        const int di = c >> 2, dj = (c >> 1) & 1, dk = c & 1;
        const double w = (di ? w1[0] : 1.0 - w1[0]) * (dj ? w1[1] : 1.0 - w1[1]) * (dk ? w1[2] : 1.0 - w1[2]);
        if (w == 0.0) continue;
        const int ii = i0[0] + di, jj = i0[1] + dj, kk = i0[2] + dk;
        if (ii >= f.n[0] || jj >= f.n[1] || kk >= f.n[2]) continue;   // weight 0 on an axis of one cell
        const double* t = f.cell_terms.data() + ((static_cast<std::int64_t>(ii) * f.n[1] + jj) * f.n[2] + kk) * kCellTerms;
        u = u + w * Vec3{t[kCellU], t[kCellU + 1], t[kCellU + 2]};
        g = g + w * Vec3{t[kCellG], t[kCellG + 1], t[kCellG + 2]};
    }
}

// Fluid force on a ball at x in cell c (c >= 0): the cell's fields, or with f.interpolate (drag
// closure) u and G interpolated to x and the drag law's porosity terms of the ball's own cell.
SEEPDEM_INLINE Vec3 fluid_force_at(const FluidField& f, std::int64_t c, Vec3 x, Vec3 v, double r) {
    if (!f.interpolate || f.closure == kClosureMomentum) return fluid_force_in_cell(f, c, v, r);
    Vec3 u, g;
    interpolate_cell_terms(f, x, u, g);
    const Vec3 fd = drag_law_force(f.drag, r, u - v, f.cell_terms.data() + c * kCellTerms + kCellLaw, f.density,
                                   f.viscosity);
    const double k = -(4.0 / 3.0) * kPi * (r * r * r);
    return fd + k * g;
}

// Fluid force on a ball at x (zero outside the grid).
inline Vec3 fluid_force_on(const FluidField& f, Vec3 x, Vec3 v, double r) {
    const std::int64_t c = fluid_cell(f.lo, f.h, f.n, x);
    if (c < 0) return {0.0, 0.0, 0.0};
    return fluid_force_at(f, c, x, v, r);
}

// Sum of the fluid force over the balls inside the grid [N] and their volume [m^3]
// (fluid_balance.cpp; threaded, deterministic for a given thread count). Updates vsum for the
// momentum closure, like Engine::fluid_forces.
Vec3 fluid_force_total(FluidField& f, std::int64_t n, const double* x, const double* v, const double* r,
                       int nthreads, double* inside_volume);

}  // namespace seepdem
