// Central-difference (leapfrog) update of one ball, as PFC's law of motion:
//   v(t + dt/2) = v(t - dt/2) + (F(t) + F_damp) / m dt,   x(t + dt) = x(t) + v(t + dt/2) dt,
// and likewise for the angular velocity with I = 2/5 m r^2.  Local (non-viscous) damping
// F_damp,i = -alpha |F_i| sign(v_i) per component (METHOD.md).  A fixed velocity component
// keeps its value and the position still follows it.
#pragma once

#include <cmath>
#include <cstdint>

#include "../common.hpp"
#include "../particles/particles.hpp"

namespace seepdem {

// Branch-free in v: the sign of v is random from ball to ball, and a branch on it mispredicts
// about every other component.  (alpha |f|) * (+1 | -1 | 0) is exact, so the values are those of
// f - alpha |f| sign(v) computed by cases.
SEEPDEM_HD double damped(double f, double v, double alpha) {
    if (alpha == 0.0) return f;   // the same for every ball: predicted, and the loop is unswitched
    const double s = static_cast<double>(v > 0.0) - static_cast<double>(v < 0.0);
    return f - (alpha * std::fabs(f)) * s;
}

// The force a step starts from: ball i's weight, m (gravity + body acceleration of its group,
// a[0..2]).  The law of motion leaves it in the force array once the force is read, and a
// force pass outside a cycle fills it (Engine::compute_forces), so the contacts add onto it.
SEEPDEM_HD void preload_weight(double* f, std::int64_t i, double m, const double* a) {
    f[3 * i] = m * a[0];
    f[3 * i + 1] = m * a[1];
    f[3 * i + 2] = m * a[2];
}

// Advance ball i (mass m; fixed: FixBits per ball, or nullptr when none is fixed); returns its squared displacement since `ref` (the last neighbour build).
SEEPDEM_HD double leapfrog_ball(std::int64_t i, double* x, double* v, double* w, const double* f,
                                const double* t, const double* r, double m,
                                const std::uint8_t* fixed, const float* ref, double alpha, double dt) {
    const double inv_m = 1.0 / m;
    const double inv_i = 1.0 / Particles::inertia(m, r[i]);
    const std::uint8_t fx = fixed != nullptr ? fixed[i] : 0;
    double d2 = 0.0;
    for (int c = 0; c < 3; ++c) {
        const std::int64_t k = 3 * i + c;
        if (!(fx & (1u << c))) v[k] += damped(f[k], v[k], alpha) * inv_m * dt;
        if (!(fx & (8u << c))) w[k] += damped(t[k], w[k], alpha) * inv_i * dt;
        x[k] += v[k] * dt;
        const double dd = x[k] - ref[k];
        d2 += dd * dd;
    }
    return d2;
}

// The same update for the balls [i0, i0 + nb) (nb <= kLeapfrogBlock) of a model where no ball
// is fixed (masses from Particles::Masses),
// written for the vectoriser: the inverse masses and inertias of the block first, replicated per
// component, then one flat loop over the 3 nb components of x, v and w (the (N, 3) arrays are
// contiguous), then the squared displacements per ball.  Each value is computed by the same
// operations in the same order as leapfrog_ball (bit-identical, FMA contraction included: the
// compiler contracts the same products in both).  Returns the largest squared displacement,
// folded into `maxd2` as the caller's loop does.  Once read, the force of the block is set to
// its weights (gacc: the acceleration of each group, preload_weight) and the moment to zero:
// the next force pass adds onto them (Engine::cycle; a pass over the forces fewer).
constexpr int kLeapfrogBlock = 64;

template <bool Damp>
inline double leapfrog_block(std::int64_t i0, int nb, double* __restrict x, double* __restrict v,
                             double* __restrict w, double* __restrict f, double* __restrict t,
                             const double* __restrict r, const Particles::Masses& masses,
                             const double* __restrict gacc, const float* __restrict ref, double alpha,
                             double dt, double maxd2) {
    double im[3 * kLeapfrogBlock], ii[3 * kLeapfrogBlock], dd[3 * kLeapfrogBlock], wt[3 * kLeapfrogBlock];
    double mb[kLeapfrogBlock], ia[kLeapfrogBlock], ib[kLeapfrogBlock];
    for (int p = 0; p < nb; ++p) {   // the masses (a lookup of the group's coefficient) and weights
        const std::int32_t g = masses.grp[i0 + p];
        mb[p] = masses.of(i0 + p, g, r[i0 + p]);
        preload_weight(wt, p, mb[p], gacc + 3 * g);
    }
    // the divisions in a loop of their own, which vectorises (with the lookup in it, GCC divided
    // one ball at a time: perf put about a third of the law of motion's samples on that loop on
    // the loose goaf, where the law of motion is 40 % of the step; split, its samples fell by
    // 9-14 %)
    for (int p = 0; p < nb; ++p) {
        ia[p] = 1.0 / mb[p];
        ib[p] = 1.0 / Particles::inertia(mb[p], r[i0 + p]);
    }
    for (int p = 0; p < nb; ++p) {
        const double a = ia[p], b = ib[p];
        im[3 * p] = a; im[3 * p + 1] = a; im[3 * p + 2] = a;
        ii[3 * p] = b; ii[3 * p + 1] = b; ii[3 * p + 2] = b;
    }
    const std::int64_t k0 = 3 * i0;
    for (int q = 0; q < 3 * nb; ++q) {
        const std::int64_t k = k0 + q;
        const double vk = v[k], wk = w[k];
        // (Damp: alpha != 0, the caller's test, so that the undamped loop has no damping at all)
        const double fd = Damp ? damped(f[k], vk, alpha) : f[k];
        const double td = Damp ? damped(t[k], wk, alpha) : t[k];
        f[k] = wt[q];
        t[k] = 0.0;
        const double vn = vk + fd * im[q] * dt;
        v[k] = vn;
        w[k] = wk + td * ii[q] * dt;
        const double xn = x[k] + vn * dt;
        x[k] = xn;
        dd[q] = xn - ref[k];
    }
    for (int p = 0; p < nb; ++p) {
        double d2 = 0.0;
        for (int c = 0; c < 3; ++c) d2 += dd[3 * p + c] * dd[3 * p + c];
        maxd2 = d2 > maxd2 ? d2 : maxd2;
    }
    return maxd2;
}

}  // namespace seepdem
