// Evaluation of a composed contact (contact/params.hpp) between ball 1 and body 2 (a ball
// or a wall), as a stateless function of the geometry, the parameters and the history.
//
// Slot order: bond state -> normal (linear | hertz) -> damping (viscous ratio | Tsuji from
// restitution) -> cohesion (sjkr) -> tangential (linear | mindlin, Coulomb slip; held
// without slip by an intact contact bond) -> rolling (rrlinear | epsd) -> twisting
// (Coulomb-limited spring).  A parallel bond acts in parallel with the contact and has its
// own state and its own kernel (evaluate_parallel_bond), run over the engine's bond list.
// Equations: METHOD.md and the notes below.
#pragma once

#include <cfloat>
#include <cmath>

#include "../common.hpp"
#include "params.hpp"

namespace seepdem {

struct ContactGeom {
    Vec3 n;          // unit normal from body 2 to ball 1
    double overlap;  // r1 + r2 - distance (> 0 touching; <= 0 only for a bonded pair)
    double r1, r2;   // radii [m]; r2 <= 0 marks a wall
    double m1, m2;   // masses [kg]; m2 <= 0 marks a wall
    double cr1, cr2; // lever arms from the centres to the contact point [m]
    Vec3 vrel;       // velocity of ball 1's contact point relative to body 2's [m/s]
    Vec3 wrel;       // angular velocity of ball 1 minus body 2's [rad/s]
    double lscale;   // the length the overlap is a difference of (its round-off's scale, at_limit) [m]
};

// Geometry of a ball-ball pair from the centre offset d = x1 - x2 (|d| = dist).
SEEPDEM_HD ContactGeom ball_pair_geom(Vec3 d, double dist, double r1, double r2, double m1, double m2, Vec3 v1,
                                      Vec3 v2, Vec3 w1, Vec3 w2) {
    ContactGeom g;
    g.n = (1.0 / dist) * d;
    g.overlap = r1 + r2 - dist;
    g.r1 = r1; g.r2 = r2; g.m1 = m1; g.m2 = m2;
    g.cr1 = r1 - 0.5 * g.overlap;
    g.cr2 = r2 - 0.5 * g.overlap;
    g.vrel = v1 - v2 - cross(g.cr1 * w1 + g.cr2 * w2, g.n);
    g.wrel = w1 - w2;
    g.lscale = r1 + r2;   // overlap = r1 + r2 - |d|
    return g;
}

// Geometry of a ball-wall contact, given the normal and overlap from wall_contact; lscale:
// the lengths the overlap came from (wall_contact's distance is one of offsets from the
// wall's point, |x - wall.pos|, or of a cylinder's radius).
SEEPDEM_HD ContactGeom ball_wall_geom(Vec3 n, double overlap, double r1, double m1, Vec3 v1, Vec3 w1, Vec3 vwall,
                                      double lscale) {
    ContactGeom g;
    g.n = n;
    g.overlap = overlap;
    g.r1 = r1; g.r2 = 0.0; g.m1 = m1; g.m2 = 0.0;
    g.cr1 = r1 - 0.5 * overlap;
    g.cr2 = 0.0;
    g.vrel = v1 - g.cr1 * cross(w1, n) - vwall;
    g.wrel = w1;
    g.lscale = r1 + lscale;
    return g;
}

struct ContactResult {
    Vec3 f{0, 0, 0};    // total force on ball 1 [N]
    Vec3 t1{0, 0, 0};   // moment on ball 1 about its centre [N m]
    Vec3 t2{0, 0, 0};   // moment on body 2 about its centre [N m]
    Vec3 fs{0, 0, 0};   // tangential contact force on ball 1 (spring + dashpot) [N]
    double fn = 0.0;    // normal contact force, compression positive (elastic + damping - cohesion) [N]
    double fn_el = 0.0; // its elastic part [N]
    double kn = 0.0;    // normal (tangent) stiffness [N/m]
    double ks = 0.0;    // shear stiffness [N/m]
    int broke = 0;      // 1: a bond broke in tension this step, 2: in shear
};

// Normal and shear stiffness of the linear model for radii r1, r2 (r2 <= 0: a wall).
SEEPDEM_HD void linear_stiffness(const ContactParams& p, double r1, double r2, double& kn, double& ks) {
    if (p.from_modulus) {
        const double rmin = r2 > 0.0 ? (r1 < r2 ? r1 : r2) : r1;
        const double len = r2 > 0.0 ? r1 + r2 : r1;
        kn = kPi * rmin * rmin * p.emod / len;
        ks = kn / p.kratio;
    } else {
        kn = p.kn;
        ks = p.ks;
    }
}

SEEPDEM_HD double effective_radius(double r1, double r2) { return r2 > 0.0 ? r1 * r2 / (r1 + r2) : r1; }

// Hertz-Mindlin effective moduli of the pair (mixed from the two bodies' E, nu in Python).
SEEPDEM_HD double hertz_estar(const ContactParams& p) { return p.estar; }
SEEPDEM_HD double mindlin_gstar(const ContactParams& p) { return p.gstar; }

// Stiffnesses at an overlap (tangent stiffness for Hertz), used by the time-step estimate.
SEEPDEM_HD void contact_stiffness(const ContactParams& p, double r1, double r2, double overlap, double& kn,
                                  double& ks) {
    if (p.normal == kNormalHertz) {
        const double a = std::sqrt(effective_radius(r1, r2) * (overlap > 0.0 ? overlap : 0.0));
        kn = 2.0 * hertz_estar(p) * a;
        ks = p.tangential == kTanMindlin ? 8.0 * mindlin_gstar(p) * a : p.ks;
    } else {
        linear_stiffness(p, r1, r2, kn, ks);
        if (p.tangential == kTanMindlin) ks = 8.0 * mindlin_gstar(p) * std::sqrt(effective_radius(r1, r2) * (overlap > 0.0 ? overlap : 0.0));
    }
}

// Keep a stored vector in the plane normal to n, preserving its magnitude.
SEEPDEM_HD Vec3 rotate_into_plane(Vec3 h, Vec3 n) {
    const double h2 = norm2(h);
    if (h2 == 0.0) return h;
    Vec3 q = h - dot(h, n) * n;
    const double q2 = norm2(q);
    return q2 > 0.0 ? std::sqrt(h2 / q2) * q : q;
}

// Whether a stored spring of squared length h2 sits at its Coulomb limit, for a re-evaluation
// (update 0) that cannot know whether the step slipped: the step scaled a slipping spring to
// the limit, so it is at the limit to within the round-off of the limit itself.  The limit
// (mu fn_el, fn_el of the overlap) has the overlap's relative round-off, and the overlap is a
// difference: of a ball pair r1 + r2 - |d|, where a few ulp of r1 + r2 in |d|, which another
// code path (FMA or not, the batched kernel) may round otherwise, are a relative error of
// eps (r1 + r2) / overlap, 1e-12 at an overlap of 2e-4 (r1 + r2); of a wall likewise with the
// lengths of its distance (g.lscale).  The test allows 16 of those (Hertz: the limit goes as
// the overlap^1.5) and 1e-12 more; at most half the limit.
SEEPDEM_HD bool at_limit(double h2, double limit, const ContactGeom& g) {
    if (!(limit > 0.0) || !(g.overlap > 0.0)) return false;
    const double rel = 1e-12 + 16.0 * DBL_EPSILON * g.lscale / g.overlap;
    const double lo = limit * (1.0 - (rel < 0.5 ? rel : 0.5));
    return h2 >= lo * lo;
}

SEEPDEM_HD double limit_vector(Vec3& h, double limit, bool& slipped) {
    const double h2 = norm2(h);
    slipped = h2 > limit * limit;
    if (slipped) h = (limit / std::sqrt(h2)) * h;
    return h2;
}

// A contact bond that broke while its pair is apart leaves no contact: its history (every
// slot below the bond flag, which the break has cleared) goes back to zero.
SEEPDEM_HD void clear_broken_gap(double* hist) {
    for (int s = 0; s < kHistBond; ++s) hist[s] = 0.0;
}

// Instances of evaluate_contact: the engine runs the leanest one that covers every model of
// its table, with the unused slots compiled out.
enum KernelMode : int {
    kKernelPlain = 0,     // PFC linear: linear normal, viscous or no damping, linear shear spring
    kKernelRolling = 1,   // PFC rrlinear: the above + rrlinear rolling resistance
    kKernelGeneral = 2,   // every slot
};

SEEPDEM_HD int kernel_mode(const ContactParams& p) {
    // a parallel bond does not touch the contact kernel (it has its own)
    const bool plain = p.normal == kNormalLinear && p.damping != kDampTsuji && p.tangential == kTanLinear &&
                       p.twisting == kTwistNone && p.cohesion == kCohNone && p.bond != kBondContact;
    if (plain && p.rolling == kRollNone) return kKernelPlain;
    if (plain && p.rolling == kRollRRLinear) return kKernelRolling;
    return kKernelGeneral;
}

// Evaluate; update != 0 advances the history by one step of dt, otherwise it is only read
// (a re-evaluation of the same state).  hist has history_size(p) doubles.  Mode (KernelMode)
// must cover p: kernel_mode(p) <= Mode (the caller guarantees it).
template <int Mode = kKernelGeneral>
SEEPDEM_INLINE ContactResult evaluate_contact(const ContactParams& p, const ContactGeom& g, double* hist, double dt,
                                              int update) {
    constexpr bool General = Mode == kKernelGeneral;
    constexpr bool Rolling = Mode >= kKernelRolling;
    ContactResult out;
    const Vec3 n = g.n;
    const double ov = g.overlap;
    const bool touching = ov > 0.0;
    bool bonded = General && p.bond == kBondContact && hist[kHistBond] == 1.0;
    const double reff = Rolling ? effective_radius(g.r1, g.r2) : 0.0;
    const double mc = g.m2 > 0.0 ? g.m1 * g.m2 / (g.m1 + g.m2) : g.m1;
    const double vn = dot(g.vrel, n);
    const Vec3 vt = g.vrel - vn * n;

    // --- normal -------------------------------------------------------------------------
    double kn, ks, fn_el;
    double a_contact = 0.0;   // contact radius (hertzian estimate) [m]
    if (General && p.normal == kNormalHertz) {
        const double d = touching ? ov : 0.0;
        a_contact = std::sqrt(reff * d);
        const double es = hertz_estar(p);
        kn = 2.0 * es * a_contact;
        fn_el = 4.0 / 3.0 * es * a_contact * d;
        ks = p.tangential == kTanMindlin ? 8.0 * mindlin_gstar(p) * a_contact : p.ks;
    } else {
        linear_stiffness(p, g.r1, g.r2, kn, ks);
        const bool cbond = bonded && p.bond == kBondContact;
        fn_el = (touching || cbond) ? kn * ov : 0.0;   // tension only through a contact bond
        if (General && (p.tangential == kTanMindlin || p.twisting != kTwistNone)) {
            a_contact = touching ? std::sqrt(reff * ov) : 0.0;
            if (p.tangential == kTanMindlin) ks = 8.0 * mindlin_gstar(p) * a_contact;
        }
    }
    out.kn = kn;
    out.ks = ks;

    // a contact bond breaks in tension when its tensile force exceeds its strength
    if (General && bonded && p.bond == kBondContact && -fn_el > p.cb_tension) {
        bonded = false;
        out.broke = 1;
        if (update) hist[kHistBond] = 0.0;
        fn_el = touching ? fn_el : 0.0;
        if (!touching) {
            if (update) clear_broken_gap(hist);
            return out;
        }
    }
    const bool contact_active = touching || (bonded && p.bond == kBondContact);

    // --- damping ------------------------------------------------------------------------
    double cn = 0.0, cs = 0.0;
    if (contact_active) {
        if (p.damping == kDampViscous) {
            if (p.beta_n > 0.0) cn = 2.0 * p.beta_n * std::sqrt(mc * kn);
            if (p.beta_s > 0.0) cs = 2.0 * p.beta_s * std::sqrt(mc * ks);
        } else if (General && p.damping == kDampTsuji) {
            // LIGGGHTS hertz form: gamma = -2 sqrt(5/6) beta sqrt(S m*), beta = ln e / sqrt(ln^2 e + pi^2)
            const double le = std::log(p.restitution);
            const double beta = le / std::sqrt(le * le + kPi * kPi);
            cn = -2.0 * std::sqrt(5.0 / 6.0) * beta * std::sqrt(kn * mc);
            cs = -2.0 * std::sqrt(5.0 / 6.0) * beta * std::sqrt(ks * mc);
        }
    }
    double fn = fn_el - cn * vn;
    if (p.no_tension && !bonded && fn < 0.0) fn = 0.0;

    // --- cohesion (sjkr: cohesion energy density x contact area) ------------------------
    if (General && p.cohesion == kCohSJKR && touching) {
        double area;
        if (g.r2 > 0.0) {
            const double d = g.r1 + g.r2 - ov;
            const double r1 = g.r1, r2 = g.r2;
            area = 0.25 * kPi * ((d - r1 - r2) * (d + r1 - r2) * (d - r1 + r2) * (d + r1 + r2)) / (d * d);
            area = area < 0.0 ? -area : area;
        } else {
            area = kPi * (2.0 * g.r1 * ov - ov * ov);
        }
        fn -= p.ced * area;
    }

    // --- tangential ---------------------------------------------------------------------
    Vec3 hs{hist[kHistShear], hist[kHistShear + 1], hist[kHistShear + 2]};
    bool slip = false;
    if (contact_active) {
        const double limit = p.fric * (fn_el > 0.0 ? fn_el : 0.0);
        if (update) {
            hs = rotate_into_plane(hs, n) - (ks * dt) * vt;
            if (General && bonded && p.bond == kBondContact) {
                if (norm2(hs) > p.cb_shear * p.cb_shear) {
                    bonded = false;
                    out.broke = 2;
                    hist[kHistBond] = 0.0;
                    if (!touching) {
                        // a bonded gap: the contact is gone with the bond (its tension too, as
                        // when the bond breaks in tension; a re-evaluation sees no contact)
                        clear_broken_gap(hist);
                        return out;
                    }
                    // a plain contact from here on (after the cohesion term, which a contact
                    // bond never has: the Python model rejects the pair of slots)
                    if (p.no_tension && fn < 0.0) fn = 0.0;
                    limit_vector(hs, limit, slip);
                }
            } else {
                limit_vector(hs, limit, slip);
            }
            hist[kHistShear] = hs.x; hist[kHistShear + 1] = hs.y; hist[kHistShear + 2] = hs.z;
        } else {
            slip = !(bonded && p.bond == kBondContact) && at_limit(norm2(hs), limit, g);
        }
        out.fs = hs;
        if (cs > 0.0 && !slip) out.fs = out.fs - cs * vt;
    }
    out.fn = contact_active ? fn : 0.0;
    out.fn_el = contact_active ? fn_el : 0.0;
    Vec3 force = out.fn * n + out.fs;
    const Vec3 nxs = cross(n, out.fs);
    Vec3 t1 = -g.cr1 * nxs;
    Vec3 t2 = -g.cr2 * nxs;

    // --- rolling resistance ---------------------------------------------------------------
    if (Rolling && p.rolling != kRollNone && touching) {
        Vec3 mr{hist[kHistRoll], hist[kHistRoll + 1], hist[kHistRoll + 2]};
        const double limit = p.rfric * reff * (fn_el > 0.0 ? fn_el : 0.0);
        double kr;
        if (!General || p.rolling == kRollRRLinear) {
            kr = ks * reff * reff;                           // PFC rrlinear
        } else {
            kr = 2.25 * kn * p.rfric * p.rfric * reff * reff;  // epsd (Iwashita & Oda; Ai et al. 2011)
        }
        bool rslip = false;
        if (update) {
            // Mr <- P (Mr - kr dt w_rel), P the projection into the contact plane: the same as
            // P Mr - kr dt w_b with the bending rate w_b = P w_rel (twist not resisted), one
            // projection fewer.  No rescaling: the rotation of the plane in one step is second
            // order, and the moment is bounded by its limit anyway.
            const Vec3 u = mr - (kr * dt) * g.wrel;
            mr = u - dot(u, n) * n;
            limit_vector(mr, limit, rslip);
            hist[kHistRoll] = mr.x; hist[kHistRoll + 1] = mr.y; hist[kHistRoll + 2] = mr.z;
        } else {
            rslip = at_limit(norm2(mr), limit, g);
        }
        Vec3 mtot = mr;
        if (General && p.rolling == kRollEPSD && !rslip && p.rdamp > 0.0) {
            const Vec3 wb = g.wrel - dot(g.wrel, n) * n;   // relative bending rotation rate
            // viscous part: C_r = rdamp * 2 sqrt(I_r kr), I_r from both bodies' rolling inertia
            const double i1 = 1.4 * g.m1 * g.r1 * g.r1;
            const double ir = g.m2 > 0.0 ? 1.0 / (1.0 / i1 + 1.0 / (1.4 * g.m2 * g.r2 * g.r2)) : i1;
            mtot = mtot - (p.rdamp * 2.0 * std::sqrt(ir * kr)) * wb;
        }
        t1 = t1 + mtot;
        t2 = t2 - mtot;
    }

    // --- twisting -----------------------------------------------------------------------
    if (General && p.twisting != kTwistNone && touching) {
        const double wn = dot(g.wrel, n);
        const double kt = 0.5 * ks * a_contact * a_contact;   // Marshall (2009)
        double mt = hist[kHistTwist];
        const double limit = 2.0 / 3.0 * a_contact * p.tfric * (fn_el > 0.0 ? fn_el : 0.0);
        if (update) {
            mt -= kt * wn * dt;
            if (mt > limit) mt = limit;
            if (mt < -limit) mt = -limit;
            hist[kHistTwist] = mt;
        }
        t1 = t1 + mt * n;
        t2 = t2 - mt * n;
    }

    out.f = force;
    out.t1 = t1;
    out.t2 = t2;
    return out;
}

// Parallel bond (PFC linearpbond) between ball 1 and ball 2, in parallel with their contact:
// a cylinder of radius rb = lambda min(R1, R2) carrying normal and shear force and twisting
// and bending moment, incremented from the relative motion (g as for a contact; overlap < 0
// is a gap).  state has kPBState doubles.  update != 0 advances it by dt and tests the
// strengths: sigma = Fn/A + beta |Mb| rb / I > tensile strength breaks it in tension (1),
// tau = |Fs|/A + beta |Mt| rb / J > c - sigma_n tan(phi) in shear (2); a broken bond carries
// nothing.
//
// parallel_bond_part returns the bond's own parts: its normal force on ball 1 along n
// (compression +, so -Fn), its shear force on ball 1, and its moment on ball 1 besides the
// shear force's lever arm (Mt n + Mb; ball 2 gets minus that).  The force pass adds them to
// the pair's contact (one lever-arm product for both shear forces); evaluate_parallel_bond
// assembles them like a contact for the other callers.
struct BondPart {
    double fn = 0.0;    // normal force on ball 1 along n, compression positive (-Fn) [N]
    Vec3 fs{0, 0, 0};   // shear force on ball 1 [N]
    Vec3 m{0, 0, 0};    // twisting + bending moment on ball 1 [N m]
    double kn = 0.0;    // kn_b A [N/m]
    double ks = 0.0;    // ks_b A [N/m]
    int broke = 0;
};

SEEPDEM_INLINE BondPart parallel_bond_part(const ContactParams& p, const ContactGeom& g, double* state, double dt,
                                           int update) {
    BondPart out;
    const Vec3 n = g.n;
    const double rb = p.pb_radmult * (g.r1 < g.r2 ? g.r1 : g.r2);
    const double rb2 = rb * rb;
    const double area = kPi * rb2;
    const double kna = p.pb_kn * area, ksa = p.pb_ks * area;   // kn_b A, ks_b A
    double bfn = state[kPBFn];                 // tension positive
    Vec3 bfs{state[kPBFs], state[kPBFs + 1], state[kPBFs + 2]};
    double bmt = state[kPBMt];
    Vec3 bmb{state[kPBMb], state[kPBMb + 1], state[kPBMb + 2]};
    if (update) {
        // I = pi rb^4 / 4 = A rb^2 / 4 and J = 2 I: kn_b I = kn_b A rb^2 / 4, ks_b J = ks_b A rb^2 / 2
        const double kn_dt = kna * dt, ks_dt = ksa * dt;
        bfn += kn_dt * dot(g.vrel, n);
        // shear force and bending moment: F <- P (F - k dt v_rel), the same as P F - k dt v_t
        // with v_t = P v_rel (P the projection into the contact plane, which turns by a
        // second-order angle a step), one projection fewer; likewise the moment with w_rel
        const Vec3 us = bfs - ks_dt * g.vrel;
        bfs = us - dot(us, n) * n;
        bmt -= (0.5 * rb2 * ks_dt) * dot(g.wrel, n);
        const Vec3 ub = bmb - (0.25 * rb2 * kn_dt) * g.wrel;
        bmb = ub - dot(ub, n) * n;
        // The strengths, multiplied through by A rb = pi rb^3 (1/A = rb / (A rb), rb/I = 4 / (A rb),
        // rb/J = 2 / (A rb)): no division, and the norms compared squared (no square root):
        //   sigma > ten  <=>  Fn rb + 4 beta |Mb| > ten A rb,
        //   tau > c - sigma_n tan(phi)  <=>  |Fs| rb + 2 beta |Mt| > (c - sigma_n tan(phi)) A rb,
        // sigma_n A rb = Fn rb; each as a >= 0 side against the rest, squared when both are >= 0.
        const double arb = area * rb;
        const auto exceeds = [](double sq, double rest) {   // sqrt(sq) > rest
            return rest < 0.0 || sq > rest * rest;
        };
        const double bend = 4.0 * p.pb_mcf;
        const double twist = 2.0 * p.pb_mcf * std::fabs(bmt);
        if (exceeds(bend * bend * norm2(bmb), p.pb_ten * arb - bfn * rb)) out.broke = 1;
        else if (exceeds(rb2 * norm2(bfs), (p.pb_coh * arb - bfn * rb * p.pb_tanfa) - twist)) out.broke = 2;
        if (out.broke) {
            bfn = 0.0; bfs = {0, 0, 0}; bmt = 0.0; bmb = {0, 0, 0};
        }
        state[kPBFn] = bfn;
        state[kPBFs] = bfs.x; state[kPBFs + 1] = bfs.y; state[kPBFs + 2] = bfs.z;
        state[kPBMt] = bmt;
        state[kPBMb] = bmb.x; state[kPBMb + 1] = bmb.y; state[kPBMb + 2] = bmb.z;
        if (out.broke) return out;
    }
    out.fn = -bfn;
    out.fs = bfs;
    out.m = bmt * n + bmb;
    out.kn = kna;
    out.ks = ksa;
    return out;
}

// The bond alone, like a contact (f, t1, t2, fn, fs, kn: kn_b A, ks likewise; broke).
SEEPDEM_INLINE ContactResult evaluate_parallel_bond(const ContactParams& p, const ContactGeom& g, double* state,
                                                    double dt, int update) {
    ContactResult out;
    const BondPart b = parallel_bond_part(p, g, state, dt, update);
    out.broke = b.broke;
    if (b.broke) return out;
    out.fn = b.fn;
    out.fs = b.fs;
    out.f = b.fn * g.n + b.fs;
    const Vec3 nxb = cross(g.n, b.fs);
    out.t1 = b.m - g.cr1 * nxb;
    out.t2 = -(g.cr2 * nxb) - b.m;
    out.kn = b.kn;
    out.ks = b.ks;
    return out;
}

}  // namespace seepdem
