// Parameters of a composed contact model and the layout of its history.
//
// A contact model is a fixed set of slots (LAMMPS `pair granular` style), evaluated in this
// order for ball-ball and ball-wall contacts alike (contact/evaluate.hpp):
//   normal -> damping -> cohesion -> tangential -> rolling -> twisting -> bond.
// Each slot has a keyword (the `kind` field) and its coefficients; the Python layer
// (src/seepdem/contact.py) validates them and checks compatibility once, at set-up.
// This struct is plain data (copyable to a GPU as is).
#pragma once

#include <cstring>

namespace seepdem {

enum NormalKind : int { kNormalLinear = 0, kNormalHertz = 1 };
enum DampingKind : int { kDampNone = 0, kDampViscous = 1, kDampTsuji = 2 };
enum TangentialKind : int { kTanLinear = 0, kTanMindlin = 1 };
enum RollingKind : int { kRollNone = 0, kRollRRLinear = 1, kRollEPSD = 2 };
enum TwistingKind : int { kTwistNone = 0, kTwistSpring = 1 };
enum CohesionKind : int { kCohNone = 0, kCohSJKR = 1 };
enum BondKind : int { kBondNone = 0, kBondContact = 1, kBondParallel = 2 };

struct ContactParams {
    // normal
    int normal = kNormalLinear;
    int from_modulus = 0;     // linear: 0 kn, ks given; 1 from emod and kratio
    double kn = 0.0;          // [N/m]
    double ks = 0.0;          // [N/m]
    double emod = 0.0;        // linear: effective modulus E* [Pa]
    double kratio = 1.0;      // linear: kn / ks [-]
    double estar = 0.0;       // hertz: effective modulus E*, 1/E* = (1-nu1^2)/E1 + (1-nu2^2)/E2 [Pa]
    double gstar = 0.0;       // mindlin: effective shear modulus G*, 1/G* = 2(2-nu1)(1+nu1)/E1 + ... [Pa]
    // damping
    int damping = kDampNone;
    double beta_n = 0.0;      // viscous: normal critical-damping ratio [-]
    double beta_s = 0.0;      // viscous: shear critical-damping ratio [-]
    double restitution = 1.0; // tsuji: coefficient of restitution [-]
    int no_tension = 0;       // clamp total normal force (spring + dashpot) at >= 0
    // tangential
    int tangential = kTanLinear;
    double fric = 0.0;        // Coulomb coefficient [-]
    // rolling
    int rolling = kRollNone;
    double rfric = 0.0;       // rolling friction coefficient mu_r [-]
    double rdamp = 0.0;       // epsd: rolling viscous damping ratio [-]
    // twisting
    int twisting = kTwistNone;
    double tfric = 0.0;       // twisting friction coefficient [-] (limit tfric * a * Fn)
    // cohesion
    int cohesion = kCohNone;
    double ced = 0.0;         // sjkr: cohesion energy density [J/m^3 = N/m^2]
    // bonds
    int bond = kBondNone;
    double cb_tension = 0.0;  // contact bond tensile strength [N]
    double cb_shear = 0.0;    // contact bond shear strength [N]
    double pb_radmult = 1.0;  // parallel bond radius multiplier lambda [-]
    double pb_kn = 0.0;       // parallel bond normal stiffness per area [N/m^3]
    double pb_ks = 0.0;       // parallel bond shear stiffness per area [N/m^3]
    double pb_ten = 0.0;      // tensile strength [Pa]
    double pb_coh = 0.0;      // cohesion [Pa]
    double pb_tanfa = 0.0;    // tangent of the friction angle [-]
    double pb_mcf = 1.0;      // moment contribution factor beta [-]
};

// Every field of ContactParams, once (X(name) for each): the bindings and same_params use it.
#define SEEPDEM_CONTACT_PARAMS_FIELDS(X)                                                          \
    X(normal) X(from_modulus) X(kn) X(ks) X(emod) X(kratio) X(estar) X(gstar) X(damping)          \
    X(beta_n) X(beta_s) X(restitution) X(no_tension) X(tangential) X(fric) X(rolling) X(rfric)    \
    X(rdamp) X(twisting) X(tfric) X(cohesion) X(ced) X(bond) X(cb_tension) X(cb_shear)            \
    X(pb_radmult) X(pb_kn) X(pb_ks) X(pb_ten) X(pb_coh) X(pb_tanfa) X(pb_mcf)

// The same model: every field the same, bit for bit (so that either gives the same numbers;
// -0.0 and 0.0 or two NaNs with other payloads count as different).
inline bool same_params(const ContactParams& a, const ContactParams& b) {
    bool same = true;
#define SEEPDEM_SAME(name) same = same && std::memcmp(&a.name, &b.name, sizeof a.name) == 0;
    SEEPDEM_CONTACT_PARAMS_FIELDS(SEEPDEM_SAME)
#undef SEEPDEM_SAME
    return same;
}

// History layout: fixed offsets; the engine-wide stride is the largest end used by any
// model in the table (3 doubles for a plain linear model).  A parallel bond keeps its state
// in the engine's bond list (bonds/bonds.hpp), not here: it adds nothing to the contact
// history, and a bond outlives the neighbour cutoff.
constexpr int kHistShear = 0;     // 3: shear spring force on ball 1 (vector, flips)
constexpr int kHistRoll = 3;      // 3: rolling resistance moment on ball 1 (vector, flips)
constexpr int kHistTwist = 6;     // 1: twisting moment along n (scalar about n: keeps sign)
constexpr int kHistBond = 7;      // 1: contact bond state: 0 none, 1 bonded (scalar)
constexpr int kHistMax = 8;

// State of a parallel bond (per bond, oriented "on ball 1" of the bond).
constexpr int kPBFn = 0;          // 1: normal force (+ tension) [N]
constexpr int kPBFs = 1;          // 3: shear force on ball 1 [N]
constexpr int kPBMt = 4;          // 1: twisting moment along n [N m]
constexpr int kPBMb = 5;          // 3: bending moment on ball 1 [N m]
constexpr int kPBState = 8;

// Doubles of history a model needs.
inline int history_size(const ContactParams& p) {
    if (p.bond == kBondContact) return 8;
    if (p.twisting != kTwistNone) return 7;
    if (p.rolling != kRollNone) return 6;
    return 3;
}

// Per slot: -1 if the value changes sign when a pair is stored with its ends swapped.
inline double history_sign(int slot) {
    switch (slot) {
        case 6: case 7: return 1.0;
        default: return -1.0;
    }
}

}  // namespace seepdem
