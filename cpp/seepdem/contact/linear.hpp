// PFC-style linear contact model (METHOD.md, "Linear contact from deformability").
//
// Slots, evaluated in this order for ball-ball and ball-wall contacts alike:
//   1. stiffness: kn, ks given directly, or from deformability kn = A E* / L, ks = kn / kappa
//      (ball-ball A = pi min(R1,R2)^2, L = R1 + R2; ball-wall A = pi R^2, L = R);
//   2. normal: Fn = kn * overlap (never tensile) + optional viscous dashpot
//      -cn vn, cn = 2 beta_n sqrt(m_c kn), m_c = m1 m2 / (m1 + m2) (ball-wall: m1);
//   3. tangential: incremental spring Fs <- rot(Fs) - ks * vt * dt kept in the contact history,
//      rotated into the current contact plane each step, Coulomb limit |Fs| <= mu * kn * overlap;
//      optional shear dashpot -cs vt, inactive while sliding (as PFC).
// The kernel is a stateless function of its arguments; the history it updates is the
// three-component shear spring force (on ball 1), stored by the neighbour list.
#pragma once

#include <cmath>

#include "../common.hpp"

namespace seepdem {

struct LinearParams {
    int from_modulus = 0;     // 0: kn, ks given; 1: from emod and kratio
    double kn = 0.0;          // [N/m]
    double ks = 0.0;          // [N/m]
    double emod = 0.0;        // effective modulus E* [Pa]
    double kratio = 1.0;      // kn / ks [-]
    double fric = 0.0;        // Coulomb friction coefficient [-]
    double beta_n = 0.0;      // normal critical-damping ratio [-]
    double beta_s = 0.0;      // shear critical-damping ratio [-]
    int no_tension = 0;       // 1: clamp the total normal force (spring + dashpot) at >= 0
};

constexpr int kLinearHistory = 3;   // doubles of history per contact

// Normal and shear stiffness for radii r1, r2 (r2 <= 0 marks a wall).
SEEPDEM_HD void linear_stiffness(const LinearParams& p, double r1, double r2, double& kn, double& ks) {
    if (p.from_modulus) {
        double rmin = r2 > 0.0 ? (r1 < r2 ? r1 : r2) : r1;
        double len = r2 > 0.0 ? r1 + r2 : r1;
        kn = kPi * rmin * rmin * p.emod / len;
        ks = kn / p.kratio;
    } else {
        kn = p.kn;
        ks = p.ks;
    }
}

struct ContactForce {
    Vec3 f;       // total force on ball 1 [N]
    Vec3 fs;      // tangential part (spring + dashpot) [N]
    double fn;    // signed normal force magnitude (positive = compression) [N]
};

// Evaluate a contact.  n: unit normal pointing from body 2 to ball 1; overlap > 0;
// vrel: velocity of ball 1's contact point relative to body 2's; mc: contact mass;
// hist: shear spring (updated when update != 0, read only otherwise).
SEEPDEM_HD ContactForce linear_force(const LinearParams& p, double kn, double ks, double mc, Vec3 n,
                                     double overlap, Vec3 vrel, double* hist, double dt, int update) {
    ContactForce out;
    double vn = dot(vrel, n);
    double fn_spring = kn * overlap;
    double fn = fn_spring;
    if (p.beta_n > 0.0) fn -= 2.0 * p.beta_n * std::sqrt(mc * kn) * vn;
    if (p.no_tension && fn < 0.0) fn = 0.0;
    Vec3 vt = vrel - vn * n;
    Vec3 hs{hist[0], hist[1], hist[2]};
    double limit = p.fric * fn_spring;
    bool slip;
    if (update) {
        // rotate the stored spring into the current contact plane, keeping its magnitude
        double h2 = norm2(hs);
        if (h2 > 0.0) {
            hs = hs - dot(hs, n) * n;
            double p2 = norm2(hs);
            if (p2 > 0.0) hs = std::sqrt(h2 / p2) * hs;
        }
        hs = hs - (ks * dt) * vt;
        double s2 = norm2(hs);
        slip = s2 > limit * limit;
        if (slip) hs = (limit / std::sqrt(s2)) * hs;
        hist[0] = hs.x; hist[1] = hs.y; hist[2] = hs.z;
    } else {
        slip = norm2(hs) >= limit * limit * (1.0 - 1e-12);
    }
    out.fs = hs;
    if (p.beta_s > 0.0 && !slip) out.fs = out.fs - (2.0 * p.beta_s * std::sqrt(mc * ks)) * vt;
    out.fn = fn;
    out.f = fn * n + out.fs;
    return out;
}

}  // namespace seepdem
