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

// Advance ball i (mass m; fixed: FixBits per ball, or nullptr when none is fixed); returns its squared displacement since `ref` (the last neighbour build).
SEEPDEM_HD double leapfrog_ball(std::int64_t i, double* x, double* v, double* w, const double* f,
                                const double* t, const double* r, double m,
                                const std::uint8_t* fixed, const float* ref, double alpha, double dt) {
    const double inv_m = 1.0 / m;
    const double inv_i = 1.0 / (0.4 * m * r[i] * r[i]);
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

}  // namespace seepdem
