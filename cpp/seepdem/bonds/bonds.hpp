// The bond list: every intact parallel bond, as a pair of ball indices and its state.
//
// A parallel bond lives here, not in the contact history of the neighbour list: a bonded
// pair may drift apart beyond the neighbour cutoff and stay bonded, and only the bonded
// pairs pay for the bond's 8 doubles (a contact history slot would cost them on every
// neighbour entry).  The list has two parts (Engine::attach_bonds lays them out after every
// neighbour build):
//   [0, attached)  the bonds of pairs that have a neighbour entry, in entry order and
//                  oriented as the entry (b1 the row ball); the entry carries the flag
//                  NeighborList::kBond, and the force pass evaluates the bond with the
//                  pair's contact, from one geometry, finding the state by a running count;
//   [attached, n)  bonds whose pair has no entry (beyond the cutoff), sorted by (b1, b2):
//                  the thread owning ball b1 evaluates them in a loop of their own.
// The state is oriented "on ball b1": shear force and bending moment flip sign when the
// ends are swapped, the normal force and the twisting moment do not (flip_ends).
#pragma once

#include <algorithm>
#include <utility>
#include <cstdint>
#include <numeric>
#include <vector>

#include "../contact/params.hpp"

namespace seepdem {

// A key for an unordered pair of ball indices (the same for (i, j) and (j, i)).
inline std::uint64_t pair_key(std::int64_t a, std::int64_t b) {
    if (a > b) std::swap(a, b);
    return (static_cast<std::uint64_t>(a) << 32) | static_cast<std::uint64_t>(b);
}

struct BondList {
    std::vector<std::int32_t> b1, b2;   // ball indices
    std::vector<double> state;          // kPBState doubles per bond
    std::vector<std::uint8_t> keep;     // scratch of the force pass: 0 marks a bond broken in it
    std::int64_t attached = 0;          // the first `attached` bonds follow the neighbour entries

    std::int64_t size() const { return static_cast<std::int64_t>(b1.size()); }
    bool empty() const { return b1.empty(); }
    void clear() {
        b1.clear();
        b2.clear();
        state.clear();
        attached = 0;
    }

    // Swap the ends of bond k: the vector state changes sign, the scalars keep it.
    void flip_ends(std::size_t k) {
        std::swap(b1[k], b2[k]);
        double* s = &state[k * kPBState];
        for (int c = 0; c < 3; ++c) {
            s[kPBFs + c] = -s[kPBFs + c];
            s[kPBMb + c] = -s[kPBMb + c];
        }
    }

    void add(std::int64_t i, std::int64_t j) {
        b1.push_back(static_cast<std::int32_t>(i));
        b2.push_back(static_cast<std::int32_t>(j));
        state.insert(state.end(), kPBState, 0.0);
    }

    // Keep the bonds with keep[k] != 0, in order (both parts keep their order).
    void compact(const std::vector<std::uint8_t>& keep) {
        compact(keep.data());
    }
    void compact(const std::uint8_t* keep) {
        std::size_t o = 0;
        std::int64_t att = 0;
        for (std::size_t k = 0; k < b1.size(); ++k) {
            if (!keep[k]) continue;
            if (static_cast<std::int64_t>(k) < attached) ++att;
            b1[o] = b1[k];
            b2[o] = b2[k];
            std::copy(&state[k * kPBState], &state[k * kPBState] + kPBState, &state[o * kPBState]);
            ++o;
        }
        b1.resize(o);
        b2.resize(o);
        state.resize(o * kPBState);
        attached = att;
    }

    // Renumber after the balls were permuted or deleted (old_to_new: -1 deleted); a bond of a
    // deleted ball goes with it.  Re-sorts by (b1, b2), all detached until attach_bonds.
    void remap(const std::vector<std::int64_t>& old_to_new) {
        std::vector<std::uint8_t> keep(b1.size(), 1);
        for (std::size_t k = 0; k < b1.size(); ++k) {
            const std::int64_t a = old_to_new[b1[k]], b = old_to_new[b2[k]];
            if (a < 0 || b < 0) {
                keep[k] = 0;
                continue;
            }
            b1[k] = static_cast<std::int32_t>(a);
            b2[k] = static_cast<std::int32_t>(b);
        }
        compact(keep);
        sort();
    }

    void sort() {
        const std::size_t m = b1.size();
        std::vector<std::size_t> order(m);
        std::iota(order.begin(), order.end(), std::size_t{0});
        std::sort(order.begin(), order.end(), [&](std::size_t p, std::size_t q) {
            return b1[p] != b1[q] ? b1[p] < b1[q] : b2[p] < b2[q];
        });
        permute(order);
        attached = 0;
    }

    // Reorder: bond k of the result is bond order[k] (order a permutation).
    void permute(const std::vector<std::size_t>& order) {
        const std::size_t m = b1.size();
        std::vector<std::int32_t> n1(m), n2(m);
        std::vector<double> ns(m * kPBState);
        for (std::size_t k = 0; k < m; ++k) {
            n1[k] = b1[order[k]];
            n2[k] = b2[order[k]];
            std::copy(&state[order[k] * kPBState], &state[order[k] * kPBState] + kPBState, &ns[k * kPBState]);
        }
        b1.swap(n1);
        b2.swap(n2);
        state.swap(ns);
    }

    std::size_t bytes() const {
        return b1.capacity() * sizeof(std::int32_t) + b2.capacity() * sizeof(std::int32_t) +
               state.capacity() * sizeof(double) + keep.capacity();
    }
};

}  // namespace seepdem
