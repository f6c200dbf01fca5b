// exp and log for the fluid force kernels: inline, branch-light, plain IEEE double arithmetic
// (no tables, no errno), so that they pipeline in the per-ball loop and compile for CUDA as
// they are. Both are the fdlibm algorithms (Sun Microsystems' freely distributable libm,
// e_exp.c and e_log.c: Cody-Waite reduction by ln 2 in two parts and the same minimax
// polynomials), accurate to about 1 ulp over their whole range (tests/coupling/
// test_fast_math.py checks them against numpy to 2 ulp). They differ from the C library's
// results only by that round-off. Arguments outside the fast path (non-finite, exp underflow
// below -708 or overflow, log of a subnormal) go to std::exp / std::log.
#pragma once

#include <cmath>
#include <cstdint>
#include <cstring>

#include "../common.hpp"

namespace seepdem {

SEEPDEM_INLINE double bits_to_double(std::uint64_t u) {
    double d;
    std::memcpy(&d, &u, sizeof d);
    return d;
}
SEEPDEM_INLINE std::uint64_t double_to_bits(double d) {
    std::uint64_t u;
    std::memcpy(&u, &d, sizeof u);
    return u;
}

constexpr double kLn2Hi = 6.93147180369123816490e-01;   // ln 2, upper part (k * kLn2Hi exact)
constexpr double kLn2Lo = 1.90821492927058770002e-10;   // ln 2 - kLn2Hi

// e^x: x = k ln 2 + r, |r| <= ln 2 / 2; e^r = 1 + r + r c / (2 - c), c = r - r^2 P(r^2);
// times 2^k by the exponent bits.  exp_lane is the fast path alone (x in (-708, 709), else
// garbage): 2^k is built from the bits of the shifted sum (its low 12 bits are k mod 4096, k in
// [-1021, 1023]) rather than an int64 conversion, so that SSE2 / AVX2 loops vectorise it (the
// fluid force pass, fluid_kernel.cpp).
SEEPDEM_INLINE double exp_lane(double x) {
    const double shifter = 6755399441055744.0;   // 1.5 * 2^52: adding it rounds to an integer
    const double ks = x * 1.4426950408889634074 + shifter;
    const double k = ks - shifter;
    const double hi = x - k * kLn2Hi;
    const double lo = k * kLn2Lo;
    const double r = hi - lo;
    const double t = r * r;
    const double c = r - t * (1.66666666666666019037e-01 +
                              t * (-2.77777777770155933842e-03 +
                                   t * (6.61375632143793436117e-05 +
                                        t * (-1.65339022054652515390e-06 + t * 4.13813679705723846039e-08))));
    const double y = 1.0 - ((lo - (r * c) / (2.0 - c)) - hi);
    return y * bits_to_double((double_to_bits(ks) + 1023) << 52);
}

SEEPDEM_INLINE double fast_exp(double x) {
    if (!(x > -708.0 && x < 709.0)) return std::exp(x);
    return exp_lane(x);
}

// ln x: x = 2^e m, m in [sqrt(2)/2, sqrt(2)), f = m - 1, s = f / (2 + f);
// ln m = f - f^2/2 + s (f^2/2 + R(s^2)).  log_lane is the fast path alone (x positive, normal and
// finite): the exponent converted to double through the 2^52 bit trick (exact for these small
// integers) and the m > sqrt 2 branch as selects, so that it vectorises.
SEEPDEM_INLINE double log_lane(double x) {
    const std::uint64_t u = double_to_bits(x);
    const double eb = bits_to_double(0x4330000000000000ull | (u >> 52)) - 4503599627370496.0;   // biased exponent
    const double m1 = bits_to_double((u & 0x000FFFFFFFFFFFFFull) | 0x3FF0000000000000ull);     // [1, 2)
    const bool big = m1 > 1.4142135623730950488;
    const double m = big ? m1 * 0.5 : m1;
    const double dk = (eb - 1023.0) + (big ? 1.0 : 0.0);
    const double f = m - 1.0;
    const double s = f / (2.0 + f);
    const double z = s * s, w = z * z;
    const double t1 = w * (3.999999999940941908e-01 + w * (2.222219843214978396e-01 + w * 1.531383769920937332e-01));
    const double t2 = z * (6.666666666666735130e-01 +
                           w * (2.857142874366239149e-01 + w * (1.818357216161805012e-01 + w * 1.479819860511658591e-01)));
    const double hfsq = 0.5 * f * f;
    return dk * kLn2Hi - ((hfsq - (s * (hfsq + (t2 + t1)) + dk * kLn2Lo)) - f);
}

SEEPDEM_INLINE double fast_log(double x) {
    if (!(x >= 2.2250738585072014e-308 && x <= 1.7976931348623157e308)) return std::log(x);
    return log_lane(x);
}

}  // namespace seepdem
