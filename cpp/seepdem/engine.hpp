// The DEM engine: owns the particles, walls, contact table and neighbour list, and cycles.
//
// One cycle (PFC order): law of motion with the forces of the previous cycle (leapfrog,
// integrate/leapfrog.hpp) -> walls move with their velocities -> time advances -> the
// neighbour list is rebuilt if a ball moved more than half the skin (or a ball plus a wall
// moved more than the skin), sorting the particles spatially every `sort_interval` builds ->
// forces at the new positions (the weights, gravity and body forces, then the contact kernels and
// the applied force).
// After cycle(n) the force arrays therefore belong to the current positions.
//
// Threads: every loop runs over a fixed, contiguous partition of the (spatially sorted)
// particles, one block per thread (in the force pass, blocks of equal entries + balls).  A
// thread writes the force of a ball in its own block directly; what it owes a ball of another
// block (a pair straddling the border) it records, and the owner adds those records after the
// loop, in thread order.  No atomics, no full per-thread copies, and a run with a given thread
// count is bit-identical every time.
#pragma once

#include <algorithm>
#include <array>
#include <cstdint>
#include <string>
#include <vector>

#include "bonds/bonds.hpp"
#include "contact/batch.hpp"
#include "contact/evaluate.hpp"
#include "coupling/fluid_force.hpp"
#include "neighbor/neighbor.hpp"
#include "particles/particles.hpp"
#include "walls/walls.hpp"

namespace seepdem {

// Material table: a contact model per pair of groups.  Group 0 is the walls.
struct ContactTable {
    int ngroups = 1;
    std::vector<ContactParams> models;
    std::vector<std::int32_t> pair;   // ngroups * ngroups, -1 = no model set

    void resize(int n);
    void set(int ga, int gb, const ContactParams& p);
    int history_size() const;   // doubles of history the models need
    bool has_contact_bonds() const;   // a model with a contact bond (state in the history)
    int index(int ga, int gb) const { return pair[ga * ngroups + gb]; }
};

// One row per active contact (overlap > 0), for output and measurements.
struct ContactRecords {
    std::vector<std::int64_t> i1, i2;          // indices (i2 = -1 - wall for a wall)
    std::vector<std::int64_t> id1, id2;        // ids (id2 = -1 - wall for a wall)
    std::vector<double> fn, fs, normal, point; // (M, 3): normal force, shear force on 1, n (2 -> 1), contact point
    std::vector<double> overlap, kn, ks;       // (M)
    std::vector<std::int8_t> bonded;           // (M) 1 if a bond holds the pair
    std::vector<double> torque1;               // (M, 3) moment of the contact on ball 1 about its centre
};

// An outlet: a box region; a ball whose centre enters it is removed from the model.
struct Outlet {
    Vec3 lo, hi;
};

// A ball that left through an outlet.
struct Removal {
    double time;
    std::int64_t id;
    std::int32_t group;
    double mass;
    int outlet;
};

// A bond that broke: when, between which balls, where, and how (1 tension, 2 shear).
struct BondBreak {
    double time;
    std::int64_t id1, id2;
    int mode;
    double x, y, z;
};

class Engine {
public:
    Particles balls;
    std::vector<Wall> walls;
    ContactTable table;
    NeighborList nl;

    Vec3 gravity{0.0, 0.0, 0.0};
    std::vector<double> body_accel;  // body force per unit mass, per group (ngroups, 3) [N/kg]
    double dt = 0.0;
    double time = 0.0;
    std::int64_t step = 0;
    double local_damping = 0.0;
    int nthreads = 1;
    int sort_interval = 20;           // neighbour builds between spatial sorts (0: never)
    int contact_batch = 1;            // plain contacts through the batched kernel (0: the scalar loop)
    // with contact_batch, the touching ball-wall candidates too (wall_contact_batch); false:
    // the scalar loop for them (the same numbers to round-off)
    bool wall_batch = true;
    // the batched pass takes the ball-wall candidates of every wall_rows rows it has finished
    // (gather_walls), while their balls are in the caches: the same numbers to round-off (a ball
    // that a later row names, in a graded bed, may get its walls' forces before that pair's)
    std::int64_t wall_rows = 256;
    std::int64_t wall_batch_passes = 0;   // force passes that batched the wall contacts (not saved: a counter of this process)
    // the most pairs a call of the batched kernel's lane arithmetic takes: 16 (AVX-512), 8
    // (AVX) or 1, at most batch_lanes_max() (contact/batch.hpp; the same numbers at any width)
    int batch_lanes = batch_lanes_max();
    std::int64_t prefetch_from = 100000;   // balls from which the force pass prefetches the neighbours' lines
    // the batched gather's instance for one model and one density (no per-pair lookups of
    // group, model and mass); false: the general instance (the same numbers)
    bool uniform_gather = true;
    // several threads: the other blocks' balls through copies their owners pack each pass
    // (ghost_ball_); false: read where the owners write them (the same numbers)
    bool ghost_copies = true;
    // several threads: each merges the records of its own block after the pass
    // (NeighborList::merge_block); false: one thread, merge_records (the same records)
    bool block_merge = true;
    // the batched gather of one model and one density (uniform_gather) in two flat passes over
    // a chunk of entries (the touch test, then the lanes), without a branch per row or per
    // touch; false: row by row (the same numbers)
    bool flat_gather = true;
    // entries a chunk of the flat gather takes, at most (and no more than the thread's block
    // has); a longer row grows the chunk to its length, for the rest of the pass
    std::int64_t flat_chunk = 1024;
    std::int64_t flat_passes = 0;   // force passes that gathered flat (not saved: a counter of this process)
    std::int64_t num_ghosts() const {
        std::int64_t k = 0;
        for (const auto& g : ghost_ball_) k += static_cast<std::int64_t>(g.size());
        return k;
    }
    // first touches (met by the last re-evaluation) from which an advancing pass makes their
    // records in place beforehand (compute_forces); the results are the same either way
    std::int64_t premake_from = 65536;
    std::int64_t records_premade = 0;   // records made so, in all (not saved: a counter of this process)
    // Automatic skin.  A list of skin s lasts s / q steps, q being the part of the skin the
    // motion uses up per step (twice the largest ball displacement, or a ball's plus a wall's,
    // per step since the build: measured, so a run stays deterministic); a step costs about
    // e(s) entry evaluations per ball, growing by e1 per metre of skin (the slope of the
    // current list: its entries beyond half the skin over half the skin), plus skin_build_cost
    // entry evaluations per ball for each build.  The cost
    // e1 s + skin_build_cost q / s is least at s* = sqrt(skin_build_cost q / e1): every build
    // takes s*, clamped to [skin_lo, skin_hi] (and above the reference positions' rounding),
    // and a list whose s* has fallen below half its skin is rebuilt at once with s*.  The
    // rebuild test itself is unchanged, so the forces are those of any other skin.
    // With bonds (parallel bonds, or a contact model with a contact bond) the skin stays at
    // least skin_bonded: a contact bond whose pair drifts beyond the list's cutoff is lost (a
    // break, mode 3) and a parallel bond leaves the batched pass, so a tiny skin would change
    // the results.
    bool auto_skin = false;
    double skin_lo = 0.0, skin_hi = 0.0;   // bounds of the automatic skin [m]
    double skin_bonded = 0.0;              // its lowest value while bonds exist [m] (Model: the start)
    double skin_build_cost = 20.0;         // a build per ball, in entry evaluations (measured here: 17)
    static constexpr int kSkinCheck = 64;  // steps between the automatic skin's checks of a list

    Engine();

    void set_groups(int ngroups);
    void set_contact(int ga, int gb, const ContactParams& p);   // model for a pair of groups
    void clear_contacts();
    void set_skin(double skin);
    double skin() const { return nl.skin; }

    // Append balls (density [kg/m^3] per ball: the mass is 4/3 pi density r^3); returns the
    // first new id (ids are consecutive).
    std::int64_t add_balls(std::int64_t n, const double* pos, const double* radius, const double* density,
                           const std::int32_t* group);
    // Delete the balls at the given indices (any order, duplicates allowed).
    void remove_indices(const std::vector<std::int64_t>& idx);
    std::int64_t add_wall(const Wall& w);

    // Mark the state changed from outside (positions, radii, walls): rebuild before forces.
    void invalidate() { dirty_ = true; forces_valid_ = false; }

    void cycle(std::int64_t n);
    // Forces at the current state.  advance = true inside a cycle: the contact history
    // (shear springs) takes this step's increment; false: a re-evaluation of the same state
    // (after an edit from outside, or for output) that leaves the history as it is.
    void compute_forces(bool advance);
    const double* group_accel();       // gravity + body acceleration per group (gacc_)
    void ensure_forces();              // rebuild / re-evaluate if the state changed since
    double critical_timestep();
    // The run loop's check that the balls are sane (io/runner.py check_divergence), in one
    // pass over the balls on the engine's threads, without per-ball temporaries: the first
    // ball with a non-finite position or velocity component, the ball that moves the largest
    // fraction of its radius in a step of dt (|v| dt / r; the first of equal ones, among the
    // finite balls) with that fraction, and, with a box (lo, hi), the first ball further
    // outside it than the box's own size along some axis (-1 where there is none).  The first
    // balls are the same with any thread count.
    struct SanityScan {
        std::int64_t nonfinite = -1, fastest = -1, outside = -1;
        double fraction = 0.0;
    };
    SanityScan sanity_scan(double dt, const Vec3* lo, const Vec3* hi) const;
    ContactRecords contacts();
    void sort_now();

    // Bond every ball-ball pair whose balls are both selected (mask by index) and whose gap
    // is at most `gap`, where the pair's contact model has a bond slot.  Returns the count.
    // Contact bonds are a flag in the contact history; parallel bonds go into `bonds`.
    std::int64_t bond_pairs(const std::vector<std::uint8_t>& selected, double gap);
    std::int64_t bonds_intact() const;
    // Lay the parallel bonds out along the neighbour list (bonds/bonds.hpp): the bonds of
    // pairs with an entry in entry order, oriented as the entry, the entry flagged; the rest
    // after them.  Run after every neighbour build and every change of the bond list.
    void attach_bonds();
    BondList bonds;                  // intact parallel bonds
    std::vector<BondBreak> breaks;   // every bond break so far, in step order

    std::vector<Outlet> outlets;
    int outlet_interval = 10;         // steps between outlet checks
    std::vector<Removal> removed;     // every ball removed through an outlet, in step order
    std::int64_t add_outlet(Vec3 lo, Vec3 hi);
    void apply_outlets();             // remove the balls inside outlets now

    // The whole state of the run (engine_state.cpp): restoring it and cycling gives the same
    // numbers, bit for bit, as never having stopped (same thread count), fluid fields included.
    // load_state returns the thread count the state was saved with.
    std::string save_state() const;
    int load_state(const std::string& blob);

    std::int64_t next_id() const { return next_id_; }
    std::int64_t step_at_build() const { return step_at_build_; }
    // The automatic skin for a list that used `used` of its skin in `since` steps.
    double optimal_skin(double used, std::int64_t since) const;
    std::size_t bytes() const;
    std::vector<std::pair<std::string, std::size_t>> memory() const;   // bytes by part

    // Coarse-grid fluid fields (coupling/fluid_force.hpp): when enabled, every force
    // evaluation adds the fluid force on each ball inside the grid, like the applied force.
    FluidField fluid;
    // The fluid fields changed: re-evaluate the forces before the next use (no rebuild).
    void fluid_changed() { forces_valid_ = false; }
    // Fluid force on every ball at the current state (no side effects), (N, 3).
    std::vector<double> fluid_forces();

    // profiling counters [s]
    double t_build = 0.0, t_force = 0.0, t_integrate = 0.0;
    // the time each thread waited for the others in the force pass (at the barrier after their
    // blocks; grown to the threads that ran; their sum is stats()'s force_wait): one thread
    // that always waits points at a partition, or a core, slower for the other
    std::vector<double> t_force_wait_thread;
    // the time each thread spent on its block's ball-wall candidates in the force pass (grown
    // to the threads that ran; their sum is stats()'s force_walls)
    std::vector<double> t_force_walls_thread;

private:
    void rebuild(const std::vector<std::int64_t>* old_to_new);
    template <int Mode, bool Bonds>
    void compute_forces_impl(bool advance);
    void compute_forces_dispatch(bool advance);
    // zero records for the touching entries without one (flagged in made_), and after the
    // pass the removal of those it left at zero
    void make_touch_records();
    void drop_unused_made_records();
    std::vector<std::uint8_t> made_;
    std::int64_t fresh_pending_ = 0;   // first touches the last re-evaluation met (no record made)
    std::int64_t next_id_ = 0;
    std::int64_t step_at_build_ = 0;   // the step of the last neighbour build
    bool dirty_ = true;
    bool forces_valid_ = false;
    bool forces_preloaded_ = false;   // the force arrays hold the weights, the moments zeros (the law of motion set them)
    bool unsorted_ = true;       // balls added since the last spatial sort
    // Force and torque that a thread owes a ball outside its own block, applied by the
    // owner after the contact loop in thread order (deterministic, race free).
    struct Foreign {
        std::int64_t k;
        double f[3], t[3];
    };
    // A thread's owed list: entries [0, n) of buf, whose size is the room (grown, never
    // cleared).  The batched scatter asks room for a batch and writes its entries in place,
    // field by field: a push_back of a Foreign built on the stack stalled on the reload of
    // that copy (a load spanning two stores is not forwarded; perf put 7 % of the force
    // pass's own samples at 2 threads on it, though the speed-up was below the host's noise).
    struct OwedList {
        std::vector<Foreign> buf;
        std::size_t n = 0;
        void clear() { n = 0; }
        Foreign* room(std::size_t m) {   // room for m more entries from n (valid until the next call)
            if (buf.size() < n + m) buf.resize(std::max(n + m, 2 * buf.size()));
            return buf.data() + n;
        }
        void push(const Foreign& o) {
            *room(1) = o;
            ++n;
        }
        const Foreign* begin() const { return buf.data(); }
        const Foreign* end() const { return buf.data() + n; }
    };
    // What one thread of the force pass writes as it goes, each thread's on cache lines of its
    // own (alignas).  Kept side by side as plain vectors, two threads' list heads shared a
    // line, and each thread wrote its owed list's count after every batch: with the vCPUs on
    // two dies that line crossed between them at every batch (with the lists apart, a
    // goaf_settled step at 2 threads took 8 % less time; no difference with the vCPUs together).
    struct alignas(64) PassLists {
        OwedList owed;                      // what it owes the other blocks' balls
        std::vector<BondBreak> breaks;      // merged in thread order
        // in entry order: the records of pairs that separated in the pass, and the first
        // touches (their place among the records, and the history they left); merged into the
        // list after the pass (NeighborList::merge_records, or merge_block by block)
        std::vector<std::int64_t> gone, fresh_at;
        std::vector<double> fresh_hist;
        // merge_block's scratch: the runs, and the records that land in a neighbour's range
        std::vector<NeighborList::MergeRun> merge_runs;
        std::vector<std::int64_t> merge_stage_at;
        std::vector<double> merge_stage;
        // (ghosts, remade after a build) its foreign entries in entry order, and the slot of each
        // in its packed copy
        std::vector<std::int32_t> ghost_entry, ghost_slot;
    };
    std::vector<PassLists> pass_;
    // the pieces of the threads' lists for merge_records (pointers into pass_, set before the call)
    std::vector<const std::vector<std::int64_t>*> pieces_gone_, pieces_fresh_;
    std::vector<const std::vector<double>*> pieces_hist_;
    std::vector<double> wait_by_thread_;    // this pass's wait at the blocks' barrier, by thread
    std::vector<std::int64_t> rec_count_;   // records per segment of the balls (several threads)
    std::vector<std::int64_t> bond_count_;  // flagged (bonded) entries per segment
    std::vector<std::int64_t> seg_work_;    // the work estimate of each segment (segment_work)
    std::vector<std::int64_t> block_start_; // the threads' blocks of the last force pass (nt + 1; empty: none)
    // Ghosts (several threads, the batched lean pass): a thread does not read the positions and
    // velocities of another block's balls where their owner writes them (with the vCPUs on two
    // dies every such cache line costs hundreds of ns, both ways, every step), but from a copy
    // the owner packs at the start of the pass.  Per thread: the other blocks' balls its entries
    // name (sorted) and the packed copy (x, v, w: 9 doubles a slot; its foreign entries and
    // their slots are in PassLists); the list and blocks they were made for.
    std::vector<std::vector<std::int32_t>> ghost_ball_;
    std::vector<std::vector<double>> ghost_copy_;
    std::vector<std::int64_t> ghost_bounds_;
    // the merge by block: per thread its records (first, count) and their change
    std::vector<std::array<std::int64_t, 3>> merge_span_;
    std::int64_t ghost_builds_ = -1;
    bool bond_flags_ = false;               // some neighbour entry carries NeighborList::kBond
    std::vector<double> gacc_;              // gravity + body acceleration per group (group_accel)
    std::vector<ContactBatch> cbatch_;      // per thread: the plain kernel's batch (contact/batch.hpp)
    std::vector<ContactBatch> wbatch_;      // per thread: the batch of the ball-wall contacts (wall_batch)
    // per thread: the flat gather's chunk (engine.cpp, gather_flat): the row ends as marks, and
    // the touching entries' items (two numbers each: ball << 32 | entry, and the record, or ~
    // the records before it without one) and packed copies (nullptr: none)
    struct FlatChunk {
        std::vector<std::int32_t> mark;
        std::vector<std::int64_t> item;
        std::vector<const double*> ghost;
        std::size_t bytes() const;
    };
    std::vector<FlatChunk> flat_;
    void sync_history_layout();
    std::vector<double> wbuf_;   // per thread nwall * 9 (padded to whole lines, a line apart): wall force, moment, kn, count, elastic push
};

}  // namespace seepdem
