// Verlet neighbour list over a multi-level cell grid, with contact history stored beside it.
//
// Particles are split into size levels (radius bands a factor 2 wide).  Level L has its own
// grid with cells of 2 r_max(L) + skin.  A particle searches the cells around it in its
// own level's grid (keeping j > i) and in every coarser level's grid, those of the 27 around
// its own that lie within its reach r + r_max(L) + skin (a small particle looks into about a
// third of a coarse level's 27); a pair of different levels is therefore found once, by its
// smaller member, and no particle scans the huge stencil a single grid sized by the largest
// sphere would need.
//
// The list is a half list in CSR form: row i holds the j with |xi - xj| < ri + rj + skin.
// Contact history (`stride` doubles: the shear spring, ...) oriented as "on the row
// particle" is held only by the entries that touch (or hold a contact bond): the sign bit of
// `nbr[e]` marks an entry that owns a record, and the records lie in `hist` in entry order,
// so a loop over the entries finds each record with a running count (no index per entry;
// the records of a block of rows start at the count of marked entries before it).  The
// engine's force pass evaluates a first touch on zeros and drops the record of a pair that
// separates; merge_records() then moves the records once, after the pass, in entry order
// (deterministic, and `hist` holds just the contacts).  Ball-wall candidates (ball within
// skin of a wall) form a second, flat list with one record per candidate (few).  When the
// list is rebuilt — after motion, a spatial sort or deletions — the history of every entry
// that is still a pair is carried over exactly, through the old -> new index map, and laid
// out in the new entry order; an entry found with its two ends swapped has its vector
// history negated (hist_sign).  Bit 30 of an entry marks a pair held by a parallel bond: the
// engine (attach_bonds) keeps those bonds in entry order, so the force pass evaluates each
// bond with its pair's contact, again by a running count.  So j has 30 bits (build() checks).
#pragma once

#include <cstdint>
#include <vector>

#include "../buffer.hpp"
#include "../memory.hpp"
#include "../particles/particles.hpp"
#include "../walls/walls.hpp"

namespace seepdem {

class NeighborList {
public:
    // ball-ball half list (CSR) and its history
    BigVector<std::int32_t> row_start;   // N + 1 (at most 2^31 - 1 entries: build() checks)
    BigVector<std::int32_t> nbr;         // j per entry (30 bits); sign bit: owns a record; bit 30: a parallel bond
    Buffer<double> hist;                   // stride doubles per record, in entry order (grows and shrinks in place: buffer.hpp)
    static constexpr std::int32_t kRecord = std::int32_t(-2147483647 - 1);   // the sign bit
    static constexpr std::int32_t kBond = std::int32_t(1) << 30;            // set by Engine::attach_bonds
    static std::int32_t other(std::int32_t v) { return v & 0x3fffffff; }    // j of an entry
    static bool owns_record(std::int32_t v) { return v < 0; }
    static bool has_bond(std::int32_t v) { return (v & kBond) != 0; }
    // ball-wall candidates and their history (sorted by ball, then wall)
    BigVector<std::int32_t> wc_ball, wc_wall;
    BigVector<double> wc_hist;
    // reference positions for the rebuild criterion
    // (N, 3) positions at the last build, in single precision (12 bytes a ball instead of
    // 24); ref_error bounds the rounding, and the rebuild test adds it to the displacement
    BigVector<float> pos_at_build;
    double ref_error = 0.0;

    int stride = 3;                        // history doubles per contact
    std::vector<double> hist_sign;         // per history slot: -1 vector (flips), +1 scalar
    double skin = 0.0;
    std::int64_t builds = 0;
    std::int64_t pairs_near = 0;           // entries of the last build within half the skin
    int bond_slot = 7;                     // history slot holding the bond state (1 bonded)
    bool carry_in_place = true;            // build(): carry the history in place where it can (false: always a second array)
    // bonded pairs of the previous build that are no longer neighbours (new indices)
    std::vector<std::pair<std::int64_t, std::int64_t>> lost_bonds;

    // Change the doubles of history per entry, keeping the slots both layouts have.
    void set_history_layout(int nslots, const std::vector<double>& sign);

    // Rebuild.  old_to_new maps each particle index of the previous build to its index now
    // (-1: deleted); nullptr means the order did not change.
    void build(const Particles& p, std::vector<Wall>& walls, int nthreads,
               const std::vector<std::int64_t>* old_to_new);

    std::int64_t num_pairs() const { return static_cast<std::int64_t>(nbr.size()); }
    std::int64_t num_records() const { return static_cast<std::int64_t>(hist.size()) / stride; }
    // a run of kept records that a merge moves: old record index, records, records moved by
    struct MergeRun {
        std::int64_t from, len, shift;
    };
    // Change the records after a pass over the entries (both lists in increasing order):
    // remove the records `gone` (record indices; their entries' marks already cleared) and
    // insert, for each fresh entry, its record `fresh_values` (stride doubles) in front of
    // old record `fresh_at` (the number of marked entries before it; its mark already set).
    // In place, each record moved at most once (none where the changes cancel); `hist` grows
    // by at least a 32nd when it must (no doubling).  Each list may come in `pieces`
    // consecutive parts (the force pass's per-thread lists, in thread order; piece t of
    // fresh_values holds the values of piece t of fresh_at), read in place: no concatenated
    // copy (at a first step every contact is fresh, and a copy would raise the peak memory).
    void merge_records(const std::vector<std::int64_t>* const* gone, const std::vector<std::int64_t>* const* fresh_at,
                       const std::vector<double>* const* fresh_values, int pieces);
    void merge_records(const std::vector<std::int64_t>& gone, const std::vector<std::int64_t>& fresh_at,
                       const std::vector<double>& fresh_values) {
        const std::vector<std::int64_t>* g = &gone, * f = &fresh_at;
        const std::vector<double>* v = &fresh_values;
        merge_records(&g, &f, &v, 1);
    }
    // merge_records by block, for the threads of a pass that each merge the records of their
    // own block (the same result): records [rec_begin, rec_begin + count) of the old history,
    // the block's gone and fresh lists (as merge_records', absolute), and `shift`, the change in
    // the number of records before the block.  merge_block moves the block's records that land
    // in its old range in place, and leaves those that land outside it (a few, at its ends, in
    // a neighbour's old range) in stage / stage_at; once every block's merge_block is done (a
    // barrier), merge_block_finish writes them.  `runs` is the caller's scratch.  The history
    // must already have its new size where it grows (and shrinks to it after).  So no thread
    // touches another block's records but at the ends, where a thread on another die would
    // fetch every moved line.
    void merge_block(std::int64_t rec_begin, std::int64_t count, std::int64_t shift, const std::vector<std::int64_t>& gone,
                     const std::vector<std::int64_t>& fresh_at, const std::vector<double>& fresh_values,
                     std::vector<MergeRun>& runs, std::vector<double>& stage, std::vector<std::int64_t>& stage_at);
    void merge_block_finish(const std::vector<double>& stage, const std::vector<std::int64_t>& stage_at);
    std::size_t bytes() const;

    // `hist` sized for `records` records: grown by at least a 32nd where it must (no doubling);
    // more than 2^31 - 1 records throw std::length_error
    void resize_records(std::int64_t records);
    // the room (doubles) `hist` keeps for k records: them, and the contacts that start before
    // the next build, without doubling
    std::size_t room(std::size_t k) const { return (k + k / 32 + 64) * static_cast<std::size_t>(stride); }

private:
    std::vector<MergeRun> merge_runs_;   // merge_records' scratch (kept: no allocation a step)

public:

    // Spatial order for cache locality: particles sorted by the Morton code of their cell in
    // a grid of the given cell size (ties by current index, so the order is deterministic).
    // slabs > 1: first by slab, `slabs` of equal counts across the longest extent of the
    // positions (the engine's threads take contiguous runs of the order: so their blocks meet
    // at planes across the bed, not along the Morton curve's staircase), then by Morton code.
    static std::vector<std::int64_t> spatial_order(const Particles& p, double cell, int slabs = 1);
};

}  // namespace seepdem
