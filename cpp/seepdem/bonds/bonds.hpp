// The bond list: every intact parallel bond, as a pair of ball indices and its state.
//
// A parallel bond lives here, not in the contact history of the neighbour list: a bonded
// pair may drift apart beyond the neighbour cutoff and stay bonded, and only the bonded
// pairs pay for the bond's 8 doubles (a contact history slot would cost them on every
// neighbour entry).  Bonds are sorted by (b1, b2), so the thread owning ball b1 evaluates a
// bond, exactly as it evaluates the contacts of b1's row of the neighbour list.  The state
// is oriented "on ball b1" and the ends are never swapped, so no sign flips are needed when
// the balls are renumbered.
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

    std::int64_t size() const { return static_cast<std::int64_t>(b1.size()); }
    bool empty() const { return b1.empty(); }
    void clear() {
        b1.clear();
        b2.clear();
        state.clear();
    }

    void add(std::int64_t i, std::int64_t j) {
        b1.push_back(static_cast<std::int32_t>(i));
        b2.push_back(static_cast<std::int32_t>(j));
        state.insert(state.end(), kPBState, 0.0);
    }

    // Keep the bonds with keep[k] != 0, in order.
    void compact(const std::vector<std::uint8_t>& keep) {
        compact(keep.data());
    }
    void compact(const std::uint8_t* keep) {
        std::size_t o = 0;
        for (std::size_t k = 0; k < b1.size(); ++k) {
            if (!keep[k]) continue;
            b1[o] = b1[k];
            b2[o] = b2[k];
            std::copy(&state[k * kPBState], &state[k * kPBState] + kPBState, &state[o * kPBState]);
            ++o;
        }
        b1.resize(o);
        b2.resize(o);
        state.resize(o * kPBState);
    }

    // Renumber after the balls were permuted or deleted (old_to_new: -1 deleted); a bond of a
    // deleted ball goes with it.  Re-sorts by (b1, b2).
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
