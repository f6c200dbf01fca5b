// plain_contact_batch, bonded_contact_batch and wall_contact_batch (contact/batch.hpp):
// ball_pair_geom (or ball_wall_geom) + evaluate_contact<kKernelPlain or kKernelRolling>
// (+ parallel_bond_part), update path, per lane and branch-free.  Compiled with -fno-math-errno -fno-trapping-math
// -ffp-contract=off (CMakeLists.txt): the sqrt and the selects vectorise, no value changes.
#include "batch.hpp"

#include <cmath>
#include <type_traits>

#if defined(__AVX__)
#include <immintrin.h>
#endif

#include "../common.hpp"
#include "params.hpp"

namespace seepdem {

namespace {

// The lane arithmetic is written once (lanes<V>, below) over a lane type V: double, one pair
// per call (the loop over pairs the compiler vectorises, as before), or, where the CPU has AVX,
// Wide<Avx, K>: 4 K pairs per call in K vectors of four, every operation issued for the K
// vectors side by side (and where it has AVX-512, Wide<Avx512, K>: 8 K pairs in K vectors of
// eight).  The kernel is a chain of six divisions and square roots a pair (the
// distance, its inverse, the spring's turn, its Coulomb limit), and one vector of four pairs
// at a time left the core waiting on it; K independent vectors in flight fill those waits.
// Each lane does the same IEEE operations in the same order in either type (the selects are
// blends, the negations sign flips): the same numbers.
SEEPDEM_INLINE void st(double* p, double v) { *p = v; }
SEEPDEM_INLINE double vsqrt(double x) { return std::sqrt(x); }
SEEPDEM_INLINE double vabs(double x) { return std::fabs(x); }
SEEPDEM_INLINE bool lt(double a, double b) { return a < b; }
SEEPDEM_INLINE bool gt(double a, double b) { return a > b; }
SEEPDEM_INLINE bool eq(double a, double b) { return a == b; }
SEEPDEM_INLINE bool ne(double a, double b) { return a != b; }
SEEPDEM_INLINE double sel(bool m, double a, double b) { return m ? a : b; }
SEEPDEM_INLINE bool mand(bool a, bool b) { return a & b; }
SEEPDEM_INLINE bool mor(bool a, bool b) { return a | b; }
SEEPDEM_INLINE bool mnot(bool a) { return !a; }
template <class V>
SEEPDEM_INLINE V splat(double s) { return V(s); }
template <class V>
SEEPDEM_INLINE V ldv(const double* p) { return V::load(p); }   // lanes p[0 ..] of V
template <>
SEEPDEM_INLINE double ldv<double>(const double* p) { return *p; }

#if defined(__AVX__) && !defined(SEEPDEM_NO_WIDE_BATCH)
#define SEEPDEM_WIDE_BATCH 1
// The registers: a vector of doubles (R) and a mask (M), with the operations the lanes use, the
// comparisons those of C++ (ordered, but != unordered: true for a NaN), sel(m, a, b) a where m.
struct Avx {   // four doubles; the mask a vector of all-ones or zero lanes
    using R = __m256d;
    using M = __m256d;
    static constexpr int width = 4;
    static R set1(double s) { return _mm256_set1_pd(s); }
    static R load(const double* p) { return _mm256_loadu_pd(p); }
    static void store(double* p, R a) { _mm256_storeu_pd(p, a); }
    static R add(R a, R b) { return _mm256_add_pd(a, b); }
    static R sub(R a, R b) { return _mm256_sub_pd(a, b); }
    static R mul(R a, R b) { return _mm256_mul_pd(a, b); }
    static R div(R a, R b) { return _mm256_div_pd(a, b); }
    static R sqrt(R a) { return _mm256_sqrt_pd(a); }
    static R neg(R a) { return _mm256_xor_pd(a, _mm256_set1_pd(-0.0)); }   // a sign flip, as the scalar negation
    static R abs(R a) { return _mm256_andnot_pd(_mm256_set1_pd(-0.0), a); }
    template <int P>
    static M cmp(R a, R b) { return _mm256_cmp_pd(a, b, P); }
    static R sel(M m, R a, R b) { return _mm256_blendv_pd(b, a, m); }
    static M mand(M a, M b) { return _mm256_and_pd(a, b); }
    static M mor(M a, M b) { return _mm256_or_pd(a, b); }
    static M mnot(M a) { return _mm256_xor_pd(a, _mm256_castsi256_pd(_mm256_set1_epi64x(-1))); }
    static bool none(M a) { return _mm256_movemask_pd(a) == 0; }   // no lane set
};
// vectors of four pairs a call: the kernel's share of the force pass on goaf_settled (1 thread,
// perf) was 19.3 % with one, 17.1 % with two, 18.3 % with four (more spills)
constexpr int kWide = 2;

#if defined(__AVX512F__) && defined(__AVX512DQ__) && !defined(SEEPDEM_NO_WIDE512_BATCH)
#define SEEPDEM_WIDE512_BATCH 1
struct Avx512 {   // eight doubles; the mask a bit per lane
    using R = __m512d;
    using M = __mmask8;
    static constexpr int width = 8;
    static R set1(double s) { return _mm512_set1_pd(s); }
    static R load(const double* p) { return _mm512_loadu_pd(p); }
    static void store(double* p, R a) { _mm512_storeu_pd(p, a); }
    static R add(R a, R b) { return _mm512_add_pd(a, b); }
    static R sub(R a, R b) { return _mm512_sub_pd(a, b); }
    static R mul(R a, R b) { return _mm512_mul_pd(a, b); }
    static R div(R a, R b) { return _mm512_div_pd(a, b); }
    static R sqrt(R a) { return _mm512_sqrt_pd(a); }
    static R neg(R a) { return _mm512_xor_pd(a, _mm512_set1_pd(-0.0)); }
    static R abs(R a) { return _mm512_andnot_pd(_mm512_set1_pd(-0.0), a); }
    template <int P>
    static M cmp(R a, R b) { return _mm512_cmp_pd_mask(a, b, P); }
    static R sel(M m, R a, R b) { return _mm512_mask_blend_pd(m, b, a); }
    static M mand(M a, M b) { return static_cast<M>(a & b); }
    static M mor(M a, M b) { return static_cast<M>(a | b); }
    static M mnot(M a) { return static_cast<M>(~a); }
    static bool none(M a) { return a == 0; }   // no lane set
};
// (the same two vectors a call: the kernel's chain of divisions and square roots)
constexpr int kWide512 = 2;
#endif

// Wide<T, K>: K registers T of pairs side by side, every operation issued for the K of them
template <class T, int K>
struct Wide {
    typename T::R v[K];
    Wide() = default;
    explicit Wide(double s) {
        for (int k = 0; k < K; ++k) v[k] = T::set1(s);
    }
    static Wide load(const double* p) {
        Wide r;
        for (int k = 0; k < K; ++k) r.v[k] = T::load(p + T::width * k);
        return r;
    }
};
template <class T, int K>
struct WideMask {
    typename T::M v[K];
};
// (r, of the function's type, from an expression of k: the registers one by one)
#define SEEPDEM_WIDE_MAP(...)                                                                      \
    for (int k = 0; k < K; ++k) r.v[k] = __VA_ARGS__;                                              \
    return r;
#define SEEPDEM_WIDE_OP(op, fn)                                                                    \
    template <class T, int K>                                                                      \
    SEEPDEM_INLINE Wide<T, K> operator op(const Wide<T, K>& a, const Wide<T, K>& b) {             \
        Wide<T, K> r; SEEPDEM_WIDE_MAP(T::fn(a.v[k], b.v[k]))                                        \
    }                                                                                              \
    template <class T, int K>                                                                      \
    SEEPDEM_INLINE Wide<T, K> operator op(double a, const Wide<T, K>& b) { return Wide<T, K>(a) op b; } \
    template <class T, int K>                                                                      \
    SEEPDEM_INLINE Wide<T, K> operator op(const Wide<T, K>& a, double b) { return a op Wide<T, K>(b); }
SEEPDEM_WIDE_OP(+, add)
SEEPDEM_WIDE_OP(-, sub)
SEEPDEM_WIDE_OP(*, mul)
SEEPDEM_WIDE_OP(/, div)
#undef SEEPDEM_WIDE_OP
template <class T, int K>
SEEPDEM_INLINE Wide<T, K> operator-(const Wide<T, K>& a) { Wide<T, K> r; SEEPDEM_WIDE_MAP(T::neg(a.v[k])) }
template <class T, int K>
SEEPDEM_INLINE Wide<T, K> vsqrt(const Wide<T, K>& a) { Wide<T, K> r; SEEPDEM_WIDE_MAP(T::sqrt(a.v[k])) }
template <class T, int K>
SEEPDEM_INLINE Wide<T, K> vabs(const Wide<T, K>& a) { Wide<T, K> r; SEEPDEM_WIDE_MAP(T::abs(a.v[k])) }
#define SEEPDEM_WIDE_CMP(name, pred)                                                               \
    template <class T, int K>                                                                      \
    SEEPDEM_INLINE WideMask<T, K> name(const Wide<T, K>& a, const Wide<T, K>& b) {                \
        WideMask<T, K> r; SEEPDEM_WIDE_MAP(T::template cmp<pred>(a.v[k], b.v[k]))                    \
    }                                                                                              \
    template <class T, int K>                                                                      \
    SEEPDEM_INLINE WideMask<T, K> name(const Wide<T, K>& a, double b) { return name(a, Wide<T, K>(b)); }
SEEPDEM_WIDE_CMP(lt, _CMP_LT_OQ)
SEEPDEM_WIDE_CMP(gt, _CMP_GT_OQ)
SEEPDEM_WIDE_CMP(eq, _CMP_EQ_OQ)
SEEPDEM_WIDE_CMP(ne, _CMP_NEQ_UQ)
#undef SEEPDEM_WIDE_CMP
template <class T, int K>
SEEPDEM_INLINE Wide<T, K> sel(const WideMask<T, K>& m, const Wide<T, K>& a, const Wide<T, K>& b) {
    Wide<T, K> r; SEEPDEM_WIDE_MAP(T::sel(m.v[k], a.v[k], b.v[k]))
}
template <class T, int K>
SEEPDEM_INLINE Wide<T, K> sel(const WideMask<T, K>& m, const Wide<T, K>& a, double b) { return sel(m, a, Wide<T, K>(b)); }
template <class T, int K>
SEEPDEM_INLINE Wide<T, K> sel(const WideMask<T, K>& m, double a, const Wide<T, K>& b) { return sel(m, Wide<T, K>(a), b); }
template <class T, int K>
SEEPDEM_INLINE Wide<T, K> sel(const WideMask<T, K>& m, double a, double b) { return sel(m, Wide<T, K>(a), Wide<T, K>(b)); }
template <class T, int K>
SEEPDEM_INLINE WideMask<T, K> mand(const WideMask<T, K>& a, const WideMask<T, K>& b) {
    WideMask<T, K> r; SEEPDEM_WIDE_MAP(T::mand(a.v[k], b.v[k]))
}
template <class T, int K>
SEEPDEM_INLINE WideMask<T, K> mor(const WideMask<T, K>& a, const WideMask<T, K>& b) {
    WideMask<T, K> r; SEEPDEM_WIDE_MAP(T::mor(a.v[k], b.v[k]))
}
template <class T, int K>
SEEPDEM_INLINE WideMask<T, K> mnot(const WideMask<T, K>& a) { WideMask<T, K> r; SEEPDEM_WIDE_MAP(T::mnot(a.v[k])) }
#undef SEEPDEM_WIDE_MAP
template <class T, int K>
SEEPDEM_INLINE bool none(const WideMask<T, K>& a) {   // no lane of the K registers set
    bool r = true;
    for (int k = 0; k < K; ++k) r = r && T::none(a.v[k]);
    return r;
}
template <class T, int K>
SEEPDEM_INLINE void st(double* p, const Wide<T, K>& a) {
    for (int k = 0; k < K; ++k) T::store(p + T::width * k, a.v[k]);
}
#endif

// limit_vector, branch-free per lane: (x, y, z) scaled to length `limit` when longer; returns
// whether it was.  The registers of Wide<T, K> skip the scaling's division and square root when no lane of
// theirs is over the limit (the selects would keep every lane as it is: the same numbers).  In a
// settled bed most pairs stick.  Groups of 16 consecutive contacts after 1,000 steps with no lane
// at the limit: mono_settled 70 % of the shear springs (linear), with rrlinear 87 % of the
// springs and 75 % of the rolling moments; goaf_settled (wider graded) 5 %, 14 % and 2 %.  Of a
// pair's six divisions and square roots (nine with rolling resistance) that spares two (four).
// Measured on mono_settled, in-process alternation: 1.5-3 % more particle-steps/s; perf put
// 10-13 % fewer samples on the kernel (rrlinear, 1 thread).  (The scalar instance, the loop over
// a batch's last lanes that the compiler vectorises, keeps no branch.)
template <class V>
SEEPDEM_INLINE auto limit_lane(V& x, V& y, V& z, const V& limit) {
    const V s2 = x * x + y * y + z * z;
    const auto slip = gt(s2, limit * limit);
    if constexpr (!std::is_same_v<V, double>) {
        if (none(slip)) return slip;
    }
    const V ls = limit / vsqrt(sel(gt(s2, 0.0), s2, 1.0));
    x = sel(slip, ls * x, x);
    y = sel(slip, ls * y, y);
    z = sel(slip, ls * z, z);
    return slip;
}

// the model's constants (linear_stiffness, the dashpots of evaluate_contact, the bond), copied:
// read through the model, they would be reloaded after every store to the batch (which could
// alias them)
struct BatchConsts {
    double pkn, pks, emod, kratio, beta_n, beta_s, fric;
    bool notens;
    double rfric, pbr, pbkn, pbks, pbten, pbcoh, pbtanfa, pbmcf;
    double mcoef;   // ContactBatch::mcoef
    BatchConsts(const ContactParams& pm, double mc)
        : pkn(pm.kn), pks(pm.ks), emod(pm.emod), kratio(pm.kratio), beta_n(pm.beta_n), beta_s(pm.beta_s),
          fric(pm.fric), notens(pm.no_tension != 0), rfric(pm.rfric), pbr(pm.pb_radmult), pbkn(pm.pb_kn),
          pbks(pm.pb_ks), pbten(pm.pb_ten), pbcoh(pm.pb_coh), pbtanfa(pm.pb_tanfa), pbmcf(pm.pb_mcf), mcoef(mc) {}
};

// Lanes p .. of b (one, or T::width K for Wide<T, K>).  Roll: the model has rrlinear rolling
// resistance; Bond: a parallel bond on the lanes with hasb; Wall: ball-wall lanes
// (ContactBatch::ov: the normal and overlap given, body 2 without radius, mass or spin, the
// stiffness and the elastic force out; never with Bond).  Mod: the stiffnesses come from
// the modulus (from_modulus); Dash: the dashpots there are (0: none, 1: the normal one, 2:
// any; viscous, batch_for).  Compiled once per case, as the compiler would not unswitch them:
// it computed both sides and selected one, two divisions and a square root a lane (of five
// and five) spent on a stiffness and a dashpot that the model does not have.
template <class V, bool Roll, bool Bond, bool Mod, int Dash, bool R3, bool Wall>
SEEPDEM_INLINE void lanes(ContactBatch& b, int p, const BatchConsts& c, double dt) {
    static_assert(!(Wall && Bond), "a wall lane has no bond");
    const auto L = [p](const double* a) { return ldv<V>(a + p); };
    // --- geometry (ball_pair_geom; a wall's as ball_wall_geom: vrel = v1 - cr1 (w1 x n) - v_wall) ---
    const V r1 = L(b.r1);
    V r2, nx, ny, nz, ov, cr2, w2x, w2y, w2z;
    const V w1x = L(b.w1x), w1y = L(b.w1y), w1z = L(b.w1z);
    if constexpr (Wall) {
        nx = L(b.dx); ny = L(b.dy); nz = L(b.dz);
        ov = L(b.ov);
    } else {
        const V dx = L(b.dx), dy = L(b.dy), dz = L(b.dz);
        r2 = L(b.r2);
        const V dist = vsqrt(dx * dx + dy * dy + dz * dz);
        const V inv = 1.0 / dist;
        nx = inv * dx; ny = inv * dy; nz = inv * dz;
        ov = r1 + r2 - dist;
    }
    const V cr1 = r1 - 0.5 * ov;
    V vrx, vry, vrz;
    if constexpr (Wall) {   // (vx: the ball's velocity, w2: the wall's)
        const V qx = w1y * nz - w1z * ny, qy = w1z * nx - w1x * nz, qz = w1x * ny - w1y * nx;
        vrx = (L(b.vx) - cr1 * qx) - L(b.w2x);
        vry = (L(b.vy) - cr1 * qy) - L(b.w2y);
        vrz = (L(b.vz) - cr1 * qz) - L(b.w2z);
    } else {
        cr2 = r2 - 0.5 * ov;
        w2x = L(b.w2x); w2y = L(b.w2y); w2z = L(b.w2z);
        const V ax = cr1 * w1x + cr2 * w2x;
        const V ay = cr1 * w1y + cr2 * w2y;
        const V az = cr1 * w1z + cr2 * w2z;
        vrx = L(b.vx) - (ay * nz - az * ny);
        vry = L(b.vy) - (az * nx - ax * nz);
        vrz = L(b.vz) - (ax * ny - ay * nx);
    }
    // --- normal spring and dashpots ---
    const V vn = vrx * nx + vry * ny + vrz * nz;
    const V vtx = vrx - vn * nx, vty = vry - vn * ny, vtz = vrz - vn * nz;
    V kn = splat<V>(c.pkn), ks = splat<V>(c.pks);
    if constexpr (Mod) {
        if constexpr (Wall) {
            kn = kPi * r1 * r1 * c.emod / r1;   // (linear_stiffness: r2 <= 0)
        } else {
            const V rmin = sel(lt(r1, r2), r1, r2);
            kn = kPi * rmin * rmin * c.emod / (r1 + r2);
        }
        ks = kn / c.kratio;
    }
    const V fn_el = kn * ov;
    V cn = splat<V>(0.0), cs = splat<V>(0.0);
    // The tests of the model below are the same for every lane.  One lane (double) at a time
    // they are selects, not branches: the loop over the lanes stays one the compiler vectorises
    // (with branches in it, the portable build's ran scalar: +11 % instructions).
    constexpr bool one = std::is_same_v<V, double>;
    // (batch_for: Dash 1 has beta_n > 0; Dash 2 has beta_s > 0 and any beta_n)
    constexpr bool ds = Dash >= 2;
    const bool dn = Dash == 1 || (Dash == 2 && c.beta_n > 0.0);
    if constexpr (Dash >= 1) {
        V mc;
        if constexpr (Wall) {   // (evaluate_contact: m2 <= 0)
            if constexpr (R3) mc = c.mcoef * (r1 * r1 * r1);
            else mc = L(b.m1);
        } else {
            V m1, m2;
            if constexpr (R3) {   // (ContactBatch::mass_r3: the product of Particles::Masses, the same masses)
                m1 = c.mcoef * (r1 * r1 * r1);
                m2 = c.mcoef * (r2 * r2 * r2);
            } else {
                m1 = L(b.m1);
                m2 = L(b.m2);
            }
            mc = m1 * m2 / (m1 + m2);
        }
        if constexpr (one) cn = dn ? 2.0 * c.beta_n * vsqrt(mc * kn) : 0.0;
        else if (dn) cn = 2.0 * c.beta_n * vsqrt(mc * kn);
        if constexpr (ds) cs = 2.0 * c.beta_s * vsqrt(mc * ks);
    }
    V fn = fn_el - cn * vn;
    if constexpr (one) fn = (c.notens && fn < 0.0) ? 0.0 : fn;
    else if (c.notens) fn = sel(lt(fn, 0.0), 0.0, fn);
    // --- shear spring: turned into the contact plane (magnitude kept), incremented, slip ---
    const V hx = L(b.hx), hy = L(b.hy), hz = L(b.hz);
    const V h2 = hx * hx + hy * hy + hz * hz;
    const V hn = hx * nx + hy * ny + hz * nz;
    const V qx = hx - hn * nx, qy = hy - hn * ny, qz = hz - hn * nz;
    const V q2 = qx * qx + qy * qy + qz * qz;
    const auto qpos = gt(q2, 0.0);
    const V sc = vsqrt(h2 / sel(qpos, q2, 1.0));
    const auto keep = eq(h2, 0.0);          // a zero spring stays as it is
    const auto turn = mand(mnot(keep), qpos);  // else it is the (zero) projection
    const V rx = sel(keep, hx, sel(turn, sc * qx, qx));
    const V ry = sel(keep, hy, sel(turn, sc * qy, qy));
    const V rz = sel(keep, hz, sel(turn, sc * qz, qz));
    const V kdt = ks * dt;
    V sx = rx - kdt * vtx, sy = ry - kdt * vty, sz = rz - kdt * vtz;
    const V fn_pos = sel(gt(fn_el, 0.0), fn_el, 0.0);
    const auto slip = limit_lane(sx, sy, sz, c.fric * fn_pos);
    st(b.hx + p, sx);
    st(b.hy + p, sy);
    st(b.hz + p, sz);
    V fsx = sx, fsy = sy, fsz = sz;
    if constexpr (ds) {
        const auto dash = mand(gt(cs, 0.0), mnot(slip));
        fsx = sel(dash, sx - cs * vtx, sx);
        fsy = sel(dash, sy - cs * vty, sy);
        fsz = sel(dash, sz - cs * vtz, sz);
    }
    // --- force on ball 1 and the moments of the shear force ---
    const V cx = ny * fsz - nz * fsy, cy = nz * fsx - nx * fsz, cz = nx * fsy - ny * fsx;
    V t1x = -cr1 * cx, t1y = -cr1 * cy, t1z = -cr1 * cz;
    V t2x, t2y, t2z;
    if constexpr (Wall) {   // (a wall's lever arm is zero: -0 cx, as evaluate_contact's -cr2 (n x fs))
        t2x = -0.0 * cx; t2y = -0.0 * cy; t2z = -0.0 * cz;
    } else {
        t2x = -cr2 * cx; t2y = -cr2 * cy; t2z = -cr2 * cz;
    }
    if constexpr (Roll) {
        // rrlinear: Mr <- P (Mr - kr dt w_rel), kr = ks R^2, |Mr| <= mu_r R fn_el (a wall's R: r1)
        V reff, wrx, wry, wrz;
        if constexpr (Wall) {
            reff = r1;
            wrx = w1x; wry = w1y; wrz = w1z;
        } else {
            reff = r1 * r2 / (r1 + r2);
            wrx = w1x - w2x; wry = w1y - w2y; wrz = w1z - w2z;
        }
        const V rlimit = c.rfric * reff * fn_pos;
        const V kr = ks * reff * reff;
        const V krdt = kr * dt;
        const V ux = L(b.mx) - krdt * wrx;
        const V uy = L(b.my) - krdt * wry;
        const V uz = L(b.mz) - krdt * wrz;
        const V un = ux * nx + uy * ny + uz * nz;
        V mx = ux - un * nx, my = uy - un * ny, mz = uz - un * nz;
        limit_lane(mx, my, mz, rlimit);
        st(b.mx + p, mx);
        st(b.my + p, my);
        st(b.mz + p, mz);
        t1x = t1x + mx; t1y = t1y + my; t1z = t1z + mz;
        t2x = t2x - mx; t2y = t2y - my; t2z = t2z - mz;
    }
    if constexpr (!Bond) {
        st(b.fx + p, fn * nx + fsx);
        st(b.fy + p, fn * ny + fsy);
        st(b.fz + p, fn * nz + fsz);
        if constexpr (Wall) {
            st(b.kn + p, kn);
            st(b.fne + p, fn_el);
        }
    } else {
        // --- the parallel bond (parallel_bond_part, update path, branch-free) ---
        const V rb = c.pbr * sel(lt(r1, r2), r1, r2);
        const V rb2 = rb * rb;
        const V area = kPi * rb2;
        const V kna = c.pbkn * area, ksa = c.pbks * area;
        const V kn_dt = kna * dt, ks_dt = ksa * dt;
        const V sfn = L(b.bs[kPBFn]) + kn_dt * vn;
        const V usx = L(b.bs[kPBFs]) - ks_dt * vrx;
        const V usy = L(b.bs[kPBFs + 1]) - ks_dt * vry;
        const V usz = L(b.bs[kPBFs + 2]) - ks_dt * vrz;
        const V usn = usx * nx + usy * ny + usz * nz;
        const V sfx = usx - usn * nx, sfy = usy - usn * ny, sfz = usz - usn * nz;
        const V wrx = w1x - w2x, wry = w1y - w2y, wrz = w1z - w2z;
        const V smt = L(b.bs[kPBMt]) - (0.5 * rb2 * ks_dt) * (wrx * nx + wry * ny + wrz * nz);
        const V kb = 0.25 * rb2 * kn_dt;
        const V ubx = L(b.bs[kPBMb]) - kb * wrx;
        const V uby = L(b.bs[kPBMb + 1]) - kb * wry;
        const V ubz = L(b.bs[kPBMb + 2]) - kb * wrz;
        const V ubn = ubx * nx + uby * ny + ubz * nz;
        const V smx = ubx - ubn * nx, smy = uby - ubn * ny, smz = ubz - ubn * nz;
        // the strengths, multiplied through by A rb, compared squared (parallel_bond_part)
        const V arb = area * rb;
        const double bend = 4.0 * c.pbmcf;
        const V twist = 2.0 * c.pbmcf * vabs(smt);
        const V rest1 = c.pbten * arb - sfn * rb;
        // (bitwise, not short-circuit operators: no control flow in the loop)
        const auto e1 = mor(lt(rest1, 0.0), gt(bend * bend * (smx * smx + smy * smy + smz * smz), rest1 * rest1));
        const V rest2 = (c.pbcoh * arb - sfn * rb * c.pbtanfa) - twist;
        const auto e2 = mor(lt(rest2, 0.0), gt(rb2 * (sfx * sfx + sfy * sfy + sfz * sfz), rest2 * rest2));
        const auto hb = ne(L(b.hasb), 0.0);
        const auto brk = mor(e1, e2);
        const V mode = sel(e1, 1.0, 2.0);
        st(b.broke + p, sel(mand(hb, brk), mode, 0.0));
        st(b.bs[kPBFn] + p, sel(brk, 0.0, sfn));
        st(b.bs[kPBFs] + p, sel(brk, 0.0, sfx));
        st(b.bs[kPBFs + 1] + p, sel(brk, 0.0, sfy));
        st(b.bs[kPBFs + 2] + p, sel(brk, 0.0, sfz));
        st(b.bs[kPBMt] + p, sel(brk, 0.0, smt));
        st(b.bs[kPBMb] + p, sel(brk, 0.0, smx));
        st(b.bs[kPBMb + 1] + p, sel(brk, 0.0, smy));
        st(b.bs[kPBMb + 2] + p, sel(brk, 0.0, smz));
        // the bond's parts (none when broken or absent) and the contact's (none in a gap)
        const auto live = mand(hb, mnot(brk));
        const V pfn = sel(live, -sfn, 0.0);
        const V pfx = sel(live, sfx, 0.0), pfy = sel(live, sfy, 0.0), pfz = sel(live, sfz, 0.0);
        const V pmx = sel(live, smt * nx + smx, 0.0);
        const V pmy = sel(live, smt * ny + smy, 0.0);
        const V pmz = sel(live, smt * nz + smz, 0.0);
        const auto tch = ne(L(b.touch), 0.0);
        const V cfn = sel(tch, fn, 0.0);
        const V cfx = sel(tch, fsx, 0.0), cfy = sel(tch, fsy, 0.0), cfz = sel(tch, fsz, 0.0);
        if constexpr (!Roll) {
            // as the force pass: one lever-arm product for both shear forces
            const V ftx = cfx + pfx, fty = cfy + pfy, ftz = cfz + pfz;
            const V fnt = cfn + pfn;
            st(b.fx + p, fnt * nx + ftx);
            st(b.fy + p, fnt * ny + fty);
            st(b.fz + p, fnt * nz + ftz);
            const V ux = ny * ftz - nz * fty, uy = nz * ftx - nx * ftz, uz = nx * fty - ny * ftx;
            t1x = pmx - cr1 * ux; t1y = pmy - cr1 * uy; t1z = pmz - cr1 * uz;
            t2x = -(cr2 * ux) - pmx; t2y = -(cr2 * uy) - pmy; t2z = -(cr2 * uz) - pmz;
        } else {
            // the contact (with its rolling moment), then the bond added
            st(b.fx + p, (cfn * nx + cfx) + (pfn * nx + pfx));
            st(b.fy + p, (cfn * ny + cfy) + (pfn * ny + pfy));
            st(b.fz + p, (cfn * nz + cfz) + (pfn * nz + pfz));
            const V ux = ny * pfz - nz * pfy, uy = nz * pfx - nx * pfz, uz = nx * pfy - ny * pfx;
            t1x = sel(tch, t1x, 0.0) + (pmx - cr1 * ux);
            t1y = sel(tch, t1y, 0.0) + (pmy - cr1 * uy);
            t1z = sel(tch, t1z, 0.0) + (pmz - cr1 * uz);
            t2x = sel(tch, t2x, 0.0) + (-(cr2 * ux) - pmx);
            t2y = sel(tch, t2y, 0.0) + (-(cr2 * uy) - pmy);
            t2z = sel(tch, t2z, 0.0) + (-(cr2 * uz) - pmz);
        }
    }
    st(b.t1x + p, t1x);
    st(b.t1y + p, t1y);
    st(b.t1z + p, t1z);
    st(b.t2x + p, t2x);
    st(b.t2y + p, t2y);
    st(b.t2z + p, t2z);
}

// Lanes [0, n) of b: in Wide<Avx512, kWide512> calls while 8 kWide512 lanes remain (width
// permitting), then in Wide<Avx, kWide> calls while 4 kWide remain, the rest one at a time
// (a loop the compiler vectorises).
template <bool Roll, bool Bond, bool Mod, int Dash, bool Wall>
void batch_loop(ContactBatch& b, int n, const ContactParams& pm, double dt, int width) {
    const BatchConsts c(pm, b.mcoef);
    // (R3, ContactBatch::mass_r3: an instance of its own, as a select on it made control flow
    // that stopped the vectoriser; bonded batches never have it)
    const auto run = [&](auto r3) {
        constexpr bool R3 = decltype(r3)::value;
        int p = 0;
#if defined(SEEPDEM_WIDE512_BATCH)
        if (width >= 8 * kWide512)
            for (; p + 8 * kWide512 <= n; p += 8 * kWide512) lanes<Wide<Avx512, kWide512>, Roll, Bond, Mod, Dash, R3, Wall>(b, p, c, dt);
#endif
#if defined(SEEPDEM_WIDE_BATCH)
        if (width >= 4 * kWide)
            for (; p + 4 * kWide <= n; p += 4 * kWide) lanes<Wide<Avx, kWide>, Roll, Bond, Mod, Dash, R3, Wall>(b, p, c, dt);
#endif
        for (; p < n; ++p) lanes<double, Roll, Bond, Mod, Dash, R3, Wall>(b, p, c, dt);
    };
    if constexpr (!Bond && Dash >= 1) {
        if (b.mass_r3) {
            run(std::true_type{});
            return;
        }
    }
    run(std::false_type{});
}

}  // namespace

// the instance of batch_loop for the model's stiffness and dashpots (see there)
template <bool Roll, bool Bond, bool Wall = false>
void batch_for(ContactBatch& b, int n, const ContactParams& pm, double dt, int width) {
    const bool visc = pm.damping == kDampViscous;
    const int dash = !visc ? 0 : (pm.beta_s > 0.0 ? 2 : (pm.beta_n > 0.0 ? 1 : 0));
    if (pm.from_modulus != 0) {
        if (dash == 0) batch_loop<Roll, Bond, true, 0, Wall>(b, n, pm, dt, width);
        else if (dash == 1) batch_loop<Roll, Bond, true, 1, Wall>(b, n, pm, dt, width);
        else batch_loop<Roll, Bond, true, 2, Wall>(b, n, pm, dt, width);
    } else {
        if (dash == 0) batch_loop<Roll, Bond, false, 0, Wall>(b, n, pm, dt, width);
        else if (dash == 1) batch_loop<Roll, Bond, false, 1, Wall>(b, n, pm, dt, width);
        else batch_loop<Roll, Bond, false, 2, Wall>(b, n, pm, dt, width);
    }
}

int batch_lanes_max() {
#if defined(SEEPDEM_WIDE512_BATCH)
    return 8 * kWide512;
#elif defined(SEEPDEM_WIDE_BATCH)
    return 4 * kWide;
#else
    return 1;
#endif
}

template <bool Rolling>
void plain_contact_batch(ContactBatch& b, int n, const ContactParams& pm, double dt, int lanes) {
    if (Rolling && pm.rolling == kRollRRLinear) batch_for<true, false>(b, n, pm, dt, lanes);
    else batch_for<false, false>(b, n, pm, dt, lanes);
}

template <bool Rolling>
void bonded_contact_batch(ContactBatch& b, int n, const ContactParams& pm, double dt, int lanes) {
    if (Rolling && pm.rolling == kRollRRLinear) batch_for<true, true>(b, n, pm, dt, lanes);
    else batch_for<false, true>(b, n, pm, dt, lanes);
}

template <bool Rolling>
void wall_contact_batch(ContactBatch& b, int n, const ContactParams& pm, double dt, int lanes) {
    if (Rolling && pm.rolling == kRollRRLinear) batch_for<true, false, true>(b, n, pm, dt, lanes);
    else batch_for<false, false, true>(b, n, pm, dt, lanes);
}

template void plain_contact_batch<false>(ContactBatch&, int, const ContactParams&, double, int);
template void plain_contact_batch<true>(ContactBatch&, int, const ContactParams&, double, int);
template void bonded_contact_batch<false>(ContactBatch&, int, const ContactParams&, double, int);
template void bonded_contact_batch<true>(ContactBatch&, int, const ContactParams&, double, int);
template void wall_contact_batch<false>(ContactBatch&, int, const ContactParams&, double, int);
template void wall_contact_batch<true>(ContactBatch&, int, const ContactParams&, double, int);

}  // namespace seepdem
