#include "engine.hpp"

#if defined(__SSE2__)
#include <emmintrin.h>
#endif

#include <algorithm>
#include <chrono>
#include <cmath>
#include <limits>
#include <stdexcept>

#include "contact/batch.hpp"
#include "coupling/fluid_kernel.hpp"
#include "integrate/leapfrog.hpp"
#include "threads.hpp"
#if defined(__GLIBC__)
#include <malloc.h>
#endif

namespace seepdem {

namespace {

using Clock = std::chrono::steady_clock;
// Software prefetch in the force pass of beds whose arrays outgrow the caches: the entry loop
// asks, kPrefetchAhead entries ahead, for the lines of the neighbour's radius, group, position,
// velocity, spin, force and moment.  A spatially sorted bed's neighbours lie in several streams
// of the arrays that the hardware prefetchers do not follow; on the 2,000,000-ball bench_scale
// bed (Zen 5) this gave 20-30 % more particle-steps/s (16 entries ahead; 8 and 32: less; the
// radius and group: another 10-17 %), on the 20,000-ball beds (which live in the L2/L3
// caches) nothing measurable either way.  It changes no value.  From Engine::prefetch_from balls
// (100,000 by default).  The instances for one model and one density (Uniform, and the flat
// gather) read no group, and do not ask for it: on the 2M bed (in huge pages, windows
// alternated in one process) the force pass's median went from 30.8 to 29.8 ns a ball-step,
// 4 windows of 6 faster.
constexpr std::int64_t kPrefetchAhead = 16;

// Give the pages of freed memory back to the OS after a step that freed about `bytes` (a
// neighbour build, a sort).  glibc serves blocks below its mmap threshold (which rises to
// 32 MB as large blocks are freed) from the heap and keeps them when freed: on the
// 2,000,000-ball bed 30-50 bytes a ball of freed transients stayed resident and every later
// build's own transients came on top.  From 16 MB; elsewhere a no-op.
void release_heap(std::size_t bytes) {
#if defined(__GLIBC__)
    if (bytes >= (std::size_t{16} << 20)) malloc_trim(0);
#else
    (void)bytes;
#endif
}

// the lines of ball j's state that the force pass reads and adds to
// a[3 i .. 3 i + 2] += (x, y, z), the first two in one SSE2 addition (the same IEEE sums as
// add3; the force pass's scatter, where GCC kept three scalar loads, adds and stores)
SEEPDEM_INLINE void add3_packed(double* a, std::int64_t i, double x, double y, double z) {
#if defined(__SSE2__)
    double* const q = a + 3 * i;
    _mm_storeu_pd(q, _mm_add_pd(_mm_loadu_pd(q), _mm_set_pd(y, x)));
    q[2] += z;
#else
    add3(a, i, Vec3{x, y, z});
#endif
}

// (Group: and its group, which the instances for one model and one density do not read)
template <bool Group = true>
SEEPDEM_INLINE void prefetch_ball(std::int64_t j, const double* x, const double* r, const std::int32_t* g,
                                  const double* v, const double* w, const double* f, const double* t) {
#if defined(__GNUC__)
    const std::int64_t k = 3 * j;
    __builtin_prefetch(r + j);
    if (Group) __builtin_prefetch(g + j);
    __builtin_prefetch(x + k);
    __builtin_prefetch(v + k);
    __builtin_prefetch(w + k);
    __builtin_prefetch(f + k, 1);
    __builtin_prefetch(t + k, 1);
#else
    (void)j; (void)x; (void)r; (void)g; (void)v; (void)w; (void)f; (void)t;
#endif
}

double seconds_since(Clock::time_point t0) {
    return std::chrono::duration<double>(Clock::now() - t0).count();
}


// The force pass's estimate of the work of a run of balls, in units of a neighbour entry whose
// pair is apart: a ball's own work about one and a half, a touching pair's (a record: its
// gather, kernel and scatter) five more, a wall candidate's four (fitted so that the threads'
// parts of the pass take alike on goaf_settled and mono_settled: per-thread instructions within
// 2.5 %); weights for the threads' blocks (Engine::compute_forces_impl), not results.
constexpr int kSegmentsPerThread = 64;
inline std::int64_t segment_work(std::int64_t balls, std::int64_t entries, std::int64_t records,
                                 std::int64_t wall_candidates) {
    return (3 * balls) / 2 + entries + 5 * records + 4 * wall_candidates;
}

inline bool any_set(const double* he, int n) {
    for (int s = 0; s < n; ++s)
        if (he[s] != 0.0) return true;
    return false;
}

// A wall's sums of its contacts in a force pass (Engine::compute_forces_impl, each thread its
// own): the balls' force on it, their moment about its point, the contacts' normal stiffness,
// their count and their elastic push along its normal.  Loaded from a thread's slots, added to
// contact by contact, stored back: held across a run of contacts with one wall, the same sums
// in the same order as through memory, without a store and a reload between two of them.
struct WallSums {
    double a[9];
    SEEPDEM_INLINE void load(const double* p) {
        for (int c = 0; c < 9; ++c) a[c] = p[c];
    }
    SEEPDEM_INLINE void store(double* p) const {
        for (int c = 0; c < 9; ++c) p[c] = a[c];
    }
    // a contact of ball (centre xi) on wall (point pos, unit normal wn): normal nrm from the wall
    // to the ball, lever arm cr1 (the contact point xi - cr1 nrm), force f on the ball, moment t2
    // on the wall about the contact point, normal stiffness kn, elastic normal force fn_el
    SEEPDEM_INLINE void add(Vec3 pos, Vec3 wn, Vec3 xi, Vec3 nrm, double cr1, Vec3 f, Vec3 t2, double kn,
                            double fn_el) {
        const Vec3 cp = xi - cr1 * nrm;
        const Vec3 mw = cross(cp - pos, -f) + t2;
        a[0] -= f.x; a[1] -= f.y; a[2] -= f.z;
        a[3] += mw.x; a[4] += mw.y; a[5] += mw.z;
        a[6] += kn; a[7] += 1.0;
        a[8] += fn_el * dot(nrm, wn);
    }
};

// Zero a separated pair's history (writing only when something is set, to spare the cache).
inline void clear_history(double* he, int n) {
    bool set = false;
    for (int s = 0; s < n; ++s) set = set || he[s] != 0.0;
    if (set)
        for (int s = 0; s < n; ++s) he[s] = 0.0;
}

// Dashpot correction of the time-step stiffness (METHOD.md): k / (sqrt(1 + b^2) - b)^2.
double damped_stiffness(double k, double beta) {
    double s = std::sqrt(1.0 + beta * beta) - beta;
    return k / (s * s);
}

}  // namespace

void ContactTable::resize(int n) {
    std::vector<std::int32_t> np(static_cast<std::size_t>(n) * n, -1);
    for (int a = 0; a < std::min(n, ngroups); ++a)
        for (int b = 0; b < std::min(n, ngroups); ++b) np[a * n + b] = pair[a * ngroups + b];
    pair.swap(np);
    ngroups = n;
}

void ContactTable::set(int ga, int gb, const ContactParams& p) {
    if (ga < 0 || gb < 0 || ga >= ngroups || gb >= ngroups) throw std::out_of_range("group index");
    // one index per distinct model: the force pass batches the pairs of one model together,
    // so that groups with the same model (the usual case) share their batches
    int k = 0;
    while (k < static_cast<int>(models.size()) && !same_params(models[k], p)) ++k;
    if (k == static_cast<int>(models.size())) models.push_back(p);
    pair[ga * ngroups + gb] = k;
    pair[gb * ngroups + ga] = k;
}

int ContactTable::history_size() const {
    int h = 3;
    for (const auto& m : models) h = std::max(h, seepdem::history_size(m));
    return h;
}

bool ContactTable::has_contact_bonds() const {
    for (const auto& m : models)
        if (m.bond == kBondContact) return true;
    return false;
}

Engine::Engine() {
    table.pair.assign(1, -1);
    body_accel.assign(3, 0.0);
    nl.stride = 3;
    nl.hist_sign.assign(3, -1.0);
}

void Engine::sync_history_layout() {
    const int h = table.history_size();
    if (h == nl.stride) return;
    std::vector<double> sign(h);
    for (int s = 0; s < h; ++s) sign[s] = history_sign(s);
    nl.set_history_layout(h, sign);
}

void Engine::set_groups(int ngroups) {
    if (ngroups < table.ngroups) throw std::invalid_argument("groups can only be added");
    table.resize(ngroups);
    body_accel.resize(3 * static_cast<std::size_t>(ngroups), 0.0);
}

void Engine::set_skin(double skin) {
    nl.skin = skin;
    invalidate();
}

std::int64_t Engine::add_balls(std::int64_t n, const double* pos, const double* radius, const double* density,
                               const std::int32_t* group) {
    const std::int64_t first = next_id_;
    for (std::int64_t k = 0; k < n; ++k)
        if (group[k] < 0 || group[k] >= table.ngroups) throw std::out_of_range("add_balls: group index");
    // one density per group: the masses follow from it; a second density in a group: store them
    std::vector<double> coef = balls.mass_coef;
    coef.resize(static_cast<std::size_t>(table.ngroups), std::numeric_limits<double>::quiet_NaN());
    bool derived = !balls.masses_stored;
    for (std::int64_t k = 0; k < n && derived; ++k) {
        const double c = Particles::coef_of_density(density[k]);
        double& cg = coef[group[k]];
        if (std::isnan(cg)) cg = c;
        else if (cg != c) derived = false;
    }
    if (derived) {
        balls.mass_coef.swap(coef);
    } else {
        balls.store_masses();
        balls.mass_coef.resize(static_cast<std::size_t>(table.ngroups), std::numeric_limits<double>::quiet_NaN());
    }
    balls.reserve(balls.size() + n);
    for (std::int64_t k = 0; k < n; ++k) {
        const double rk = radius[k];
        balls.push_back(pos + 3 * k, rk, Particles::coef_of_density(density[k]) * (rk * rk * rk), next_id_++, group[k]);
    }
    // existing history keeps its indices; the new balls have none
    rebuild(nullptr);
    unsorted_ = true;
    forces_valid_ = false;
    return first;
}

void Engine::remove_indices(const std::vector<std::int64_t>& idx) {
    const std::int64_t n = balls.size();
    std::vector<char> gone(n, 0);
    for (auto i : idx) {
        if (i < 0 || i >= n) throw std::out_of_range("ball index");
        gone[i] = 1;
    }
    std::vector<std::int64_t> order, old_to_new(n, -1);
    order.reserve(n);
    for (std::int64_t i = 0; i < n; ++i)
        if (!gone[i]) {
            old_to_new[i] = static_cast<std::int64_t>(order.size());
            order.push_back(i);
        }
    balls.permute(order);
    std::vector<std::int64_t>().swap(order);   // (not held through the build's peak)
    release_heap(static_cast<std::size_t>(n) * 24);   // the old arrays and the order
    rebuild(&old_to_new);
    forces_valid_ = false;
}

std::int64_t Engine::add_wall(const Wall& w) {
    walls.push_back(w);
    invalidate();
    return static_cast<std::int64_t>(walls.size()) - 1;
}

void Engine::rebuild(const std::vector<std::int64_t>* old_to_new) {
    auto t0 = Clock::now();
    nl.build(balls, walls, nthreads, old_to_new);
    if (old_to_new != nullptr && !bonds.empty()) bonds.remap(*old_to_new);
    // a bonded pair that drifted out of the neighbour cutoff cannot be followed: it is
    // recorded as a break (mode 3) rather than dropped silently
    for (const auto& ab : nl.lost_bonds) {
        const Vec3 cp = 0.5 * (load3(balls.pos.data(), ab.first) + load3(balls.pos.data(), ab.second));
        breaks.push_back({time, balls.id[ab.first], balls.id[ab.second], 3, cp.x, cp.y, cp.z});
    }
    dirty_ = false;
    step_at_build_ = step;
    attach_bonds();
    // the old list and history and the build's grids were freed (about 48 bytes a ball)
    release_heap(static_cast<std::size_t>(balls.size()) * 48);
    t_build += seconds_since(t0);
}

double Engine::optimal_skin(double used, std::int64_t since) const {
    const double n = static_cast<double>(std::max<std::int64_t>(1, balls.size()));
    const double q = used / static_cast<double>(std::max<std::int64_t>(1, since));
    // entries per ball and metre of skin: the list's own slope, from the entries its build
    // found beyond half the skin (none: the largest skin)
    const double outer = static_cast<double>(std::max<std::int64_t>(0, nl.num_pairs() - nl.pairs_near));
    const double e1 = std::max(outer / n, 1e-9) / (0.5 * nl.skin);
    double s = std::sqrt(skin_build_cost * q / e1);
    s = std::min(std::max(s, skin_lo), skin_hi);
    if (!bonds.empty() || table.has_contact_bonds()) s = std::max(s, skin_bonded);
    return std::max(s, 16.0 * nl.ref_error);
}

void Engine::attach_bonds() {
    if (bond_flags_)
        for (std::int32_t& v : nl.nbr) v &= ~NeighborList::kBond;
    bond_flags_ = false;
    bonds.attached = 0;
    const std::size_t m = static_cast<std::size_t>(bonds.size());
    if (m == 0) return;
    const std::int64_t n = balls.size();
    // the entry of each bond (-1: none), flipping the bond's ends to the entry's orientation
    std::vector<std::int64_t> entry(m, -1);
    if (static_cast<std::size_t>(n) + 1 != nl.row_start.size()) return;   // no list yet: all detached
    auto find = [&](std::int64_t i, std::int64_t j) -> std::int64_t {
        if (i < 0 || i >= n) return -1;
        for (std::int64_t e = nl.row_start[i]; e < nl.row_start[i + 1]; ++e)
            if (NeighborList::other(nl.nbr[e]) == j) return e;
        return -1;
    };
    for (std::size_t q = 0; q < m; ++q) {
        entry[q] = find(bonds.b1[q], bonds.b2[q]);
        if (entry[q] < 0) {
            entry[q] = find(bonds.b2[q], bonds.b1[q]);
            if (entry[q] >= 0) bonds.flip_ends(q);
        }
    }
    // attached in entry order (one bond per entry: a second one on the same pair stays
    // detached), then the detached by (b1, b2)
    std::vector<std::size_t> order(m);
    std::iota(order.begin(), order.end(), std::size_t{0});
    std::sort(order.begin(), order.end(), [&](std::size_t p, std::size_t q) {
        const bool ap = entry[p] >= 0, aq = entry[q] >= 0;
        if (ap != aq) return ap;
        if (ap && entry[p] != entry[q]) return entry[p] < entry[q];
        if (bonds.b1[p] != bonds.b1[q]) return bonds.b1[p] < bonds.b1[q];
        return bonds.b2[p] != bonds.b2[q] ? bonds.b2[p] < bonds.b2[q] : p < q;
    });
    std::int64_t att = 0;
    std::int64_t last = -1;
    std::vector<std::size_t> attached_order, detached_order;
    for (const std::size_t q : order) {
        if (entry[q] >= 0 && entry[q] != last) {
            attached_order.push_back(q);
            nl.nbr[entry[q]] |= NeighborList::kBond;
            last = entry[q];
            ++att;
        } else {
            detached_order.push_back(q);
        }
    }
    std::sort(detached_order.begin(), detached_order.end(), [&](std::size_t p, std::size_t q) {
        if (bonds.b1[p] != bonds.b1[q]) return bonds.b1[p] < bonds.b1[q];
        return bonds.b2[p] != bonds.b2[q] ? bonds.b2[p] < bonds.b2[q] : p < q;
    });
    attached_order.insert(attached_order.end(), detached_order.begin(), detached_order.end());
    bonds.permute(attached_order);
    bonds.attached = att;
    bond_flags_ = att > 0;
}

void Engine::set_contact(int ga, int gb, const ContactParams& p) {
    table.set(ga, gb, p);
    sync_history_layout();
    invalidate();
}

void Engine::clear_contacts() {
    table.models.clear();
    std::fill(table.pair.begin(), table.pair.end(), -1);
    invalidate();
}

std::int64_t Engine::add_outlet(Vec3 lo, Vec3 hi) {
    outlets.push_back({lo, hi});
    return static_cast<std::int64_t>(outlets.size()) - 1;
}

void Engine::apply_outlets() {
    if (outlets.empty()) return;
    const std::int64_t n = balls.size();
    std::vector<std::int64_t> gone;
    for (std::int64_t i = 0; i < n; ++i) {
        const Vec3 x = load3(balls.pos.data(), i);
        for (std::size_t k = 0; k < outlets.size(); ++k) {
            const Outlet& o = outlets[k];
            if (x.x >= o.lo.x && x.x <= o.hi.x && x.y >= o.lo.y && x.y <= o.hi.y && x.z >= o.lo.z && x.z <= o.hi.z) {
                gone.push_back(i);
                removed.push_back({time, balls.id[i], balls.group[i], balls.mass_of(i), static_cast<int>(k)});
                break;
            }
        }
    }
    if (!gone.empty()) remove_indices(gone);
}

void Engine::sort_now() {
    const std::int64_t n = balls.size();
    if (n == 0) return;
    double rmin = *std::min_element(balls.radius.begin(), balls.radius.end());
    // (a slab per thread: the threads' blocks of the force pass meet at planes, spatial_order)
    auto order = NeighborList::spatial_order(balls, 2.0 * rmin + nl.skin, std::max(1, nthreads));
    // the keys (16 bytes a ball) were freed; below glibc's mmap threshold they stay resident
    // in the heap, under the copies of the permutation and the build (on the 2,000,000-ball
    // bench_scale bed the sort's peak was the copy of the positions on top of them)
    release_heap(static_cast<std::size_t>(n) * 16);
    std::vector<std::int64_t> old_to_new(n);
    for (std::int64_t k = 0; k < n; ++k) old_to_new[order[k]] = k;
    balls.permute(order);
    std::vector<std::int64_t>().swap(order);   // (not held through the build's peak)
    release_heap(static_cast<std::size_t>(n) * 24);   // the old arrays and the order
    rebuild(&old_to_new);
    std::vector<std::int64_t>().swap(old_to_new);
    release_heap(static_cast<std::size_t>(n) * 8);   // the old -> new map (the rest went before)
    forces_valid_ = false;
    unsorted_ = false;
}

// gravity + body acceleration of each group (the same sums as per ball), in gacc_
const double* Engine::group_accel() {
    const int ng = table.ngroups;
    gacc_.resize(3 * static_cast<std::size_t>(ng));
    for (int q = 0; q < ng; ++q) {
        gacc_[3 * q] = gravity.x + body_accel[3 * q];
        gacc_[3 * q + 1] = gravity.y + body_accel[3 * q + 1];
        gacc_[3 * q + 2] = gravity.z + body_accel[3 * q + 2];
    }
    return gacc_.data();
}

void Engine::ensure_forces() {
    if (unsorted_ && sort_interval > 0) sort_now();
    if (dirty_) rebuild(nullptr);
    if (!forces_valid_) compute_forces(false);
}

#if defined(__GNUC__)
#define SEEPDEM_NOINLINE __attribute__((noinline))
#else
#define SEEPDEM_NOINLINE
#endif

// v in a register, its value unknown to the optimiser (so that it cannot fold the test that
// made it into a branch); nothing on other compilers
template <class T>
SEEPDEM_INLINE void opaque(T& v) {
#if defined(__GNUC__)
    asm("" : "+r"(v));
#else
    (void)v;
#endif
}

// The gather of the batched force pass (compute_forces_impl): the touching (or bonded) pairs
// of a block's rows into the lanes of a batch, from row g.i, entry g.e on.  A function of its
// own, whose loop keeps its pointers and counters in registers: inline in the parallel region
// they were reloaded from the stack at every entry (3-7 % of the pass).  Returns kGatherFull
// (the batch is full), kGatherSwitch (lane g.wq waits to open a batch of model g.nk: the batch
// so far runs first), kGatherRoom (row g.i would pass the entries that the room in gbuf for
// separations covers) or kGatherDone (the block's rows are done); the run resumes at g.i, g.e.
struct GatherRun {
    // in
    const double* x, * v, * w, * r;
    const std::int32_t* grp, * rs, * pair;
    std::int32_t* nb;
    double* hist;
    const ContactParams* models;
    const double* bstate;
    const double* F, * T;   // (prefetched)
    Particles::Masses m;
    int uniform;    // Uniform: the contact model of every pair
    int ng;
    std::int64_t i1, e_end;
    // Ghost: the block, and for the entries whose j lies outside it (in entry order from kf)
    // the slots of their balls in the packed copy (x, v, w: 9 doubles a slot)
    std::int64_t lo, hi;
    const double* gcopy;
    const std::int32_t* gslot;
    std::int64_t kf;
    std::int64_t* gbuf;     // the separations' records (room: gcap)
    std::int64_t gcap;
    // in and out: where the run is, the records and bonds before it, the batch's lanes and model
    std::int64_t i, e, rec, bq, ngone;
    int nlane, bk;
    bool bbond, missing_model;
    // out (kGatherSwitch): the waiting lane and its model
    int wq, nk;
    bool nkb;
    // gather_flat: the chunk (Engine::FlatChunk, room for fcap entries), its touching entries
    // (fn) and the next of them to become a lane (fc)
    std::int32_t* fmark = nullptr;
    std::int64_t* fitem = nullptr;
    const double** fghost = nullptr;
    std::int64_t fcap = 0, fn = 0, fc = 0;
    bool fgchunk = false;   // the list is of a chunk with another block's balls (packed copies)
    // Ghost, gather_flat: the entries of other blocks' balls (in entry order, nforeign)
    const std::int32_t* gentry = nullptr;
    std::int64_t nforeign = 0;
};
constexpr int kGatherDone = 0, kGatherFull = 1, kGatherSwitch = 2, kGatherRoom = 3, kGatherChunk = 4;
constexpr std::int64_t kGatherRoomMin = 1024;   // entries of room for separations a run starts with, at least

// Lane q of B for the pair (i, j): the offset d = xi - xj, the radii, the relative velocity dv,
// the spins, and the shear spring (and with Hc = 6 the rolling moment) from the pair's record
// he; he = nullptr: a first touch, which runs on zeros and keeps its entry e and the records
// before it (here) for its new record.  (The lanes of gather_rows and gather_flat.)
template <int Hc>
SEEPDEM_INLINE void put_lane(ContactBatch& B, int q, std::int64_t i, std::int32_t j, Vec3 d, double ri, double rj,
                             Vec3 dv, Vec3 wi, Vec3 wj, double* he, std::int64_t e, std::int64_t here) {
    B.dx[q] = d.x; B.dy[q] = d.y; B.dz[q] = d.z;
    B.r1[q] = ri; B.r2[q] = rj;
    B.vx[q] = dv.x; B.vy[q] = dv.y; B.vz[q] = dv.z;
    B.w1x[q] = wi.x; B.w1y[q] = wi.y; B.w1z[q] = wi.z;
    B.w2x[q] = wj.x; B.w2y[q] = wj.y; B.w2z[q] = wj.z;
    if (he != nullptr) {
        B.hx[q] = he[0]; B.hy[q] = he[1]; B.hz[q] = he[2];
        if (Hc == 6) {
            B.mx[q] = he[3]; B.my[q] = he[4]; B.mz[q] = he[5];
        }
    } else {
        B.hx[q] = 0.0; B.hy[q] = 0.0; B.hz[q] = 0.0;
        B.mx[q] = 0.0; B.my[q] = 0.0; B.mz[q] = 0.0;
        B.entry[q] = e;
        B.here[q] = here;
    }
    B.i[q] = static_cast<std::int32_t>(i);
    B.j[q] = j;
    B.rec[q] = he;
}

template <int Hc, bool Bonds, bool Prefetch, bool Uniform, bool Ghost>
SEEPDEM_NOINLINE int gather_rows(GatherRun& g, ContactBatch& B) {
    const double* const x = g.x, * const v = g.v, * const w = g.w, * const r = g.r;
    const std::int32_t* const grp = g.grp, * const rs = g.rs, * const pair = g.pair;
    std::int32_t* const nb = g.nb;
    double* const hist = g.hist;
    const ContactParams* const models = g.models;
    const double* const bstate = g.bstate;
    const Particles::Masses m = g.m;
    const int uniform = g.uniform;   // (Uniform: the batch's model from the start, g.bk)
    const int ng = g.ng;
    const std::int64_t i1 = g.i1, e_end = g.e_end;
    std::int64_t i = g.i, e = g.e, rec = g.rec, bq = g.bq;
    const std::int64_t glo = g.lo, ghi = g.hi;
    // Room in gbuf for the separations: each entry drops at most one record, so the run may go
    // on to entry elim (the rows past it wait for more room).  (The separations, rare, go
    // through g: their counter and buffer held in registers pushed the entry loop's own to the
    // stack.)
    const std::int64_t elim = e + (g.gcap - g.ngone);
    int nlane = g.nlane, bk = g.bk;
    bool bbond = g.bbond, missing_model = g.missing_model;
    int status = kGatherDone;
    for (; i < i1; ++i) {
        const std::int64_t ee = rs[i + 1];
        if (ee > elim) {
            status = kGatherRoom;
            break;
        }
        const Vec3 xi = load3(x, i), vi = load3(v, i), wi = load3(w, i);
        const double ri = r[i], mi = Uniform ? 0.0 : m(i);   // (Uniform: the kernel's, ContactBatch::mcoef)
        const int gi = Uniform ? 0 : grp[i];
        for (; e < ee; ++e) {
            if (Prefetch && e + kPrefetchAhead < e_end)   // a bed larger than the caches
                prefetch_ball<!Uniform>(NeighborList::other(nb[e + kPrefetchAhead]), x, r, grp, v, w, g.F, g.T);
            // (the scalar loop's entry_head, written out: through one shared inline helper,
            // returning the entry's values as a struct, the gather ran 3.5 instructions a
            // ball-step more, cachegrind goaf_settled)
            const std::int32_t raw = nb[e];
            const std::int32_t j = NeighborList::other(raw);
            // another block's ball: its position and velocities from the owner's packed copy
            const double* gp = nullptr;
            if (Ghost && (j < glo || j >= ghi)) gp = g.gcopy + 9 * static_cast<std::size_t>(g.gslot[g.kf++]);
            const Vec3 d = xi - (Ghost && gp != nullptr ? load3(gp, 0) : load3(x, j));
            const double rj = r[j];
            const double rsum = ri + rj;
            const double d2 = norm2(d);
            const std::int64_t here = rec;   // the records before the entry, and its own
            double* const he = NeighborList::owns_record(raw) ? hist + static_cast<std::size_t>(rec++) * Hc : nullptr;
            // the parallel bond of the pair, if any (attached bonds run in entry order)
            const std::int64_t qb = (Bonds && NeighborList::has_bond(raw)) ? bq++ : -1;
            const bool apart = d2 >= rsum * rsum;
            if (apart) {
                if (he != nullptr) {   // a pair that separated: its record goes after the pass
                    nb[e] = raw & ~NeighborList::kRecord;
                    g.gbuf[g.ngone++] = here;
                }
                if (qb < 0) continue;   // (a bond holds it across the gap: on to the bond)
            }
            const int gj = Uniform ? 0 : grp[j];
            const int k = Uniform ? uniform : pair[gi * ng + gj];
            if (!Uniform && k < 0) {
                missing_model = missing_model || !apart;   // a bond without a model is inert
                continue;
            }
            const bool kb = Bonds && models[k].bond == kBondParallel;
            if (apart && !kb) continue;   // an inert bond across a gap: nothing
            // the pair's loads before the batch's stores (which could alias them)
            const double mj = Uniform ? 0.0 : m.of(j, gj, rj);
            const Vec3 dv = vi - (Ghost && gp != nullptr ? load3(gp, 1) : load3(v, j));
            const Vec3 wj = Ghost && gp != nullptr ? load3(gp, 2) : load3(w, j);
            int q;
            if (!Uniform && k != bk) {   // one model per batch
                if (nlane > 0) {
                    // the batch so far runs first; this lane waits at index nlane (< the batch's
                    // capacity) and becomes lane 0 of the next
                    q = g.wq = nlane;
                    g.nk = k;
                    g.nkb = kb;
                    status = kGatherSwitch;
                } else {
                    bk = k;
                    bbond = kb;
                    q = nlane++;
                }
            } else {
                q = nlane++;
            }
            if (Bonds) {
                B.touch[q] = apart ? 0.0 : 1.0;
                B.hasb[q] = qb >= 0 ? 1.0 : 0.0;
                B.bond[q] = qb;
                if (kb) {
                    const double* s = qb >= 0 ? bstate + qb * kPBState : nullptr;
                    for (int c = 0; c < kPBState; ++c) B.bs[c][q] = s ? s[c] : 0.0;
                }
            }
            if (!Uniform) {
                B.m1[q] = mi;
                B.m2[q] = mj;
            }
            put_lane<Hc>(B, q, i, j, d, ri, rj, dv, wi, wj, he, e, here);
            if (Bonds) B.entry[q] = e;   // (and for a bond's break)
            if ((!Uniform && status == kGatherSwitch) || nlane == kContactBatch) {
                if (status == kGatherDone) status = kGatherFull;
                ++e;
                goto out;
            }
        }
    }
out:
    g.i = i;
    g.e = e;
    g.rec = rec;
    g.bq = bq;
    g.nlane = nlane;
    g.bk = bk;
    g.bbond = bbond;
    g.missing_model = missing_model;
    return status;
}

// The gather of gather_rows<Hc, false, Prefetch, true, Ghost> (one model, one density, no
// bonds) in two flat passes over a chunk of whole rows, up to Engine::flat_chunk entries: the touch
// test of every entry, writing each touching one to the chunk's list and advancing the count
// by the test (the separations, rare, by a branch), then the lanes from the list.  The row of
// an entry comes from the row ends, marked in the chunk and summed as the scan goes, not from
// a loop per row: so neither the end of a row (a few entries, of varying number) nor the touch
// test is a branch to mispredict (2.3 a ball-step in gather_rows, cachegrind goaf_settled).
// The lanes, their order and their values are those of gather_rows.  Returns kGatherFull,
// kGatherRoom, kGatherChunk (row g.i alone has more entries than the chunk has room for) or
// kGatherDone; a batch full in the middle of a list resumes there (g.fc).
template <int Hc, bool Prefetch, bool Ghost>
SEEPDEM_NOINLINE int gather_flat(GatherRun& g, ContactBatch& B) {
    const double* const x = g.x, * const v = g.v, * const w = g.w, * const r = g.r;
    const std::int32_t* const rs = g.rs;
    std::int32_t* const nb = g.nb;
    double* const hist = g.hist;
    const std::int64_t i1 = g.i1, e_end = g.e_end;
    std::int32_t* const mark = g.fmark;
    std::int64_t* const item = g.fitem;
    const double** const lghost = g.fghost;
    int nlane = g.nlane;
    std::int64_t c = g.fc, fn = g.fn;
    // Ghost: the chunks with an entry of another block's ball take the packed copies (G), the
    // others (most) the loops without them
    bool gchunk = g.fgchunk;
    // the chunk's touching entries into lanes, until the batch is full (true) or the list done
    // (the row's values loaded again per lane: from the first level of cache, and no branch on
    // the row)
    const auto lanes = [&](auto gt) {
        constexpr bool G = decltype(gt)::value;
        for (; c < fn; ++c) {
            const std::int64_t i = item[2 * c] >> 32, e = item[2 * c] & 0xffffffff, rc = item[2 * c + 1];
            const std::int32_t j = NeighborList::other(nb[e]);
            const double* const gp = G ? lghost[c] : nullptr;
            const Vec3 xi = load3(x, i), vi = load3(v, i), wi = load3(w, i);
            const Vec3 d = xi - (G && gp != nullptr ? load3(gp, 0) : load3(x, j));
            const Vec3 dv = vi - (G && gp != nullptr ? load3(gp, 1) : load3(v, j));
            const Vec3 wj = G && gp != nullptr ? load3(gp, 2) : load3(w, j);
            const int q = nlane++;
            put_lane<Hc>(B, q, i, j, d, r[i], r[j], dv, wi, wj,
                         rc >= 0 ? hist + static_cast<std::size_t>(rc) * Hc : nullptr, e, ~rc);
            if (nlane == kContactBatch) {
                ++c;
                return true;
            }
        }
        return false;
    };
    for (;;) {
        if (Ghost && gchunk ? lanes(std::true_type{}) : lanes(std::false_type{})) {
            g.fc = c;
            g.fn = fn;
            g.fgchunk = gchunk;
            g.nlane = nlane;
            return kGatherFull;
        }
        fn = 0;
        c = 0;
        if (g.i >= i1) {
            g.fc = g.fn = 0;
            g.nlane = nlane;
            g.e = rs[i1];
            return kGatherDone;
        }
        // the next chunk: whole rows, within the chunk's room and the room for separations
        // (each entry drops at most one record), their ends marked
        const std::int64_t i0 = g.i, ea = rs[i0];
        const std::int64_t elim = ea + (g.gcap - g.ngone);
        const std::int64_t lim = std::min(ea + g.fcap, elim);
        std::int64_t ib = i0;
        while (ib < i1 && rs[ib + 1] <= lim) {
            ++ib;
            ++mark[rs[ib] - ea];
        }
        if (ib == i0) {
            g.fc = g.fn = 0;
            g.nlane = nlane;
            g.e = ea;
            return rs[i0 + 1] > elim ? kGatherRoom : kGatherChunk;
        }
        const std::int64_t eb = rs[ib];
        std::int64_t row = i0, rec = g.rec, ngone = g.ngone, kf = g.kf;
        std::int64_t* const gbuf = g.gbuf;
        gchunk = Ghost && kf < g.nforeign && g.gentry[kf] < eb;
        // the touch test of entry e (its ball's values at gp: the packed copy, or nullptr: in x):
        // written to the list, the count advanced by the test
        const auto test = [&](const std::int64_t e, const double* const gp, auto gt) {
            constexpr bool G = decltype(gt)::value;   // (a chunk with packed copies: lghost written)
            if (Prefetch && e + kPrefetchAhead < e_end)   // a bed larger than the caches
                prefetch_ball<false>(NeighborList::other(nb[e + kPrefetchAhead]), x, r, g.grp, v, w, g.F, g.T);
            std::int32_t* const mk = mark + (e - ea);
            row += *mk;   // the rows that ended before this entry
            *mk = 0;
            const std::int32_t raw = nb[e];
            const std::int32_t j = NeighborList::other(raw);
            const Vec3 d = load3(x, row) - (G && gp != nullptr ? load3(gp, 0) : load3(x, j));
            const double rsum = r[row] + r[j];
            const double d2 = norm2(d);
            // (the record flag as a number: as a test, GCC branched on it, and mispredicted
            // it 1.5 times a ball-step)
            const std::int64_t own = static_cast<std::uint32_t>(raw) >> 31;   // (NeighborList::kRecord)
            const std::int64_t here = rec;   // the records before the entry
            rec += own;
            // (apart as a number in a register, opaque to the compiler: else GCC tested it
            // and the flag in two branches, and mispredicted the first 1.2 times a ball-step)
            std::int64_t apart = d2 >= rsum * rsum ? 1 : 0;
            opaque(apart);
            if ((apart & own) != 0) {   // a pair that separated: its record goes after the pass
                nb[e] = raw & ~NeighborList::kRecord;
                gbuf[ngone++] = here;
            }
            // the item: row and entry (as one number: one address for both stores), and the
            // record (here, or ~here without one)
            item[2 * fn] = row << 32 | e;
            item[2 * fn + 1] = here ^ (own - 1);
            if (G) lghost[fn] = gp;
            fn += 1 - apart;
        };
        if (Ghost && gchunk) {
            // the entries of other blocks' balls (gentry, from kf) with their packed copies, the
            // runs between them as in the other chunks
            for (std::int64_t e = ea;;) {
                const std::int64_t ef = kf < g.nforeign ? std::min<std::int64_t>(g.gentry[kf], eb) : eb;
                for (; e < ef; ++e) test(e, nullptr, std::true_type{});
                if (e == eb) break;
                test(e, g.gcopy + 9 * static_cast<std::size_t>(g.gslot[kf++]), std::true_type{});
                ++e;
            }
        } else {
            for (std::int64_t e = ea; e < eb; ++e) test(e, nullptr, std::false_type{});
        }
        mark[eb - ea] = 0;   // (the last row's end, and the empty rows after it)
        g.i = ib;
        g.rec = rec;
        g.ngone = ngone;
        g.kf = kf;
    }
}

// The gather of the batched force pass's ball-wall candidates (compute_forces_impl): the
// touching candidates from g.e on, of the balls below g.iend, into the lanes of B (a batch of
// one contact model; ContactBatch::ov says what its lanes hold).  Every candidate fills the
// next lane, which counts only if it touches (an infinite plane without a hole or a screen,
// most of them, is tested without a branch; a separated candidate's spring is zeroed by a
// select): no branch to mispredict on the touches.  Returns kGatherFull (the batch is full, or
// candidate g.e has another model: the batch runs first) or kGatherDone (no candidate left
// below g.iend); a function of its own for the pointers in registers, as gather_rows.
// Uniform: every ball's group has the wall model g.bk, and the balls one density (the batch's
// mass_r3): no group, model or mass looked up.
struct WallRun {
    // in
    const double* x, * v, * w, * r;
    const std::int32_t* grp, * pair, * wcb, * wcw;
    double* wch;   // the candidates' history (stride H)
    const Wall* walls;
    Particles::Masses m;
    int ng;
    std::int64_t H, e1, iend;
    // in and out: the next candidate, the batch's lanes and model, a touch without a model
    std::int64_t e;
    int nlane, bk;
    bool missing;
};

template <int Hc, bool Uniform>
SEEPDEM_NOINLINE int gather_walls(WallRun& g, ContactBatch& B) {
    const double* const x = g.x, * const v = g.v, * const w = g.w, * const r = g.r;
    const std::int32_t* const grp = g.grp, * const pair = g.pair, * const wcb = g.wcb, * const wcw = g.wcw;
    double* const wch = g.wch;
    const Wall* const walls = g.walls;
    const Particles::Masses m = g.m;
    const int ng = g.ng;
    const std::int64_t H = g.H, e1 = g.e1, iend = g.iend;
    std::int64_t e = g.e;
    int nlane = g.nlane, bk = g.bk;
    bool missing = g.missing;
    int status = kGatherDone;
    for (; e < e1; ++e) {
        const std::int64_t i = wcb[e];
        if (i >= iend) break;
        const int iw = wcw[e];
        const Wall& wl = walls[iw];
        const int k = Uniform ? bk : pair[grp[i] * ng + 0];
        // a batch that is full, or another model's (a candidate of another model that does not
        // touch closes it too: where the groups have wall models of their own, often, and the
        // batches are the shorter for it; the same lanes)
        if (nlane == kContactBatch || (!Uniform && k >= 0 && k != bk && nlane > 0)) {
            status = kGatherFull;
            break;
        }
        bk = k >= 0 ? k : bk;
        double* const he = wch + e * H;
        const double ri = r[i];
        const Vec3 xi = load3(x, i);
        Vec3 nrm{0.0, 0.0, 0.0};
        double ov = 0.0;
        const bool touch = wall_contact(wl, xi, ri, 0.0, nrm, ov);   // (a plane's test without a branch)
        missing |= touch & (k < 0);
        const Vec3 vi = load3(v, i), wi = load3(w, i);
        const int q = nlane;
        B.dx[q] = nrm.x; B.dy[q] = nrm.y; B.dz[q] = nrm.z;
        B.ov[q] = ov;
        B.r1[q] = ri;
        if (!Uniform) B.m1[q] = m(i);
        B.vx[q] = vi.x; B.vy[q] = vi.y; B.vz[q] = vi.z;
        B.w1x[q] = wi.x; B.w1y[q] = wi.y; B.w1z[q] = wi.z;
        B.w2x[q] = wl.vel.x; B.w2y[q] = wl.vel.y; B.w2z[q] = wl.vel.z;
        const double h0 = he[0], h1 = he[1], h2 = he[2];
        B.hx[q] = h0; B.hy[q] = h1; B.hz[q] = h2;
        he[0] = touch ? h0 : 0.0; he[1] = touch ? h1 : 0.0; he[2] = touch ? h2 : 0.0;
        if (Hc == 6) {
            const double h3 = he[3], h4 = he[4], h5 = he[5];
            B.mx[q] = h3; B.my[q] = h4; B.mz[q] = h5;
            he[3] = touch ? h3 : 0.0; he[4] = touch ? h4 : 0.0; he[5] = touch ? h5 : 0.0;
        }
        B.i[q] = static_cast<std::int32_t>(i);
        B.j[q] = iw;
        B.rec[q] = he;
        nlane += (touch & (k >= 0)) ? 1 : 0;
    }
    g.e = e;
    g.nlane = nlane;
    g.bk = bk;
    g.missing = missing;
    return status;
}

bool scalar_fma() {
#if defined(__FMA__)
    return true;
#else
    return false;
#endif
}

template <int Mode, bool Bonds>
void Engine::compute_forces_impl(bool advance) {
    constexpr bool General = Mode == kKernelGeneral;
    // history doubles per entry, known at compile time for the lean instances
    constexpr int Hc = Mode == kKernelPlain ? 3 : (Mode == kKernelRolling ? 6 : 0);
    auto t0 = Clock::now();
    const std::int64_t n = balls.size();
    const int nt = team_size(nthreads);
    const int nw = static_cast<int>(walls.size());
    double* F = balls.force.data();
    double* T = balls.torque.data();
    const double* x = balls.pos.data();
    const double* v = balls.vel.data();
    const double* w = balls.omega.data();
    const double* r = balls.radius.data();
    const Particles::Masses m_all = balls.masses();
    const std::int64_t* ids = balls.id.data();
    const double* applied = balls.applied_force.empty() ? nullptr : balls.applied_force.data();
    const std::int32_t* grp = balls.group.data();
    const std::int32_t* rs = nl.row_start.data();
    std::int32_t* nb = nl.nbr.data();   // the force pass marks and unmarks its own entries
    const std::int32_t* wcb = nl.wc_ball.data();
    double* hist = nl.hist.data();
    const int H = nl.stride;
    const int blanes = batch_lanes;   // (the batched kernel's widest call)
    const ContactParams* models = table.models.data();
    const std::int32_t* pair = table.pair.data();
    const int ng = table.ngroups;
    const bool cbonds = General && table.has_contact_bonds();
    const double h = dt;
    const double now = time;
    const int upd = advance ? 1 : 0;
    // the law of motion of this cycle set the force arrays to the balls' weights and the
    // moments to zero (Engine::cycle)
    const bool preloaded = forces_preloaded_ && advance;
    forces_preloaded_ = false;

    // fluid: cell of every ball (own block), and for the momentum closure the ball volume per
    // cell from per-thread partial sums added in thread order (serial when the grid is large)
    const bool fl = fluid.enabled;
    const bool fmom = fl && fluid.closure == kClosureMomentum;
    const std::int64_t nfc = fl ? fluid.cells() : 0;
    const bool fpart = fmom && nfc * nt <= std::max<std::int64_t>(4 * n, 1 << 16);
    if (fl) {
        fluid.ball_cell.resize(static_cast<std::size_t>(n));
        if (fmom) fluid.vsum.assign(static_cast<std::size_t>(nfc), 0.0);
        if (fpart) fluid.vpart.assign(static_cast<std::size_t>(nfc * nt), 0.0);
    }
    std::int32_t* fcell = fl ? fluid.ball_cell.data() : nullptr;
    const FluidField& ff = fluid;

    if (static_cast<int>(pass_.size()) != nt) pass_.resize(static_cast<std::size_t>(nt));
    wait_by_thread_.assign(static_cast<std::size_t>(nt), 0.0);
    // (each thread adds its time on the wall candidates to its own slot)
    if (t_force_walls_thread.size() < static_cast<std::size_t>(nt)) t_force_walls_thread.resize(nt, 0.0);
    if ((Mode == kKernelPlain || Mode == kKernelRolling) && contact_batch != 0 &&
        static_cast<int>(cbatch_.size()) < nt) {
        cbatch_.resize(static_cast<std::size_t>(nt));
        wbatch_.resize(static_cast<std::size_t>(nt));
    }
    if (static_cast<int>(flat_.size()) < nt) flat_.resize(static_cast<std::size_t>(nt));
    const std::size_t wstride = (static_cast<std::size_t>(nw) * 9 + 15) / 8 * 8;   // (+ a line apart)
    wbuf_.assign(static_cast<std::size_t>(nt) * wstride, 0.0);
    const std::int64_t nwc = static_cast<std::int64_t>(nl.wc_ball.size());
    bool missing_model = false;
    const std::int64_t nbonds = bonds.size();
    const std::int64_t nattached = bonds.attached;
    // some entries carry a bond (an instance of its own: the bond tests compile out of the others)
    constexpr bool anyb = Bonds;
    if (Bonds != (nattached > 0)) throw std::logic_error("compute_forces: the bond instance does not match the bonds");
    const std::int32_t* bb1 = bonds.b1.data();
    const std::int32_t* bb2 = bonds.b2.data();
    double* bstate = bonds.state.data();
    if (upd && nbonds > 0) bonds.keep.resize(static_cast<std::size_t>(nbonds));   // no allocation once sized
    std::uint8_t* bkeep = bonds.keep.data();
    std::int64_t nbroke = 0;

    const double* gacc = preloaded ? nullptr : group_accel();   // (for the fill of the weights)

    // the threads' blocks (several threads): contiguous runs of segments (kSegmentsPerThread
    // a thread, of equal ball counts) with equal shares of the work, estimated per segment
    // from its balls, entries, records (touching pairs) and wall candidates (segment_work),
    // so that a denser part of the bed does not leave a thread idle at the barrier; a function
    // of the list alone (deterministic).  One thread: one block, nothing counted.
    const bool rows = nl.row_start.size() == static_cast<std::size_t>(n) + 1;
    const int nseg = nt > 1 && rows && n > 0 ? static_cast<int>(std::min<std::int64_t>(kSegmentsPerThread * nt, n)) : 0;
    block_start_.assign(nseg > 0 ? static_cast<std::size_t>(nt) + 1 : 0, -1);
    // the other blocks' balls through packed copies (several threads, the batched lean pass)
    const bool ghosts = (Mode == kKernelPlain || Mode == kKernelRolling) && !Bonds && upd && contact_batch != 0 && nseg > 0 &&
                        ghost_copies;
    // the merge of the records by block (several threads, blocks of rows in thread order)
    const bool pmerge = upd && nseg > 0 && block_merge;
    if (pmerge) {
        merge_span_.resize(nt);
    }
    if (ghosts) {
        ghost_ball_.resize(nt);
        ghost_copy_.resize(nt);
    }
    rec_count_.assign(static_cast<std::size_t>(nseg), 0);
    bond_count_.assign(static_cast<std::size_t>(nseg), 0);
    seg_work_.assign(static_cast<std::size_t>(nseg), 0);
    const std::uint8_t* made = made_.empty() ? nullptr : made_.data();

    // one contact model for every pair of ball groups (uni >= 0), no bonds, and the masses of
    // one density (mcoef r^3): the batched gather's Uniform instance, without the per-pair
    // lookups of group, model and mass coefficient (the groups of balls are 1 .. ng - 1,
    // group 0 being the walls', unless a ball is in it)
    int uni = -1, wuni = -1;
    double mcoef = 0.0;
    if constexpr ((Mode == kKernelPlain || Mode == kKernelRolling) && !Bonds) {
        if (upd && contact_batch != 0 && uniform_gather && n > 0 && m_all.m == nullptr) {
            int in0 = 0;   // a ball in group 0 (a flag per ball, or-ed: the loop vectorises)
            if (ng > 1)
                for (std::int64_t i = 0; i < n; ++i) in0 |= grp[i] == 0 ? 1 : 0;
            const int g0 = ng > 1 && in0 == 0 ? 1 : 0;
            uni = pair[g0 * ng + g0];
            for (int a = g0; a < ng && uni >= 0; ++a)
                for (int b = g0; b < ng; ++b)
                    if (pair[a * ng + b] != uni) uni = -1;
            // (the groups past the coefficients were made after the last add_balls: no ball in them)
            const int ncoef = static_cast<int>(std::min<std::size_t>(static_cast<std::size_t>(ng), balls.mass_coef.size()));
            if (g0 >= ncoef) uni = -1;
            else mcoef = m_all.coef[g0];
            for (int a = g0 + 1; a < ncoef && uni >= 0; ++a)
                if (!(m_all.coef[a] == mcoef)) uni = -1;
            // and one wall model for every group of balls (gather_walls' Uniform instance)
            if (uni >= 0) {
                wuni = pair[g0 * ng + 0];
                for (int a = g0 + 1; a < ng && wuni >= 0; ++a)
                    if (pair[a * ng + 0] != wuni) wuni = -1;
            }
        }
    }
    // the arrays' pointers private to each thread: shared ones live in memory and are
    // reloaded after every store that could alias them (the entry loop's hot loads)
    std::int64_t npend = 0;   // a re-evaluation's first touches (see fresh_pending_)
    std::int64_t merge_change = 0;   // (pmerge) the pass's records gained less those lost
    bool merge_any = false;          // (pmerge) some block has separations or first touches
    int team = nt;                   // the team the region ran with (check_team)
#pragma omp parallel num_threads(nt) reduction(|| : missing_model) reduction(+ : nbroke, npend) \
    firstprivate(F, T, x, v, w, r, grp, rs, nb, hist, models, pair, bstate, bkeep)
    {
        const int t = thread_id();
        if (t == 0) team = team_now();
        const Particles::Masses m = m_all;   // (private, as the pointers above)
        PassLists& mine = pass_[t];
        auto& owed = mine.owed;
        auto& broke = mine.breaks;
        auto& gone = mine.gone;
        auto& fresh_at = mine.fresh_at;
        auto& fresh_h = mine.fresh_hist;
        owed.clear();
        broke.clear();
        gone.clear();
        fresh_at.clear();
        fresh_h.clear();
        // the block, its first record and attached bond (the marked entries before it), and its bonds
        std::int64_t i0 = n * t / nt, i1 = n * (t + 1) / nt, rec = 0, bq = 0, nbq = nt == 1 ? nattached : 0;
        bool stale = false;   // (ghosts) the copies' lists are not of this list and these blocks
        if (nseg > 0) {
#pragma omp for schedule(static)
            for (int q = 0; q < nseg; ++q) {
                const std::int64_t a = n * q / nseg, b = n * (q + 1) / nseg;
                std::int64_t c = 0, cb = 0, cm = 0;
                if (anyb) {
                    for (std::int64_t e = rs[a]; e < rs[b]; ++e) {
                        c += NeighborList::owns_record(nb[e]) ? 1 : 0;
                        cb += NeighborList::has_bond(nb[e]) ? 1 : 0;
                    }
                } else {
                    for (std::int64_t e = rs[a]; e < rs[b]; ++e) c += NeighborList::owns_record(nb[e]) ? 1 : 0;
                }
                // (the records made in place for this pass count not in the work: the blocks,
                // and so the sums, are those of the pass without them, compute_forces)
                if (made != nullptr)
                    for (std::int64_t e = rs[a]; e < rs[b]; ++e) cm += made[e];
                rec_count_[q] = c;
                bond_count_[q] = cb;
                const std::int64_t nwq = (std::lower_bound(wcb, wcb + nwc, b) - std::lower_bound(wcb, wcb + nwc, a));
                seg_work_[q] = segment_work(b - a, static_cast<std::int64_t>(rs[b]) - rs[a], c - cm, nwq);
            }   // (the barrier of the loop: every segment is counted)
            // the blocks' bounds: the first segment with at least W q / nt of the work before it
            // (every thread finds the same)
            std::int64_t W = 0;
            for (int q = 0; q < nseg; ++q) W += seg_work_[q];
            auto bound = [&](int q) {
                if (q >= nt) return nseg;
                const std::int64_t want = W / nt * q + W % nt * q / nt;   // W q / nt, without overflow
                std::int64_t acc = 0;
                int sq = 0;
                while (sq < nseg && acc < want) acc += seg_work_[sq++];
                return sq;
            };
            const int s0 = bound(t), s1 = bound(t + 1);
            i0 = n * s0 / nseg;
            i1 = n * s1 / nseg;
            block_start_[t] = i0;   // (the ghosts' and the law of motion's split)
            if (t == nt - 1) block_start_[nt] = i1;
            for (int q = 0; q < s0; ++q) {
                rec += rec_count_[q];
                bq += bond_count_[q];
            }
            for (int q = s0; q < s1; ++q) nbq += bond_count_[q];
            // (every thread finds the same from the bounds it computes itself, without waiting
            // for the others' block_start_; none changes what they read before the next barrier)
            if (ghosts) {
                stale = ghost_builds_ != nl.builds || ghost_bounds_.size() != static_cast<std::size_t>(nt) + 1;
                for (int q = 0; q <= nt && !stale; ++q) stale = ghost_bounds_[q] != n * bound(q) / nseg;
            }
        }
        if (ghosts) {
            if (stale) {
#pragma omp barrier
                // this block's foreign entries: the balls they name (sorted, once each: the
                // slots of the packed copy) and, in entry order, the slot of each
                auto& gb = ghost_ball_[t];
                auto& gs = mine.ghost_slot;
                auto& ge = mine.ghost_entry;
                gs.clear();
                ge.clear();
                for (std::int64_t e = rs[i0]; e < rs[i1]; ++e) {
                    const std::int32_t j = NeighborList::other(nb[e]);
                    if (j < i0 || j >= i1) {
                        gs.push_back(j);
                        ge.push_back(static_cast<std::int32_t>(e));
                    }
                }
                gb.assign(gs.begin(), gs.end());
                std::sort(gb.begin(), gb.end());
                gb.erase(std::unique(gb.begin(), gb.end()), gb.end());
                for (auto& q : gs) q = static_cast<std::int32_t>(std::lower_bound(gb.begin(), gb.end(), q) - gb.begin());
                ghost_copy_[t].resize(9 * gb.size());
                if (t == 0) {
                    ghost_bounds_ = block_start_;
                    ghost_builds_ = nl.builds;
                }
#pragma omp barrier
            }
            // this block's balls that the other blocks name, into their copies
            for (int q = 0; q < nt; ++q) {
                if (q == t) continue;
                const auto& gb = ghost_ball_[q];
                const auto a = std::lower_bound(gb.begin(), gb.end(), static_cast<std::int32_t>(i0)) - gb.begin();
                const auto b = std::lower_bound(gb.begin(), gb.end(), static_cast<std::int32_t>(i1)) - gb.begin();
                double* out = ghost_copy_[q].data();
                for (auto k = a; k < b; ++k) {
                    const std::int64_t s = gb[k];
                    double* o = out + 9 * k;
                    for (int c = 0; c < 3; ++c) {
                        o[c] = x[3 * s + c];
                        o[3 + c] = v[3 * s + c];
                        o[6 + c] = w[3 * s + c];
                    }
                }
            }
#pragma omp barrier
        }
        if (upd && anyb) std::fill(bkeep + bq, bkeep + bq + nbq, std::uint8_t{1});
        if (!preloaded) {   // each ball's weight first, as the law of motion leaves it (preload_weight)
            for (std::int64_t i = i0; i < i1; ++i) preload_weight(F, i, m(i), gacc + 3 * grp[i]);
            std::fill(T + 3 * i0, T + 3 * i1, 0.0);
        }
        if (fl) {
            double* vp = fpart ? fluid.vpart.data() + static_cast<std::size_t>(t) * nfc : nullptr;
            for (std::int64_t i = i0; i < i1; ++i) {
                const std::int64_t c = fluid_cell(ff.lo, ff.h, ff.n, load3(x, i));
                fcell[i] = static_cast<std::int32_t>(c);
                if (vp != nullptr && c >= 0) vp[c] += sphere_volume(r[i]);
            }
        }
        // entry e of a row of ball (xi, ri): its raw value, j, the offset xi - xj, ri + rj, the
        // squared distance, the records before it and its record (nullptr: none; counted)
        struct EntryHead {
            std::int32_t raw, j;
            Vec3 d;
            double rj, rsum, d2;
            std::int64_t here;
            double* he;
        };
        auto entry_head = [&](std::int64_t e, Vec3 xi, double ri) -> EntryHead {
            EntryHead q;
            q.raw = nb[e];
            q.j = NeighborList::other(q.raw);
            q.d = xi - load3(x, q.j);
            q.rj = r[q.j];
            q.rsum = ri + q.rj;
            q.d2 = norm2(q.d);
            q.here = rec;
            q.he = NeighborList::owns_record(q.raw) ? hist + static_cast<std::size_t>(rec++) * (Hc ? Hc : H) : nullptr;
            return q;
        };
        // a pair that separated: its record goes after the pass
        auto drop_record = [&](std::int64_t e, std::int32_t raw, std::int64_t here) {
            nb[e] = raw & ~NeighborList::kRecord;
            gone.push_back(here);
        };
        // a first touch that left history: a record after the pass (in front of old record `here`)
        auto new_record = [&](std::int64_t e, std::int64_t here, const double* hv) {
            nb[e] |= NeighborList::kRecord;
            fresh_at.push_back(here);
            fresh_h.insert(fresh_h.end(), hv, hv + (Hc ? Hc : H));
        };
        // a bond of ball i and j broke (mode) at the contact point of g
        auto record_break = [&](std::int64_t i, std::int64_t j, int mode, Vec3 xi, const ContactGeom& g) {
            const Vec3 cp = xi - g.cr1 * g.n;
            broke.push_back({now, ids[i], ids[j], mode, cp.x, cp.y, cp.z});
        };
        const std::int64_t e_end = rs[i1];              // the block's entries end
        double walls_s = 0.0;   // the time on the wall candidates (into its slot once, after the pass)
        const std::int64_t rec_lo = rec;                // the block's records begin
        const bool prefetch = n >= prefetch_from;
        bool batched = false;
        constexpr bool Lean = Mode == kKernelPlain || Mode == kKernelRolling;
        if constexpr (Lean) batched = upd && contact_batch != 0;
        // the ball-wall candidates of the block (the list is sorted by ball) and this thread's
        // slots of the walls' sums; wbatched: the batched pass takes them as it goes
        double* const wb = wbuf_.data() + static_cast<std::size_t>(t) * wstride;
        const std::int64_t e0 = std::lower_bound(wcb, wcb + nwc, i0) - wcb;
        const std::int64_t e1 = std::lower_bound(wcb, wcb + nwc, i1) - wcb;
        const bool wbatched = batched && wall_batch;
        if constexpr (Lean) if (batched) {
            // The touching (or bonded) pairs of the block's rows, gathered into batches for the
            // vectorised plain kernel (contact/batch.hpp), then scattered back in entry order:
            // every force array sees the same additions in the same order as in the loop below.
            ContactBatch& B = cbatch_[t];
            // the batch's nlanes lanes, of contact model bk (bbond: with the parallel bond)
            auto run_batch = [&](const int nlanes, const int bk, const bool bbond) {
                if (Bonds && bbond) bonded_contact_batch<Mode == kKernelRolling>(B, nlanes, models[bk], h, blanes);
                else plain_contact_batch<Mode == kKernelRolling>(B, nlanes, models[bk], h, blanes);
                // the block and the arrays in locals: the captured ones have escaped, and every
                // store to a force array would reload them
                double* const Fb = F, * const Tb = T;
                const std::int64_t lo = i0, hi = i1;
                Foreign* op = owed.room(static_cast<std::size_t>(nlanes));   // (the lanes owed, in place)
                for (int p = 0; p < nlanes; ++p) {
                    const std::int64_t i = B.i[p], j = B.j[p];
                    if (Bonds && bbond && B.hasb[p] != 0.0) {
                        double* s = bstate + B.bond[p] * kPBState;
                        for (int c = 0; c < kPBState; ++c) s[c] = B.bs[c][p];
                        if (B.broke[p] != 0.0) {
                            bkeep[B.bond[p]] = 0;
                            ++nbroke;
                            nb[B.entry[p]] &= ~NeighborList::kBond;
                            const Vec3 d{B.dx[p], B.dy[p], B.dz[p]};
                            const Vec3 z{0, 0, 0};
                            record_break(i, j, static_cast<int>(B.broke[p]), load3(x, i),
                                         ball_pair_geom(d, std::sqrt(norm2(d)), B.r1[p], B.r2[p], B.m1[p], B.m2[p],
                                                        z, z, z, z));
                        }
                    }
                    if (!Bonds || B.touch[p] != 0.0) {   // (a bonded gap has no contact history)
                        if (double* rp = B.rec[p]; rp != nullptr) {
                            rp[0] = B.hx[p]; rp[1] = B.hy[p]; rp[2] = B.hz[p];
                            if (Hc == 6) {
                                rp[3] = B.mx[p]; rp[4] = B.my[p]; rp[5] = B.mz[p];
                            }
                        } else {
                            const double hs[6] = {B.hx[p], B.hy[p], B.hz[p],
                                                  Hc == 6 ? B.mx[p] : 0.0, Hc == 6 ? B.my[p] : 0.0,
                                                  Hc == 6 ? B.mz[p] : 0.0};
                            if (any_set(hs, Hc)) new_record(B.entry[p], B.here[p], hs);
                        }
                    }
                    // each pair added to both balls as it comes (a sum per row, added when the
                    // row changed, cost a mispredicted branch at most rows: 8-13 % of the pass)
                    const Vec3 f{B.fx[p], B.fy[p], B.fz[p]};
                    add3_packed(Fb, i, f.x, f.y, f.z);
                    add3_packed(Tb, i, B.t1x[p], B.t1y[p], B.t1z[p]);
                    if (j >= lo && j < hi) {
                        add3_packed(Fb, j, -f.x, -f.y, -f.z);
                        add3_packed(Tb, j, B.t2x[p], B.t2y[p], B.t2z[p]);
                    } else {
                        op->k = j;
                        op->f[0] = -f.x; op->f[1] = -f.y; op->f[2] = -f.z;
                        op->t[0] = B.t2x[p]; op->t[1] = B.t2y[p]; op->t[2] = B.t2z[p];
                        ++op;
                    }
                }
                owed.n = static_cast<std::size_t>(op - owed.buf.data());
            };
            // The rows are gathered (gather_rows) in runs that stop where a batch must be
            // evaluated (full, or the next pair has another model); the batch runs between them
            // and the run resumes at the entry after, reloading the row.  So no call lies inside
            // the entry loop (every vector register is clobbered by a call, and the row's values,
            // live across it, sat on the stack), and the separations go into `gone` by index (each
            // entry drops at most one record: a run covers as many entries as there is room, and
            // the room grows with the separations, kGatherRoomMin ahead of them).
            B.mass_r3 = uni >= 0;   // (Uniform: the kernel computes the masses)
            B.mcoef = mcoef;
            GatherRun g{x, v, w, r, grp, rs, pair, nb, hist, models, bstate, F, T, m, uni, ng, i1, e_end,
                        i0, i1, ghosts ? ghost_copy_[t].data() : nullptr, ghosts ? mine.ghost_slot.data() : nullptr, 0,
                        gone.data(), static_cast<std::int64_t>(gone.size()),
                        i0, rs[i0], rec, bq, static_cast<std::int64_t>(gone.size()), 0, uni, false, false, 0, -1, false};
            // the flat gather's chunk (gather_flat): room for flat_chunk entries, or a longer
            // row (then for the rest of the pass), never more than the block has
            const bool flat = uni >= 0 && flat_gather;
            const std::int64_t block_entries = std::max<std::int64_t>(1, static_cast<std::int64_t>(rs[i1]) - rs[i0]);
            FlatChunk& fc = flat_[t];
            auto size_chunk = [&](std::int64_t cap) {
                fc.mark.assign(static_cast<std::size_t>(cap) + 1, 0);
                fc.item.resize(2 * static_cast<std::size_t>(cap));
                fc.ghost.resize(ghosts ? static_cast<std::size_t>(cap) : 0);
                g.fmark = fc.mark.data();
                g.fitem = fc.item.data();
                g.fghost = fc.ghost.data();
                g.fcap = cap;
            };
            if (flat) {   // (within the capacity of the last pass: no allocation)
                size_chunk(std::min(std::max<std::int64_t>(flat_chunk, 1), block_entries));
                if (t == 0) ++flat_passes;
            }
            g.fn = g.fc = 0;
            g.fgchunk = false;
            g.gentry = ghosts ? mine.ghost_entry.data() : nullptr;
            g.nforeign = ghosts ? static_cast<std::int64_t>(mine.ghost_entry.size()) : 0;
            // wbatched: the block's ball-wall candidates through the batched kernel
            // (wall_contact_batch), taken as the pass goes: the gather stops after every
            // wall_rows rows of the block (g.i1), the lanes so far run, and the candidates of
            // those rows' balls go into batch W (gather_walls) while the balls' lines are still in
            // the caches (taken after the block, they came from its last level); each batch is
            // scattered in candidate order, to the ball and to its wall's sums.  The takes fall
            // at the same rows for every gather (flat or row by row, Uniform or not), wherever
            // its batches close: the same additions in the same order.
            ContactBatch& W = wbatch_[t];
            WallRun wr{x, v, w, r, grp, pair, wcb, nl.wc_wall.data(), nl.wc_hist.data(), walls.data(), m, ng,
                       H, e1, i0, e0, 0, wuni, false};
            if (wbatched) {
                W.mass_r3 = wuni >= 0;   // (Uniform: the kernel computes the masses)
                W.mcoef = mcoef;
                if (t == 0) ++wall_batch_passes;
            }
            const std::int64_t wrows = std::max<std::int64_t>(1, wall_rows);
            if (wbatched) g.i1 = std::min(i1, i0 + wrows);
            auto run_walls = [&]() {
                wall_contact_batch<Mode == kKernelRolling>(W, wr.nlane, models[wr.bk], h, blanes);
                // (the arrays in locals, as in run_batch)
                double* const Fb = F, * const Tb = T;
                const double* const xb = x;
                const Wall* const w0 = walls.data();
                const int nlanes = wr.nlane;
                // the sums of the wall of the run of lanes (WallSums: the same additions)
                int cw = W.j[0];
                WallSums ws;
                ws.load(wb + cw * 9);
                Vec3 wpos = w0[cw].pos, wn = w0[cw].normal;
                for (int p = 0; p < nlanes; ++p) {
                    const std::int64_t i = W.i[p];
                    if (const int iw = W.j[p]; iw != cw) {
                        ws.store(wb + cw * 9);
                        cw = iw;
                        ws.load(wb + cw * 9);
                        wpos = w0[cw].pos;
                        wn = w0[cw].normal;
                    }
                    double* he = W.rec[p];
                    he[0] = W.hx[p]; he[1] = W.hy[p]; he[2] = W.hz[p];
                    if (Hc == 6) {
                        he[3] = W.mx[p]; he[4] = W.my[p]; he[5] = W.mz[p];
                    }
                    const Vec3 f{W.fx[p], W.fy[p], W.fz[p]};
                    add3_packed(Fb, i, f.x, f.y, f.z);
                    add3_packed(Tb, i, W.t1x[p], W.t1y[p], W.t1z[p]);
                    ws.add(wpos, wn, load3(xb, i), {W.dx[p], W.dy[p], W.dz[p]}, W.r1[p] - 0.5 * W.ov[p], f,
                           {W.t2x[p], W.t2y[p], W.t2z[p]}, W.kn[p], W.fne[p]);
                }
                ws.store(wb + cw * 9);
                wr.nlane = 0;
            };
            // the candidates of the balls below iend (all: flush the last batch too), timed
            auto walls_upto = [&](const std::int64_t iend, const bool all) {
                const auto tw = Clock::now();
                wr.iend = iend;
                if (wuni >= 0)
                    while (gather_walls<Hc, true>(wr, W) == kGatherFull) run_walls();
                else
                    while (gather_walls<Hc, false>(wr, W) == kGatherFull) run_walls();
                if (all && wr.nlane > 0) run_walls();
                walls_s += seconds_since(tw);
            };
            for (;;) {
                const int st =
                    flat ? (ghosts ? (prefetch ? gather_flat<Hc, true, true>(g, B) : gather_flat<Hc, false, true>(g, B))
                                   : (prefetch ? gather_flat<Hc, true, false>(g, B) : gather_flat<Hc, false, false>(g, B))) :
                    ghosts ? (uni >= 0 ? (prefetch ? gather_rows<Hc, false, true, true, true>(g, B)
                                                   : gather_rows<Hc, false, false, true, true>(g, B))
                                       : (prefetch ? gather_rows<Hc, false, true, false, true>(g, B)
                                                   : gather_rows<Hc, false, false, false, true>(g, B)))
                           : (uni >= 0 ? (prefetch ? gather_rows<Hc, false, true, true, false>(g, B)
                                                   : gather_rows<Hc, false, false, true, false>(g, B))
                                       : (prefetch ? gather_rows<Hc, Bonds, true, false, false>(g, B)
                                                   : gather_rows<Hc, Bonds, false, false, false>(g, B)));
                if (st == kGatherDone) {
                    if (g.i1 >= i1) break;
                    // a take: the lanes so far, then the walls of the balls before row g.i1
                    if (g.nlane > 0) run_batch(g.nlane, g.bk, g.bbond);
                    g.nlane = 0;
                    walls_upto(g.i1, false);
                    g.i1 = std::min(i1, g.i1 + wrows);
                    continue;
                }
                if (st == kGatherChunk) {   // a row longer than the chunk: room for it
                    size_chunk(std::max<std::int64_t>(std::min(2 * g.fcap, block_entries),
                                                      static_cast<std::int64_t>(rs[g.i + 1]) - rs[g.i]));
                    continue;
                }
                if (st == kGatherRoom) {
                    // grown only where the row does not fit or the room ahead is short (a run
                    // through a loose bed, which fills batches slowly, stops at every end of its
                    // room: growing then would size `gone` by the entries, not the separations)
                    const std::int64_t need = g.ngone + (rs[g.i + 1] - g.e);
                    if (need > g.gcap || g.gcap - g.ngone < kGatherRoomMin) {
                        gone.resize(std::max<std::size_t>(2 * gone.size(),
                                                          static_cast<std::size_t>(need + kGatherRoomMin)));
                        g.gbuf = gone.data();
                        g.gcap = static_cast<std::int64_t>(gone.size());
                    }
                    continue;
                }
                run_batch(g.nlane, g.bk, g.bbond);
                g.nlane = 0;
                if (st == kGatherSwitch) {   // the waiting lane opens the next batch
                    B.copy_lane(g.wq, 0);
                    g.nlane = 1;
                    g.bk = g.nk;
                    g.bbond = g.nkb;
                }
            }
            missing_model = missing_model || g.missing_model;
            gone.resize(static_cast<std::size_t>(g.ngone));
            rec = g.rec;
            if (g.nlane > 0) run_batch(g.nlane, g.bk, g.bbond);
            if (wbatched) {
                walls_upto(i1, true);
                missing_model = missing_model || wr.missing;
            }
        }
        if (!batched) {
            for (std::int64_t i = i0; i < i1; ++i) {
                const Vec3 xi = load3(x, i), vi = load3(v, i), wi = load3(w, i);
                const double ri = r[i], mi = m(i);
                const int gi = grp[i];
                for (std::int64_t e = rs[i]; e < rs[i + 1]; ++e) {
                    if (prefetch && e + kPrefetchAhead < e_end)
                        prefetch_ball(NeighborList::other(nb[e + kPrefetchAhead]), x, r, grp, v, w, F, T);
                    const auto [raw, j, d, rj, rsum, d2, here, he0] = entry_head(e, xi, ri);
                    double* he = he0;
                    // the parallel bond of the pair, if any (attached bonds run in entry order)
                    const std::int64_t qb = (anyb && NeighborList::has_bond(raw)) ? bq++ : -1;
                    const bool apart = d2 >= rsum * rsum && !(cbonds && he != nullptr && he[kHistBond] == 1.0);
                    if (apart) {
                        if (upd && he != nullptr) drop_record(e, raw, here);
                        if (qb < 0) continue;   // (a bond holds it across the gap: on to the bond)
                    }
                    const int k = pair[gi * ng + grp[j]];
                    if (k < 0) {
                        missing_model = missing_model || !apart;   // a bond without a model is inert
                        continue;
                    }
                    const ContactGeom g =
                        ball_pair_geom(d, std::sqrt(d2), ri, rj, mi, m(j), vi, load3(v, j), wi, load3(w, j));
                    ContactResult c;
                    if (!apart) {
                        // a first touch runs on zeros; what it leaves becomes a record after the pass
                        double fresh[kHistMax];
                        if (he == nullptr) {
                            for (int q = 0; q < (Hc ? Hc : H); ++q) fresh[q] = 0.0;
                            he = fresh;
                            npend += upd ? 0 : 1;
                        }
                        c = evaluate_contact<Mode>(models[k], g, he, h, upd);
                        if (he == fresh && upd && any_set(fresh, Hc ? Hc : H)) new_record(e, here, fresh);
                        if (c.broke && upd) record_break(i, j, c.broke, xi, g);
                    }
                    if (Bonds && qb >= 0 && models[k].bond == kBondParallel) {
                        // the bond in parallel with the contact, from the same geometry
                        const BondPart b = parallel_bond_part(models[k], g, bstate + qb * kPBState, h, upd);
                        if (b.broke) {
                            if (upd) {
                                bkeep[qb] = 0;
                                ++nbroke;
                                nb[e] &= ~NeighborList::kBond;
                                record_break(i, j, b.broke, xi, g);
                            }
                        } else if (Mode == kKernelPlain) {
                            // the plain contact's moments are its shear force's lever arms: one
                            // product for both shear forces
                            const Vec3 ft = c.fs + b.fs;
                            const Vec3 nx = cross(g.n, ft);
                            c.f = (c.fn + b.fn) * g.n + ft;
                            c.t1 = b.m - g.cr1 * nx;
                            c.t2 = -(g.cr2 * nx) - b.m;
                        } else {
                            const Vec3 nx = cross(g.n, b.fs);
                            c.f = c.f + (b.fn * g.n + b.fs);
                            c.t1 = c.t1 + (b.m - g.cr1 * nx);
                            c.t2 = c.t2 + (-(g.cr2 * nx) - b.m);
                        }
                    }
                    add3(F, i, c.f);
                    add3(T, i, c.t1);
                    if (j >= i0 && j < i1) {
                        add3(F, j, -c.f);
                        add3(T, j, c.t2);
                    } else {
                        owed.push({j, {-c.f.x, -c.f.y, -c.f.z}, {c.t2.x, c.t2.y, c.t2.z}});
                    }
                }
            }
        }
        // parallel bonds without a neighbour entry, of the balls of this block (sorted by b1)
        if (nbonds > nattached) {
            const std::int64_t q0 = std::lower_bound(bb1 + nattached, bb1 + nbonds, i0) - bb1;
            const std::int64_t q1 = std::lower_bound(bb1 + nattached, bb1 + nbonds, i1) - bb1;
            if (upd) std::fill(bkeep + q0, bkeep + q1, std::uint8_t{1});
            for (std::int64_t q = q0; q < q1; ++q) {
                const std::int64_t i = bb1[q], j = bb2[q];
                const int k = pair[grp[i] * ng + grp[j]];
                if (k < 0 || models[k].bond != kBondParallel) continue;   // inert under this table
                const Vec3 d = load3(x, i) - load3(x, j);
                const ContactGeom g = ball_pair_geom(d, std::sqrt(norm2(d)), r[i], r[j], m(i), m(j), load3(v, i),
                                                     load3(v, j), load3(w, i), load3(w, j));
                const ContactResult c = evaluate_parallel_bond(models[k], g, bstate + q * kPBState, h, upd);
                if (c.broke) {
                    if (upd) {
                        bkeep[q] = 0;
                        ++nbroke;
                        record_break(i, j, c.broke, load3(x, i), g);
                    }
                    continue;
                }
                add3(F, i, c.f);
                add3(T, i, c.t1);
                if (j >= i0 && j < i1) {
                    add3(F, j, -c.f);
                    add3(T, j, c.t2);
                } else {
                    owed.push({j, {-c.f.x, -c.f.y, -c.f.z}, {c.t2.x, c.t2.y, c.t2.z}});
                }
            }
        }
        // ball-wall candidates of the balls of this block, unless the batched pass took them as
        // it went (walls_upto)
        if (!wbatched) {
            const auto twc = Clock::now();
            for (std::int64_t e = e0; e < e1; ++e) {
                const std::int64_t i = wcb[e];
                const int iw = nl.wc_wall[e];
                const Wall& wl = walls[iw];
                double* he = nl.wc_hist.data() + e * H;
                const double ri = r[i];
                Vec3 nrm;
                double ov;
                if (!wall_contact(wl, load3(x, i), ri, 0.0, nrm, ov)) {
                    if (upd) clear_history(he, Hc ? Hc : H);
                    continue;
                }
                const int k = pair[grp[i] * ng + 0];
                if (k < 0) {
                    missing_model = true;
                    continue;
                }
                // (the length scale is for a re-evaluation's slip test only, at_limit)
                const ContactGeom g = ball_wall_geom(nrm, ov, ri, m(i), load3(v, i), load3(w, i), wl.vel,
                                                     upd ? 0.0 : wall_length_scale(wl, load3(x, i)));
                const ContactResult c = evaluate_contact<Mode>(models[k], g, he, h, upd);
                add3(F, i, c.f);
                add3(T, i, c.t1);
                WallSums ws;
                ws.load(wb + iw * 9);
                ws.add(wl.pos, wl.normal, load3(x, i), g.n, g.cr1, c.f, c.t2, c.kn, c.fn_el);
                ws.store(wb + iw * 9);
            }
            walls_s += seconds_since(twc);
        }
        t_force_walls_thread[t] += walls_s;
        // (the block merge's span: this block's records and their change, known to the others
        // after the barrier)
        if (pmerge)
            merge_span_[t] = {rec_lo, rec - rec_lo,
                              static_cast<std::int64_t>(fresh_at.size()) - static_cast<std::int64_t>(gone.size())};
        {
            const auto tw = nt > 1 ? Clock::now() : t0;
#pragma omp barrier
            if (nt > 1) wait_by_thread_[t] = seconds_since(tw);
        }
        if (fmom) {
            if (fpart) {
                for (std::int64_t c = nfc * t / nt; c < nfc * (t + 1) / nt; ++c) {
                    double sum = 0.0;
                    for (int q = 0; q < nt; ++q) sum += fluid.vpart[static_cast<std::size_t>(q) * nfc + c];
                    fluid.vsum[c] = sum;
                }
            } else if (t == 0) {
                for (std::int64_t i = 0; i < n; ++i)
                    if (fcell[i] >= 0) fluid.vsum[fcell[i]] += sphere_volume(r[i]);
            }
#pragma omp barrier
        }
        // what the other threads owe this block, in thread order; then the applied and the fluid
        // forces (the weights came first); its own list owes only the others' balls
        for (int q = 0; q < nt; ++q)
            if (q != t)
                for (const Foreign& o : pass_[q].owed)
                    if (o.k >= i0 && o.k < i1) {
                        for (int c = 0; c < 3; ++c) {
                            F[3 * o.k + c] += o.f[c];
                            T[3 * o.k + c] += o.t[c];
                        }
                    }
        if (applied != nullptr)
            for (std::int64_t k = 3 * i0; k < 3 * i1; ++k) F[k] += applied[k];
        // the fluid force last, in its own pass (coupling/fluid_kernel.hpp: batched and vectorised
        // for the drag laws): per ball the same sum, in the same order, as when added in the loop above
        if (fl) add_fluid_forces(ff, i0, i1, fcell, x, v, r, F);
        if (pmerge) {
#pragma omp single
            {
                for (int q = 0; q < nt; ++q) {
                    merge_change += merge_span_[q][2];
                    merge_any = merge_any || !pass_[q].gone.empty() || !pass_[q].fresh_at.empty();
                }
                if (merge_change > 0) nl.resize_records(nl.num_records() + merge_change);
            }   // (a barrier: the history has its room)
        }
        if (pmerge && merge_any) {
            // this step's separations and first touches, each block's by its thread (the same
            // records as merge_records; the blocks' ends through a stage, after a barrier)
            std::int64_t shift = 0;
            for (int q = 0; q < t; ++q) shift += merge_span_[q][2];
            nl.merge_block(merge_span_[t][0], merge_span_[t][1], shift, gone, fresh_at, fresh_h, mine.merge_runs,
                           mine.merge_stage, mine.merge_stage_at);
#pragma omp barrier
            nl.merge_block_finish(mine.merge_stage, mine.merge_stage_at);
        }
    }
    check_team(team, nt, "force pass");
    for (int iw = 0; iw < nw; ++iw) {
        Wall& wl = walls[iw];
        double a[9] = {0, 0, 0, 0, 0, 0, 0, 0, 0};
        for (int t = 0; t < nt; ++t)
            for (int c = 0; c < 9; ++c) a[c] += wbuf_[static_cast<std::size_t>(t) * wstride + iw * 9 + c];
        wl.force = {a[0], a[1], a[2]};
        wl.moment = {a[3], a[4], a[5]};
        wl.kn_sum = a[6];
        wl.contacts = static_cast<int>(a[7]);
        wl.fn_elastic = a[8];
    }
    // the records of this step's separations go, its first touches get theirs (in entry order)
    if (pmerge) {
        if (merge_change < 0) nl.resize_records(nl.num_records() + merge_change);
    } else if (upd) {
        pieces_gone_.clear();
        pieces_fresh_.clear();
        pieces_hist_.clear();
        for (const PassLists& p : pass_) {
            pieces_gone_.push_back(&p.gone);
            pieces_fresh_.push_back(&p.fresh_at);
            pieces_hist_.push_back(&p.fresh_hist);
        }
        nl.merge_records(pieces_gone_.data(), pieces_fresh_.data(), pieces_hist_.data(), nt);
    }
    // keep the per-thread buffers' memory in proportion to their use
    for (PassLists& p : pass_) {
        OwedList& f = p.owed;
        if (f.buf.size() > 4 * f.n + 1024) {
            f.buf.resize(f.n);
            f.buf.shrink_to_fit();
        }
        // (+ 4096: the room for separations, kGatherRoomMin and more, stays from pass to pass)
        for (auto* l : {&p.gone, &p.fresh_at})
            if (l->capacity() > 4 * l->size() + 4096) std::vector<std::int64_t>(*l).swap(*l);
        if (p.fresh_hist.capacity() > 4 * p.fresh_hist.size() + 4096) std::vector<double>(p.fresh_hist).swap(p.fresh_hist);
        if (p.breaks.capacity() > 4 * p.breaks.size() + 4096) std::vector<BondBreak>(p.breaks).swap(p.breaks);
    }
    for (const PassLists& p : pass_) breaks.insert(breaks.end(), p.breaks.begin(), p.breaks.end());
    if (nbroke > 0) bonds.compact(bkeep);   // broken parallel bonds leave the list (in order: deterministic)
    if (!upd) fresh_pending_ = npend;
    forces_valid_ = true;
    t_force += seconds_since(t0);
    if (nt > 1) {   // (the wait by thread)
        if (t_force_wait_thread.size() < static_cast<std::size_t>(nt)) t_force_wait_thread.resize(nt, 0.0);
        for (int q = 0; q < nt; ++q) t_force_wait_thread[q] += wait_by_thread_[q];
    }
    if (missing_model)
        throw std::runtime_error("two groups touch that have no contact model between them: call set_contact");
}

void Engine::make_touch_records() {
    const std::int64_t n = balls.size();
    if (nl.row_start.size() != static_cast<std::size_t>(n) + 1) return;
    const double* x = balls.pos.data();
    const double* r = balls.radius.data();
    const std::int32_t* rs = nl.row_start.data();
    std::int32_t* nb = nl.nbr.data();
    // the force pass's touch test (an entry it finds apart only drops the record again)
    const auto touches = [&](std::int64_t i, std::int32_t raw) {
        const std::int64_t j = NeighborList::other(raw);
        const double rsum = r[i] + r[j];
        return !(norm2(load3(x, i) - load3(x, j)) >= rsum * rsum);
    };
    std::int64_t add = 0;
    for (std::int64_t i = 0; i < n; ++i)
        for (std::int64_t e = rs[i]; e < rs[i + 1]; ++e)
            if (!NeighborList::owns_record(nb[e]) && touches(i, nb[e])) ++add;
    if (add == 0) return;
    records_premade += add;
    const std::size_t S = static_cast<std::size_t>(nl.stride);
    const std::int64_t nold = nl.num_records();
    nl.hist.reserve((static_cast<std::size_t>(nold + add)) * S);
    nl.hist.resize((static_cast<std::size_t>(nold + add)) * S);
    made_.assign(static_cast<std::size_t>(rs[n]), 0);
    // from the end: a record moves up by the records made before it (never onto one still to move)
    double* h = nl.hist.data();
    std::int64_t src = nold, dst = nold + add;
    for (std::int64_t i = n - 1; i >= 0; --i)
        for (std::int64_t e = rs[i + 1] - 1; e >= rs[i]; --e) {
            if (NeighborList::owns_record(nb[e])) {
                --src;
                --dst;
                if (dst != src) std::copy(h + src * S, h + (src + 1) * S, h + dst * S);
            } else if (touches(i, nb[e])) {
                --dst;
                std::fill(h + dst * S, h + (dst + 1) * S, 0.0);
                nb[e] |= NeighborList::kRecord;
                made_[e] = 1;
            }
        }
}

void Engine::drop_unused_made_records() {
    // a made record that the pass left at zero goes (a first touch on the fresh path makes
    // a record only when its history is set): the list is then as without make_touch_records
    if (made_.empty()) return;   // (none made)
    const int S = nl.stride;
    std::int32_t* nb = nl.nbr.data();
    const double* h = nl.hist.data();
    std::vector<std::int64_t> gone;
    std::int64_t rec = 0;
    for (std::size_t e = 0; e < made_.size(); ++e) {
        if (!NeighborList::owns_record(nb[e])) continue;
        if (made_[e] != 0 && !any_set(h + rec * S, S)) {
            nb[e] &= ~NeighborList::kRecord;
            gone.push_back(rec);
        }
        ++rec;
    }
    std::vector<std::uint8_t>().swap(made_);
    nl.merge_records(gone, {}, {});
}

void Engine::compute_forces(bool advance) {
    // Before an advancing pass that would meet many first touches (after add_balls every
    // contact is one), their records are made in place, at zero: the pass then writes their
    // history into them instead of gathering it per thread (and merging it into a second
    // history array), which on the 2,000,000-ball bed raised the peak memory by a third.
    // The forces and the records after the pass are the same either way.
    const bool premake = advance && fresh_pending_ >= premake_from;
    fresh_pending_ = 0;
    if (premake) make_touch_records();
    try {
        compute_forces_dispatch(advance);
    } catch (...) {
        if (premake) drop_unused_made_records();
        throw;
    }
    if (premake) drop_unused_made_records();
}

void Engine::compute_forces_dispatch(bool advance) {
    int mode = kKernelPlain;
    for (const auto& m : table.models) mode = std::max(mode, kernel_mode(m));
    // the lean instances assume their own history stride
    if ((mode == kKernelPlain && nl.stride != 3) || (mode == kKernelRolling && nl.stride != 6)) mode = kKernelGeneral;
    const bool b = bonds.attached > 0;
    switch (mode) {
        case kKernelPlain:
            b ? compute_forces_impl<kKernelPlain, true>(advance) : compute_forces_impl<kKernelPlain, false>(advance);
            break;
        case kKernelRolling:
            b ? compute_forces_impl<kKernelRolling, true>(advance) : compute_forces_impl<kKernelRolling, false>(advance);
            break;
        default:
            b ? compute_forces_impl<kKernelGeneral, true>(advance) : compute_forces_impl<kKernelGeneral, false>(advance);
            break;
    }
}

void Engine::cycle(std::int64_t nsteps) {
    ensure_forces();
    const int nt = team_size(nthreads);
    const double h = dt;
    double skin = nl.skin;
    for (std::int64_t s = 0; s < nsteps; ++s) {
        auto t0 = Clock::now();
        const std::int64_t n = balls.size();   // outlets may remove balls
        double maxd2 = 0.0;
        double* x = balls.pos.data();
        double* v = balls.vel.data();
        double* w = balls.omega.data();
        double* F = balls.force.data();
        double* T = balls.torque.data();
        const double* r = balls.radius.data();
        const Particles::Masses m = balls.masses();
        const std::uint8_t* fx = balls.fixed.empty() ? nullptr : balls.fixed.data();
        const float* ref = nl.pos_at_build.data();
        const double alpha = local_damping;
        const double* gacc = group_accel();
        // Each thread moves the balls of its block of the last force pass: the forces it
        // computed, and the positions it and the ghost copies read next, stay in its caches
        // (any split gives the same numbers).
        const bool own = nt > 1 && block_start_.size() == static_cast<std::size_t>(nt) + 1 && block_start_[nt] == n;
        int team = nt;   // (check_team)
#pragma omp parallel num_threads(nt) reduction(max : maxd2)
        {
            const int t = thread_id();
            if (t == 0) team = team_now();
            const std::int64_t a = own ? block_start_[t] : n * t / nt, b = own ? block_start_[t + 1] : n * (t + 1) / nt;
            if (fx == nullptr) {   // the common case: blocks of balls through the vectorised update
                for (std::int64_t i = a; i < b; i += kLeapfrogBlock) {
                    const int nb = static_cast<int>(std::min<std::int64_t>(kLeapfrogBlock, b - i));
                    maxd2 = alpha == 0.0 ? leapfrog_block<false>(i, nb, x, v, w, F, T, r, m, gacc, ref, alpha, h, maxd2)
                                         : leapfrog_block<true>(i, nb, x, v, w, F, T, r, m, gacc, ref, alpha, h, maxd2);
                }
            } else {
                for (std::int64_t i = a; i < b; ++i) {
                    const double d2 = leapfrog_ball(i, x, v, w, F, T, r, m(i), fx, ref, alpha, h);
                    maxd2 = d2 > maxd2 ? d2 : maxd2;
                    preload_weight(F, i, m(i), gacc + 3 * m.grp[i]);
                    for (int c = 0; c < 3; ++c) T[3 * i + c] = 0.0;
                }
            }
        }
        check_team(team, nt, "law of motion");
        // the forces were used up and set to the weights: the step's force pass adds onto them
        // without a fill of its own (sorting, rebuilding and deleting balls carry them along)
        forces_preloaded_ = true;
        forces_valid_ = false;
        double maxw = 0.0;
        for (auto& wl : walls) {
            wl.pos = wl.pos + h * wl.vel;
            maxw = std::max(maxw, std::sqrt(norm2(wl.pos - wl.pos_at_build)));
        }
        time += h;
        ++step;
        t_integrate += seconds_since(t0);
        if (!outlets.empty() && step % std::max(1, outlet_interval) == 0) {
            const std::int64_t before = balls.size();
            apply_outlets();
            if (balls.size() != before) {
                // the deletion rebuilt the list and moved the arrays: start the step's
                // force evaluation from the new state
                compute_forces(true);
                for (auto& wl : walls)
                    if (wl.servo) wl.vel = servo_velocity(wl, h);
                continue;
            }
        }
        const double maxd = std::sqrt(maxd2) + nl.ref_error;
        const double used = std::max(2.0 * maxd, maxd + maxw);
        bool build = used > skin;
        if (auto_skin) {
            const std::int64_t since = step - step_at_build_;
            if (build) {
                nl.skin = optimal_skin(used, since);
            } else if (since % kSkinCheck == 0) {
                const double s = optimal_skin(used, since);
                if (s < 0.5 * skin) {
                    nl.skin = s;
                    build = true;
                }
            }
            skin = nl.skin;
        }
        if (build) {
            if (sort_interval > 0 && nl.builds % sort_interval == 0) {
                sort_now();
            } else {
                rebuild(nullptr);
            }
        }
        compute_forces(true);
        for (auto& wl : walls)
            if (wl.servo) wl.vel = servo_velocity(wl, h);
    }
}

double Engine::critical_timestep() {
    ensure_forces();
    const std::int64_t n = balls.size();
    std::vector<double> kt(n, 0.0), kr(n, 0.0);
    // dashpot ratios acting on the normal and on the shear springs
    auto betas = [](const ContactParams& p, double& bn, double& bs) {
        bn = bs = 0.0;
        if (p.damping == kDampViscous) {
            bn = p.beta_n;
            bs = p.beta_s;
        } else if (p.damping == kDampTsuji) {
            const double le = std::log(p.restitution);
            bn = bs = std::sqrt(5.0 / 6.0) * -le / std::sqrt(le * le + kPi * kPi);
        }
    };
    auto add = [&](std::int64_t i, const ContactParams& p, double kn, double ks, double arm, double reff) {
        double bn, bs;
        betas(p, bn, bs);
        kt[i] += std::max(damped_stiffness(kn, bn), damped_stiffness(ks, bs));
        double krot = ks * arm * arm;
        if (p.rolling == kRollRRLinear) krot += ks * reff * reff;
        kr[i] += damped_stiffness(krot, bs);
    };
    const double* x = balls.pos.data();
    std::int64_t rec = 0;   // records before entry e
    for (std::int64_t i = 0; i < n; ++i)
        for (std::int64_t e = nl.row_start[i]; e < nl.row_start[i + 1]; ++e) {
            const std::int64_t j = NeighborList::other(nl.nbr[e]);
            const double* he = NeighborList::owns_record(nl.nbr[e]) ? &nl.hist[(rec++) * nl.stride] : nullptr;
            const double dist = std::sqrt(norm2(load3(x, i) - load3(x, j)));
            const double ov = balls.radius[i] + balls.radius[j] - dist;
            const int k = table.index(balls.group[i], balls.group[j]);
            const bool bonded = table.models.size() && k >= 0 && table.models[k].bond == kBondContact &&
                                he != nullptr && he[kHistBond] == 1.0;
            if ((ov <= 0.0 && !bonded) || k < 0) continue;
            const ContactParams& p = table.models[k];
            double kn, ks;
            contact_stiffness(p, balls.radius[i], balls.radius[j], ov, kn, ks);
            const double reff = effective_radius(balls.radius[i], balls.radius[j]);
            add(i, p, kn, ks, balls.radius[i] - 0.5 * ov, reff);
            add(j, p, kn, ks, balls.radius[j] - 0.5 * ov, reff);
        }
    // parallel bonds: springs in parallel with the contact (kn_b A, ks_b A; bending and
    // twisting through the rotational stiffness kn_b I and ks_b J)
    for (std::int64_t q = 0; q < bonds.size(); ++q) {
        const std::int64_t i = bonds.b1[q], j = bonds.b2[q];
        const int k = table.index(balls.group[i], balls.group[j]);
        if (k < 0 || table.models[k].bond != kBondParallel) continue;
        const ContactParams& p = table.models[k];
        const double rb = p.pb_radmult * std::min(balls.radius[i], balls.radius[j]);
        const double area = kPi * rb * rb, ib = 0.25 * kPi * rb * rb * rb * rb;
        const double kn = p.pb_kn * area, ks = p.pb_ks * area;
        for (const std::int64_t b : {i, j}) {
            kt[b] += std::max(kn, ks);
            const double arm = balls.radius[b];
            kr[b] += ks * arm * arm + std::max(p.pb_kn * ib, 2.0 * p.pb_ks * ib);
        }
    }
    for (std::size_t e = 0; e < nl.wc_ball.size(); ++e) {
        const std::int64_t i = nl.wc_ball[e];
        Vec3 nrm;
        double ov;
        const int k = table.index(balls.group[i], 0);
        if (k < 0 || !wall_contact(walls[nl.wc_wall[e]], load3(x, i), balls.radius[i], 0.0, nrm, ov)) continue;
        const ContactParams& p = table.models[k];
        double kn, ks;
        contact_stiffness(p, balls.radius[i], 0.0, ov, kn, ks);
        add(i, p, kn, ks, balls.radius[i] - 0.5 * ov, balls.radius[i]);
    }
    double best = std::numeric_limits<double>::infinity();
    for (std::int64_t i = 0; i < n; ++i) {
        const double ri = balls.radius[i], mi = balls.mass_of(i);
        if (kt[i] == 0.0) {
            // no contact now: one contact with a ball of its own kind (or a wall); a Hertz
            // contact is rated at an overlap of 1 % of the radius
            int g = balls.group[i];
            int k = table.index(g, g);
            double r2 = ri;
            if (k < 0) {
                k = table.index(g, 0);
                r2 = 0.0;
            }
            if (k < 0) continue;
            const ContactParams& p = table.models[k];
            double kn, ks;
            contact_stiffness(p, ri, r2, 0.01 * ri, kn, ks);
            add(i, p, kn, ks, ri, effective_radius(ri, r2));
        }
        if (kt[i] > 0.0) best = std::min(best, std::sqrt(mi / kt[i]));
        if (kr[i] > 0.0) best = std::min(best, std::sqrt(Particles::inertia(mi, ri) / kr[i]));
    }
    std::vector<double>().swap(kt);
    std::vector<double>().swap(kr);
    release_heap(static_cast<std::size_t>(n) * 16);
    return best;
}

ContactRecords Engine::contacts() {
    ensure_forces();
    ContactRecords out;
    const std::int64_t n = balls.size();
    const double* x = balls.pos.data();
    const double* v = balls.vel.data();
    const double* w = balls.omega.data();
    const bool cbonds = table.has_contact_bonds();
    // the parallel bonds by pair, to add each to its contact (or to stand alone across a gap)
    std::vector<std::pair<std::uint64_t, std::int64_t>> bkey;
    std::vector<char> bused(static_cast<std::size_t>(bonds.size()), 0);
    for (std::int64_t q = 0; q < bonds.size(); ++q) bkey.push_back({pair_key(bonds.b1[q], bonds.b2[q]), q});
    std::sort(bkey.begin(), bkey.end());
    // the force and moments of bond q on ball i (one of its ends), at the current state
    auto bond_on = [&](std::int64_t q, std::int64_t i, ContactGeom& g, ContactResult& c) {
        const std::int64_t a = bonds.b1[q], b = bonds.b2[q];
        const int k = table.index(balls.group[a], balls.group[b]);
        if (k < 0 || table.models[k].bond != kBondParallel) return false;
        const Vec3 d = load3(x, a) - load3(x, b);
        g = ball_pair_geom(d, std::sqrt(norm2(d)), balls.radius[a], balls.radius[b], balls.mass_of(a), balls.mass_of(b),
                           load3(v, a), load3(v, b), load3(w, a), load3(w, b));
        c = evaluate_parallel_bond(table.models[k], g, &bonds.state[q * kPBState], dt, 0);
        if (i != a) {   // seen from ball b
            c.f = -c.f;
            c.fs = -c.fs;
            c.t1 = c.t2;
            g.n = -g.n;
            g.cr1 = g.cr2;
        }
        return true;
    };
    auto push3 = [](std::vector<double>& a, Vec3 q) {
        a.push_back(q.x); a.push_back(q.y); a.push_back(q.z);
    };
    auto record = [&](std::int64_t i, std::int64_t j, std::int64_t idj, const ContactResult& c, const ContactGeom& g,
                      bool bonded) {
        out.i1.push_back(i); out.i2.push_back(j);
        out.id1.push_back(balls.id[i]); out.id2.push_back(idj);
        push3(out.fn, c.fn * g.n); push3(out.fs, c.fs); push3(out.normal, g.n);
        push3(out.point, load3(x, i) - g.cr1 * g.n);
        out.overlap.push_back(g.overlap); out.kn.push_back(c.kn); out.ks.push_back(c.ks);
        out.bonded.push_back(bonded ? 1 : 0);
        push3(out.torque1, c.t1);
    };
    std::int64_t rec = 0;   // records before entry e
    for (std::int64_t i = 0; i < n; ++i) {
        const double ri = balls.radius[i];
        for (std::int64_t e = nl.row_start[i]; e < nl.row_start[i + 1]; ++e) {
            const std::int64_t j = NeighborList::other(nl.nbr[e]);
            double* hr = NeighborList::owns_record(nl.nbr[e]) ? &nl.hist[(rec++) * nl.stride] : nullptr;
            const Vec3 d = load3(x, i) - load3(x, j);
            const double rsum = ri + balls.radius[j];
            const double d2 = norm2(d);
            const int k = table.index(balls.group[i], balls.group[j]);
            if (k < 0) continue;
            double zeros[kHistMax] = {};
            double* he = hr != nullptr ? hr : zeros;   // read only (update 0)
            const bool bonded = cbonds && table.models[k].bond == kBondContact && he[kHistBond] == 1.0;
            if (d2 >= rsum * rsum && !bonded) continue;
            const ContactGeom g = ball_pair_geom(d, std::sqrt(d2), ri, balls.radius[j], balls.mass_of(i), balls.mass_of(j),
                                                 load3(v, i), load3(v, j), load3(w, i), load3(w, j));
            ContactResult c = evaluate_contact(table.models[k], g, he, dt, 0);
            // a parallel bond of the same pair acts in parallel: one record with the sum
            bool pb = false;
            auto it = std::lower_bound(bkey.begin(), bkey.end(), std::make_pair(pair_key(i, j), std::int64_t{-1}));
            if (it != bkey.end() && it->first == pair_key(i, j)) {
                ContactGeom gb;
                ContactResult cb;
                if (bond_on(it->second, i, gb, cb)) {
                    pb = true;
                    bused[it->second] = 1;
                    c.fn += cb.fn;
                    c.fs = c.fs + cb.fs;
                    c.t1 = c.t1 + cb.t1;
                    c.kn += cb.kn;
                    c.ks += cb.ks;
                }
            }
            record(i, j, balls.id[j], c, g, bonded || pb);
        }
    }
    // parallel bonds across a gap (or beyond the neighbour cutoff)
    for (std::int64_t q = 0; q < bonds.size(); ++q) {
        if (bused[q]) continue;
        ContactGeom g;
        ContactResult c;
        const std::int64_t i = std::min(bonds.b1[q], bonds.b2[q]), j = std::max(bonds.b1[q], bonds.b2[q]);
        if (bond_on(q, i, g, c)) record(i, j, balls.id[j], c, g, true);
    }
    for (std::size_t e = 0; e < nl.wc_ball.size(); ++e) {
        const std::int64_t i = nl.wc_ball[e];
        const int iw = nl.wc_wall[e];
        Vec3 nrm;
        double ov;
        const int k = table.index(balls.group[i], 0);
        if (k < 0 || !wall_contact(walls[iw], load3(x, i), balls.radius[i], 0.0, nrm, ov)) continue;
        const ContactGeom g = ball_wall_geom(nrm, ov, balls.radius[i], balls.mass_of(i), load3(v, i), load3(w, i),
                                             walls[iw].vel, wall_length_scale(walls[iw], load3(x, i)));
        const ContactResult c = evaluate_contact(table.models[k], g, &nl.wc_hist[e * nl.stride], dt, 0);
        record(i, -1 - iw, -1 - iw, c, g, false);
    }
    return out;
}

std::int64_t Engine::bond_pairs(const std::vector<std::uint8_t>& selected, double gap) {
    // the mask is by the current index: bring the neighbour list up to date without the
    // pending spatial sort (that would reorder the balls under the mask)
    if (dirty_) rebuild(nullptr);
    const std::int64_t n = balls.size();
    if (static_cast<std::int64_t>(selected.size()) != n) throw std::invalid_argument("bond_pairs: mask length");
    // the pairs already held by a parallel bond
    std::vector<std::uint64_t> held;
    held.reserve(static_cast<std::size_t>(bonds.size()));
    for (std::int64_t q = 0; q < bonds.size(); ++q) held.push_back(pair_key(bonds.b1[q], bonds.b2[q]));
    std::sort(held.begin(), held.end());
    std::int64_t count = 0;
    std::int64_t rec = 0;   // records before entry e
    std::vector<std::int64_t> fresh_at;   // contact bonds of entries without a record
    std::vector<double> fresh;
    for (std::int64_t i = 0; i < n; ++i) {
        for (std::int64_t e = nl.row_start[i]; e < nl.row_start[i + 1]; ++e) {
            const std::int64_t here = rec;
            double* he = NeighborList::owns_record(nl.nbr[e]) ? &nl.hist[(rec++) * nl.stride] : nullptr;
            const std::int64_t j = NeighborList::other(nl.nbr[e]);
            if (!selected[i] || !selected[j]) continue;
            const int k = table.index(balls.group[i], balls.group[j]);
            if (k < 0 || table.models[k].bond == kBondNone) continue;
            const double dist = std::sqrt(norm2(load3(balls.pos.data(), i) - load3(balls.pos.data(), j)));
            if (dist - balls.radius[i] - balls.radius[j] > gap) continue;
            if (table.models[k].bond == kBondContact) {
                if (he == nullptr) {
                    nl.nbr[e] |= NeighborList::kRecord;
                    fresh_at.push_back(here);
                    fresh.resize(fresh.size() + nl.stride, 0.0);
                    fresh[fresh.size() - nl.stride + kHistBond] = 1.0;
                    ++count;
                } else if (he[kHistBond] != 1.0) {
                    he[kHistBond] = 1.0;
                    ++count;
                }
            } else {
                if (!std::binary_search(held.begin(), held.end(), pair_key(i, j))) {
                    bonds.add(i, j);
                    ++count;
                }
            }
        }
    }
    nl.merge_records({}, fresh_at, fresh);
    attach_bonds();
    forces_valid_ = false;
    return count;
}

Engine::SanityScan Engine::sanity_scan(double dt, const Vec3* lo, const Vec3* hi) const {
    const std::int64_t n = balls.size();
    // (a thread for every 4096 balls at most: a small model is not worth the start of a team)
    const int nt = team_size(static_cast<int>(std::clamp<std::int64_t>(n / 4096 + 1, 1, std::max(1, nthreads))));
    std::vector<SanityScan> part(static_cast<std::size_t>(nt));   // each thread's, combined in thread order
    const double* x = balls.pos.data();
    const double* v = balls.vel.data();
    const double* r = balls.radius.data();
    const bool box = lo != nullptr && hi != nullptr;
    Vec3 blo{0, 0, 0}, bhi{0, 0, 0};   // the box widened by its size on each side
    if (box) {
        const Vec3 size = *hi - *lo;
        blo = *lo - size;
        bhi = *hi + size;
    }
    int team = nt;   // (check_team)
#pragma omp parallel num_threads(nt)
    {
        const int t = thread_id();
        if (t == 0) team = team_now();
        SanityScan s;
        bool any_fast = false;
        for (std::int64_t i = n * t / nt; i < n * (t + 1) / nt; ++i) {
            const double* xi = x + 3 * i;
            const double* vi = v + 3 * i;
            const bool finite = std::isfinite(xi[0]) && std::isfinite(xi[1]) && std::isfinite(xi[2]) &&
                                std::isfinite(vi[0]) && std::isfinite(vi[1]) && std::isfinite(vi[2]);
            if (!finite) {
                if (s.nonfinite < 0) s.nonfinite = i;
                continue;
            }
            const double f = std::sqrt(vi[0] * vi[0] + vi[1] * vi[1] + vi[2] * vi[2]) * dt / r[i];
            if (!any_fast || f > s.fraction) {
                s.fraction = f;
                s.fastest = i;
                any_fast = true;
            }
            if (box && s.outside < 0 &&
                (xi[0] < blo.x || xi[0] > bhi.x || xi[1] < blo.y || xi[1] > bhi.y || xi[2] < blo.z || xi[2] > bhi.z))
                s.outside = i;
        }
        part[static_cast<std::size_t>(t)] = s;
    }
    check_team(team, nt, "sanity scan");
    // in thread order (the blocks in ball order): the first ball of each kind, and the largest
    // fraction at its first ball
    SanityScan out;
    for (const SanityScan& s : part) {
        if (out.nonfinite < 0) out.nonfinite = s.nonfinite;
        if (out.outside < 0) out.outside = s.outside;
        if (s.fastest >= 0 && (out.fastest < 0 || s.fraction > out.fraction)) {
            out.fastest = s.fastest;
            out.fraction = s.fraction;
        }
    }
    return out;
}

std::int64_t Engine::bonds_intact() const {
    std::int64_t c = bonds.size();
    if (nl.stride > kHistBond)
        for (std::int64_t q = 0; q < nl.num_records(); ++q)
            if (nl.hist[q * nl.stride + kHistBond] == 1.0) ++c;
    return c;
}

std::vector<double> Engine::fluid_forces() {
    const std::int64_t n = balls.size();
    std::vector<double> out(3 * static_cast<std::size_t>(n), 0.0);
    if (!fluid.enabled) return out;
    if (fluid.closure == kClosureMomentum) fluid_cell_volumes(fluid, n, balls.pos.data(), balls.radius.data());
    for (std::int64_t i = 0; i < n; ++i)
        store3(out.data(), i, fluid_force_on(fluid, load3(balls.pos.data(), i), load3(balls.vel.data(), i),
                                             balls.radius[i]));
    return out;
}

std::vector<std::pair<std::string, std::size_t>> Engine::memory() const {
    auto cap = [](const auto& v) { return v.capacity() * sizeof(v[0]); };
    std::size_t foreign = 0;
    for (const PassLists& p : pass_)
        foreign += cap(p.owed.buf) + cap(p.breaks) + cap(p.gone) + cap(p.fresh_at) + cap(p.fresh_hist) +
                   cap(p.merge_runs) + cap(p.merge_stage_at) + cap(p.merge_stage) + cap(p.ghost_entry) +
                   cap(p.ghost_slot);
    foreign += cap(pass_) + cap(pieces_gone_) + cap(pieces_fresh_) + cap(pieces_hist_);
    for (const auto& f : ghost_ball_) foreign += cap(f);
    for (const auto& f : ghost_copy_) foreign += cap(f);
    foreign += cap(ghost_bounds_) + cap(block_start_) + cap(merge_span_);
    foreign += cap(rec_count_) + cap(bond_count_) + cap(seg_work_) + cap(cbatch_) + cap(wbatch_) + cap(gacc_) + cap(flat_);
    for (const auto& f : flat_) foreign += f.bytes();
    return {
        {"state", cap(balls.pos) + cap(balls.vel) + cap(balls.omega) + cap(balls.force) + cap(balls.torque) +
                      cap(balls.applied_force) + cap(balls.radius) + cap(balls.mass) + cap(balls.mass_coef) + cap(balls.id) +
                      cap(balls.group) + cap(balls.fixed)},
        {"neighbor_list", cap(nl.row_start) + cap(nl.nbr) + cap(nl.wc_ball) + cap(nl.wc_wall) +
                              cap(nl.pos_at_build)},
        {"contact_history", cap(nl.hist) + cap(nl.wc_hist)},
        {"bonds", bonds.bytes()},
        {"thread_buffers", foreign + cap(wbuf_)},
        {"walls", cap(walls) + cap(table.models) + cap(table.pair) + cap(body_accel)},
        {"fluid", cap(fluid.flux) + cap(fluid.porosity) + cap(fluid.log_porosity) + cap(fluid.grad_p) +
                      cap(fluid.vsum) + cap(fluid.vpart) + cap(fluid.ball_cell) + cap(fluid.cell_terms)},
    };
}

std::size_t Engine::FlatChunk::bytes() const {
    return mark.capacity() * sizeof(std::int32_t) + item.capacity() * sizeof(std::int64_t) +
           ghost.capacity() * sizeof(const double*);
}

std::size_t Engine::bytes() const {
    std::size_t b = 0;
    for (const auto& kv : memory()) b += kv.second;
    return b;
}

}  // namespace seepdem
