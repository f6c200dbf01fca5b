// The engine's per-step fluid force pass (fluid_kernel.hpp): a scalar path for every case and a
// batched, vectorised one for the drag closure without interpolation (each law).
//
// Compiled with -fno-math-errno (sqrt vectorises; errno is never read, values unchanged) and
// -ffp-contract=off (no FMA contraction in any build: the batch and scalar paths do the same
// IEEE operations and give the same bits). CMakeLists.txt sets both for this file.
#include "fluid_kernel.hpp"

#include <cstring>

#if defined(__GNUC__) && (defined(__x86_64__) || defined(__i386__)) && !defined(SEEPDEM_NO_AVX2_PATH)
#define SEEPDEM_AVX2_PATH 1
#else
#define SEEPDEM_AVX2_PATH 0
#endif

namespace seepdem {

namespace {

constexpr int kBatch = 64;    // balls per batch (local arrays: ~6 kB on the stack)
constexpr int kPad = 8;       // the vector loop runs over a multiple of this (padding lanes benign)

void add_scalar(const FluidField& f, std::int64_t i0, std::int64_t i1, const std::int32_t* cell, const double* x,
                const double* v, const double* r, double* F) {
    for (std::int64_t i = i0; i < i1; ++i)
        if (cell[i] >= 0) add3(F, i, fluid_force_at(f, cell[i], load3(x, i), load3(v, i), r[i]));
}

SEEPDEM_INLINE bool exp_in_range(double x) { return (x > -708.0) & (x < 709.0); }
SEEPDEM_INLINE bool log_in_range(double x) { return (x >= 2.2250738585072014e-308) & (x <= 1.7976931348623157e308); }

// Per lane, the drag law's force as a multiple of the slip w (every law's F_law is coef * w), with
// wmag = |w|, r the radius and t the cell's law terms; `bad` when the lane left the fast range of
// exp / ln (the scalar formula then redoes it). The operations and their order are those of the
// laws in fluid_force.hpp, written branch-free (both sides of a branch computed, one selected).
template <int Law>
SEEPDEM_INLINE double drag_coef_lane(double wmag, double r, const double* t, double rho, double mu, bool& bad);

template <>
SEEPDEM_INLINE double drag_coef_lane<kDragDiFelice>(double wmag, double r, const double* t, double rho, double mu,
                                                   bool& bad) {
    const double m = mu / (2.0 * rho * r);
    const double re = wmag / m;   // 2 rho r |w| / mu
    const bool pos = re > 0.0;
    const double a = 1.5 - log_lane(re) * (1.0 / kLn10);
    const double e1 = -0.5 * a * a;
    const double chi_re = 3.7 - 0.65 * exp_lane(e1);
    const double chi = pos ? chi_re : 3.7;
    const double cdw = 0.3969 * wmag + 6.048 * std::sqrt(wmag * m) + 23.04 * m;
    const double e2 = -chi * t[0];
    bad = (pos & !(log_in_range(re) & exp_in_range(e1))) | !exp_in_range(e2);
    return 0.5 * cdw * rho * kPi * r * r * exp_lane(e2);
}

template <>
SEEPDEM_INLINE double drag_coef_lane<kDragGidaspow>(double wmag, double r, const double* t, double rho, double mu,
                                                   bool& bad) {
    const double d = 2.0 * r;
    const double vp = kPi * (d * d * d) / 6.0;
    const double phi = t[0];
    const double beta_ergun = t[1] * mu / (d * d) + 1.75 * rho * wmag / d;
    const double re = phi * rho * d * wmag / mu;
    const double lre = log_lane(re);
    const double e = 0.687 * lre;
    const double re687 = re > 0.0 ? exp_lane(e) : 0.0;
    const double cdw = re < 1000.0 ? t[3] * mu / (rho * d) * (1.0 + 0.15 * re687) : 0.44 * wmag;
    const double beta_wen_yu = t[2] * cdw * rho / d;
    const bool ergun = phi <= 0.8;
    bad = !ergun & (re > 0.0) & !(log_in_range(re) & exp_in_range(e));
    return (ergun ? beta_ergun : beta_wen_yu) * vp;
}

template <>
SEEPDEM_INLINE double drag_coef_lane<kDragKochHill>(double wmag, double r, const double* t, double rho, double mu,
                                                   bool& bad) {
    const double d = 2.0 * r;
    const double re = t[0] * rho * d * wmag / mu;
    bad = false;
    return mu * d * (t[1] + t[2] * re);
}

template <>
SEEPDEM_INLINE double drag_coef_lane<kDragBeetstra>(double wmag, double r, const double* t, double rho, double mu,
                                                   bool& bad) {
    const double d = 2.0 * r;
    const double phi = t[0];
    const double re = phi * rho * d * wmag / mu;
    const bool pos = re > 0.0;
    const double lre = log_lane(re);
    const double e1 = t[2] * lre, e2 = 0.657 * lre;
    const double rem = exp_lane(e1);
    const double fb_re = t[1] + t[4] * rem * (t[5] * re + 8.4 * exp_lane(e2)) / (rem + t[3]);
    const double fb = pos ? fb_re : t[1];
    bad = pos & !(log_in_range(re) & exp_in_range(e1) & exp_in_range(e2));
    return 3.0 * kPi * mu * d * phi * fb;
}

// Law terms each law reads (t[0 .. NT - 1]).
template <int Law>
constexpr int kLawTerms = Law == kDragDiFelice ? 1 : (Law == kDragKochHill ? 3 : (Law == kDragGidaspow ? 4 : 6));

// The drag closure on the balls of [i0, i1) in the grid, kBatch at a time: gather (slip, radius,
// G and the law terms of the cell), one branch-free loop over the lanes (fluid_force_drag_terms
// written out: the same operations in the same order), scatter. Lanes outside the fast range of
// exp / ln get the scalar formula.
template <int Law>
SEEPDEM_INLINE void drag_batches(const FluidField& f, std::int64_t i0, std::int64_t i1, const std::int32_t* cell,
                                 const double* v, const double* r, double* F) {
    constexpr int NT = kLawTerms<Law>;
    alignas(64) double wx[kBatch], wy[kBatch], wz[kBatch], rr[kBatch], gx[kBatch], gy[kBatch], gz[kBatch],
        fx[kBatch], fy[kBatch], fz[kBatch], bad[kBatch];
    alignas(64) double lt[NT][kBatch];
    std::int64_t idx[kBatch];
    const double* terms = f.cell_terms.data();
    const double rho = f.density, mu = f.viscosity;
    std::int64_t i = i0;
    while (i < i1) {
        int nb = 0;
        for (; i < i1 && nb < kBatch; ++i) {
            const std::int32_t c = cell[i];
            if (c < 0) continue;
            const double* t = terms + static_cast<std::int64_t>(c) * kCellTerms;
            wx[nb] = t[kCellU] - v[3 * i];
            wy[nb] = t[kCellU + 1] - v[3 * i + 1];
            wz[nb] = t[kCellU + 2] - v[3 * i + 2];
            rr[nb] = r[i];
            gx[nb] = t[kCellG];
            gy[nb] = t[kCellG + 1];
            gz[nb] = t[kCellG + 2];
            for (int q = 0; q < NT; ++q) lt[q][nb] = t[kCellLaw + q];
            idx[nb] = i;
            ++nb;
        }
        if (nb == 0) break;
        const int np = (nb + kPad - 1) / kPad * kPad;
        for (int k = nb; k < np; ++k) {   // zero slip, unit radius, the last ball's cell: finite, never used
            wx[k] = wy[k] = wz[k] = gx[k] = gy[k] = gz[k] = 0.0;
            rr[k] = 1.0;
            for (int q = 0; q < NT; ++q) lt[q][k] = lt[q][nb - 1];
        }
        std::int64_t any_bad = 0;
        for (int k = 0; k < np; ++k) {
            const double wxk = wx[k], wyk = wy[k], wzk = wz[k], rk = rr[k];
            const double wmag = std::sqrt(wxk * wxk + wyk * wyk + wzk * wzk);
            double t[NT];
            for (int q = 0; q < NT; ++q) t[q] = lt[q][k];
            bool b;
            const double coef = drag_coef_lane<Law>(wmag, rk, t, rho, mu, b);
            const double cv = -(4.0 / 3.0) * kPi * (rk * rk * rk);
            fx[k] = coef * wxk + cv * gx[k];
            fy[k] = coef * wyk + cv * gy[k];
            fz[k] = coef * wzk + cv * gz[k];
            bad[k] = b ? 1.0 : 0.0;
            any_bad |= static_cast<std::int64_t>(b);
        }
        if (any_bad == 0) {   // the common case: every lane on the fast path
            for (int k = 0; k < nb; ++k) {
                const std::int64_t b = idx[k];
                F[3 * b] += fx[k];
                F[3 * b + 1] += fy[k];
                F[3 * b + 2] += fz[k];
            }
            continue;
        }
        for (int k = 0; k < nb; ++k) {
            const std::int64_t b = idx[k];
            if (bad[k] != 0.0) {
                add3(F, b, fluid_force_drag_terms(Law, r[b], load3(v, b),
                                                  terms + static_cast<std::int64_t>(cell[b]) * kCellTerms, rho, mu));
            } else {
                F[3 * b] += fx[k];
                F[3 * b + 1] += fy[k];
                F[3 * b + 2] += fz[k];
            }
        }
    }
}

SEEPDEM_INLINE void drag_batches_law(const FluidField& f, std::int64_t i0, std::int64_t i1, const std::int32_t* cell,
                                     const double* v, const double* r, double* F) {
    switch (f.drag) {
        case kDragGidaspow: drag_batches<kDragGidaspow>(f, i0, i1, cell, v, r, F); break;
        case kDragKochHill: drag_batches<kDragKochHill>(f, i0, i1, cell, v, r, F); break;
        case kDragBeetstra: drag_batches<kDragBeetstra>(f, i0, i1, cell, v, r, F); break;
        default: drag_batches<kDragDiFelice>(f, i0, i1, cell, v, r, F); break;
    }
}

void add_batch(const FluidField& f, std::int64_t i0, std::int64_t i1, const std::int32_t* cell, const double* v,
               const double* r, double* F) {
    drag_batches_law(f, i0, i1, cell, v, r, F);
}

#if SEEPDEM_AVX2_PATH
__attribute__((target("avx2"))) void add_batch_avx2(const FluidField& f, std::int64_t i0, std::int64_t i1,
                                                    const std::int32_t* cell, const double* v, const double* r,
                                                    double* F) {
    drag_batches_law(f, i0, i1, cell, v, r, F);
}

bool cpu_has_avx2() {
    static const bool has = [] {
        __builtin_cpu_init();
        return __builtin_cpu_supports("avx2") != 0;
    }();
    return has;
}
#endif

}  // namespace

bool fluid_kernel_path_available(int path) {
    switch (path) {
        case kFluidPathAuto:
        case kFluidPathScalar:
        case kFluidPathBatch: return true;
#if SEEPDEM_AVX2_PATH
        case kFluidPathBatchAvx2: return cpu_has_avx2();
#endif
        default: return false;
    }
}

bool fluid_batch_applies(const FluidField& f) { return f.closure == kClosureDrag && !f.interpolate; }

void add_fluid_forces(const FluidField& f, std::int64_t i0, std::int64_t i1, const std::int32_t* cell,
                      const double* x, const double* v, const double* r, double* F, int path) {
    if (!f.enabled || i1 <= i0) return;
    if (path == kFluidPathScalar || !fluid_batch_applies(f)) {
        add_scalar(f, i0, i1, cell, x, v, r, F);
        return;
    }
#if SEEPDEM_AVX2_PATH
    if ((path == kFluidPathAuto || path == kFluidPathBatchAvx2) && cpu_has_avx2()) {
        add_batch_avx2(f, i0, i1, cell, v, r, F);
        return;
    }
#endif
    add_batch(f, i0, i1, cell, v, r, F);
}

}  // namespace seepdem
