// A batched, vectorised form of the lean contact kernels (PFC linear: linear normal spring,
// viscous or no damping, incremental linear shear spring with Coulomb slip; and with PFC
// rrlinear rolling resistance), for the force
// pass of the engine (engine.cpp): the touching pairs of a run of rows are gathered into the
// local arrays of a ContactBatch (structure of arrays), plain_contact_batch evaluates them
// branch-free (both sides of every branch computed, one selected; vectorised by the compiler,
// or with AVX two vectors of four pairs at a time, with AVX-512 two of eight, batch.cpp), and the engine scatters the
// forces back in entry order.  A batch holds the pairs of one contact model (a pair of another
// model closes it first), so the model's coefficients are the loop's constants.
//
// The lane formulas are those of ball_pair_geom + evaluate_contact<kKernelPlain or
// kKernelRolling> (update path) in contact/evaluate.hpp, written branch-free.  contact/batch.cpp is compiled with
// -fno-math-errno -fno-trapping-math (sqrt and the selects vectorise) and -ffp-contract=off, so
// a batch gives the same numbers on every build; against the scalar kernel they agree to
// round-off (tests/contact/test_batch.py), the scalar one being contracted (FMA) in native builds.
#pragma once

#include <cstdint>
#include <initializer_list>

#include "params.hpp"

namespace seepdem {

constexpr int kContactBatch = 32;   // pairs per batch (~11 kB of local arrays; two a thread, the pairs' and the walls')

struct alignas(64) ContactBatch {
    // in: per pair (lane)
    double dx[kContactBatch], dy[kContactBatch], dz[kContactBatch];   // d = x1 - x2
    double r1[kContactBatch], r2[kContactBatch], m1[kContactBatch], m2[kContactBatch];
    double vx[kContactBatch], vy[kContactBatch], vz[kContactBatch];   // v1 - v2
    double w1x[kContactBatch], w1y[kContactBatch], w1z[kContactBatch];
    double w2x[kContactBatch], w2y[kContactBatch], w2z[kContactBatch];
    // in and out: the shear spring (history slots 0-2) and, with rolling resistance, the
    // rolling moment (slots 3-5)
    double hx[kContactBatch], hy[kContactBatch], hz[kContactBatch];
    double mx[kContactBatch], my[kContactBatch], mz[kContactBatch];
    // parallel bonds (the Bond kernels): the lane has an intact bond (1) or none (0), and
    // touches (1) or is a bonded gap (0, no contact part); in and out: the bond state, its
    // component c (the kPB* offsets of contact/params.hpp) at bs[c][lane]; out: its break
    // mode (0, 1, 2)
    double hasb[kContactBatch], touch[kContactBatch];
    double bs[kPBState][kContactBatch];
    double broke[kContactBatch];
    // out: force on ball 1, moments on balls 1 and 2
    double fx[kContactBatch], fy[kContactBatch], fz[kContactBatch];
    double t1x[kContactBatch], t1y[kContactBatch], t1z[kContactBatch];
    double t2x[kContactBatch], t2y[kContactBatch], t2z[kContactBatch];
    // ball-wall lanes (wall_contact_batch): in, the overlap (dx, dy, dz then hold the unit normal
    // from the wall to the ball, vx, vy, vz the ball's velocity, w2x, w2y, w2z the wall's; r2 and
    // m2 unused, m1 too with mass_r3); out, the normal stiffness and the elastic normal force
    // (the servo's sums).  The book-keeping's j is then the wall, rec the candidate's history.
    double ov[kContactBatch], kn[kContactBatch], fne[kContactBatch];
    // book-keeping of the engine (not read by the kernel)
    std::int32_t i[kContactBatch], j[kContactBatch];
    // the lane's entry and records before it: set for a first touch (rec nullptr), whose new
    // record they place, and the entry for every lane of a bonded batch (a break clears its flag)
    std::int64_t entry[kContactBatch], here[kContactBatch];
    double* rec[kContactBatch];   // the pair's history record, nullptr: a first touch
    std::int64_t bond[kContactBatch];   // the lane's bond in the bond list (Bond kernels)
    // mass_r3: the balls' masses are mcoef r^3 (one density), computed by the kernel where it
    // needs them, and m1, m2 are not set; else they are
    bool mass_r3 = false;
    double mcoef = 0.0;

    // Lane `from`'s inputs and book-keeping to lane `to` (a lane gathered for the next batch).
    void copy_lane(int from, int to) {
        for (double* a : {dx, dy, dz, r1, r2, m1, m2, vx, vy, vz, w1x, w1y, w1z, w2x, w2y, w2z, hx, hy, hz, mx, my,
                          mz, hasb, touch})
            a[to] = a[from];
        for (auto& a : bs) a[to] = a[from];
        i[to] = i[from];
        j[to] = j[from];
        entry[to] = entry[from];
        here[to] = here[from];
        rec[to] = rec[from];
        bond[to] = bond[from];
    }
};

// The most pairs one call of the lane arithmetic takes in this build: 16 (AVX-512: two vectors
// of eight), 8 (AVX: two of four) or 1 (one pair a call, in a loop the compiler vectorises).
// Every width gives the same numbers (the same IEEE operations lane by lane).
int batch_lanes_max();

// Whether the core's scalar kernels (evaluate_contact and the others outside batch.cpp) were
// compiled with FMA instructions, which the compiler contracts products and sums into: then the
// batched kernel agrees with them to round-off; without, it gives their bits.
bool scalar_fma();

// Evaluate lanes [0, n) of b, pairs that all touch and all have the contact model p, advancing
// the springs by dt, at most `lanes` pairs a call (16, 8 or 1, capped at batch_lanes_max()).
// Rolling = false: kernel_mode(p) == kKernelPlain (the m arrays unused); true: kernel_mode(p)
// <= kKernelRolling, the rrlinear moment (if p has it) in m.
template <bool Rolling>
void plain_contact_batch(ContactBatch& b, int n, const ContactParams& p, double dt, int lanes);

// The same with the parallel bond of p (p.bond == kBondParallel) on the lanes with hasb = 1,
// added as the force pass adds parallel_bond_part to the contact (contact/evaluate.hpp), its
// strengths tested (broke; a broken bond carries nothing and its state is zeroed).  Lanes
// with touch = 0 are bonded gaps: the bond alone (their shear spring out is meaningless).
template <bool Rolling>
void bonded_contact_batch(ContactBatch& b, int n, const ContactParams& p, double dt, int lanes);

// The same for ball-wall contacts (lanes laid out as ContactBatch::ov says, every one touching,
// with the contact model p): the formulas of ball_wall_geom + evaluate_contact (the wall has no
// radius, mass or spin: the stiffness from the modulus is pi r1 E, the effective mass m1, the
// rolling radius r1); kn and fne out besides the force and the moments (the wall's, t2, about
// the contact point).
template <bool Rolling>
void wall_contact_batch(ContactBatch& b, int n, const ContactParams& p, double dt, int lanes);

}  // namespace seepdem
