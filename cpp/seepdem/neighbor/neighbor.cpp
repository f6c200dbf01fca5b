#include "neighbor.hpp"

#include <algorithm>
#include <cmath>
#include <cstring>
#include <limits>
#include <stdexcept>
#include <string>
#include <type_traits>

#include "../threads.hpp"

namespace seepdem {

namespace {

struct Grid {
    double lo[3];
    double h;
    double rmax;   // the level's largest radius
    std::int64_t n[3];
    BigVector<std::int32_t> cell_start;   // ncell + 1 (at most 8 cells a ball: 32-bit)
    BigVector<std::int32_t> items;        // particle indices, by cell

    std::int64_t coord(double x, int a) const {
        auto c = static_cast<std::int64_t>(std::floor((x - lo[a]) / h));
        return c < 0 ? 0 : (c >= n[a] ? n[a] - 1 : c);
    }
};

bool any_nonzero(const double* h, int n) {
    for (int k = 0; k < n; ++k)
        if (h[k] != 0.0) return true;
    return false;
}

}  // namespace

void NeighborList::set_history_layout(int nslots, const std::vector<double>& sign) {
    auto remap = [&](auto& h) {
        const std::size_t records = h.size() / static_cast<std::size_t>(stride);
        std::decay_t<decltype(h)> out(records * nslots, 0.0);
        const int keep = std::min(stride, nslots);
        for (std::size_t e = 0; e < records; ++e)
            for (int s = 0; s < keep; ++s) out[e * nslots + s] = h[e * stride + s];
        h.swap(out);
    };
    remap(hist);
    remap(wc_hist);
    stride = nslots;
    hist_sign = sign;
}

namespace {

// A list given in consecutive pieces, read front to back.
struct PieceCursor {
    const std::vector<std::int64_t>* const* p;
    int n;
    int t = 0;
    std::size_t k = 0;
    bool done() {
        while (t < n && k >= p[t]->size()) {
            ++t;
            k = 0;
        }
        return t >= n;
    }
    std::int64_t get() const { return (*p[t])[k]; }   // (after done() is false)
    void next() { ++k; }
};

// The runs of kept records between the changes among old records [lo, hi) (the lists' changes
// all lie there, from their fronts), each moved by shift + (fresh before it) - (gone before
// it); the runs that do not move are left out.
void collect_runs(PieceCursor g, PieceCursor f, std::int64_t lo, std::int64_t hi, std::int64_t shift,
                  std::vector<NeighborList::MergeRun>& runs) {
    runs.clear();
    std::int64_t gi = 0, fi = 0, i = lo;
    while (i < hi) {
        while (!f.done() && f.get() <= i) {
            f.next();
            ++fi;
        }
        if (!g.done() && g.get() == i) {
            g.next();
            ++gi;
            ++i;
            continue;
        }
        std::int64_t end = hi;
        if (!g.done()) end = std::min(end, g.get());
        if (!f.done()) end = std::min(end, f.get());
        const std::int64_t s = shift + fi - gi;
        if (s != 0) runs.push_back({i, end - i, s});
        i = end;
    }
}

}  // namespace

void NeighborList::merge_records(const std::vector<std::int64_t>* const* gone,
                                 const std::vector<std::int64_t>* const* fresh_at,
                                 const std::vector<double>* const* fresh_values, int pieces) {
    const std::size_t S = static_cast<std::size_t>(stride);
    std::size_t ng = 0, nf = 0;
    for (int t = 0; t < pieces; ++t) {
        ng += gone[t]->size();
        nf += fresh_at[t]->size();
    }
    if (ng == 0 && nf == 0) return;
    const std::size_t nold = hist.size() / S;
    const std::size_t nnew = nold - ng + nf;
    // The kept records come in runs between the changes; a run moves by (fresh before it) -
    // (gone before it) records.  Each record moves at most once, and a run whose shift is 0
    // stays where it is: the runs that move down go first, in increasing order, then those that
    // move up, in decreasing order (neither overwrites a record still to move: the order of the
    // records is kept), then the fresh records fill the gaps.
    collect_runs(PieceCursor{gone, pieces}, PieceCursor{fresh_at, pieces}, 0, static_cast<std::int64_t>(nold), 0, merge_runs_);
    if (nnew > nold) resize_records(static_cast<std::int64_t>(nnew));
    double* h = hist.data();
    const auto move = [h, S](const MergeRun& r) {
        std::memmove(h + static_cast<std::size_t>(r.from + r.shift) * S, h + static_cast<std::size_t>(r.from) * S,
                     static_cast<std::size_t>(r.len) * S * sizeof(double));
    };
    for (const MergeRun& r : merge_runs_)
        if (r.shift < 0) move(r);
    for (auto it = merge_runs_.rbegin(); it != merge_runs_.rend(); ++it)
        if (it->shift > 0) move(*it);
    // fresh record k lands after the kept records before its place and the k fresh ones before it
    PieceCursor g{gone, pieces};
    std::size_t gi = 0, k = 0;
    for (int t = 0; t < pieces; ++t) {
        const double* vals = fresh_values[t]->data();
        const std::vector<std::int64_t>& at_t = *fresh_at[t];
        for (std::size_t q = 0; q < at_t.size(); ++q, ++k) {
            const std::int64_t place = at_t[q];
            while (!g.done() && g.get() < place) {
                g.next();
                ++gi;
            }
            const std::size_t at = static_cast<std::size_t>(place) - gi + k;
            std::copy(vals + q * S, vals + (q + 1) * S, h + at * S);
        }
    }
    if (nnew < nold) resize_records(static_cast<std::int64_t>(nnew));
}

void NeighborList::resize_records(std::int64_t records) {
    if (records > std::numeric_limits<std::int32_t>::max())
        throw std::length_error("neighbour list: more than 2^31 - 1 contact history records");
    const std::size_t S = static_cast<std::size_t>(stride), need = static_cast<std::size_t>(records) * S;
    if (need > hist.capacity()) hist.reserve(std::max(need, hist.size() + hist.size() / 32 + 64 * S));
    hist.resize(need);
    // A history that lost more than an eighth of its room gives the rest back (in place:
    // Buffer).  The first steps of a packed bed make records for its first touches, and about
    // a third of them part again (the 2,000,000-ball bench_scale bed: 1.86 records a ball after
    // the first step, 1.23 after 60): their room stayed resident, and every later build's
    // transients came on top of it.
    const std::size_t want = room(static_cast<std::size_t>(records));
    if (hist.capacity() > want + want / 8) hist.shrink_to(want);
}

void NeighborList::merge_block(std::int64_t rec_begin, std::int64_t count, std::int64_t shift,
                               const std::vector<std::int64_t>& gone, const std::vector<std::int64_t>& fresh_at,
                               const std::vector<double>& fresh_values, std::vector<MergeRun>& runs,
                               std::vector<double>& stage, std::vector<std::int64_t>& stage_at) {
    const std::size_t S = static_cast<std::size_t>(stride);
    const std::int64_t lo = rec_begin, hi = rec_begin + count;   // the block's old range
    const std::size_t ng = gone.size(), nf = fresh_at.size();
    stage.clear();
    stage_at.clear();
    double* h = hist.data();
    const std::vector<std::int64_t>* const pg = &gone, * const pf = &fresh_at;
    collect_runs(PieceCursor{&pg, 1}, PieceCursor{&pf, 1}, lo, hi, shift, runs);
    // first what lands outside the old range (read before anything is written)
    const auto keep = [&](std::int64_t src, std::int64_t dst) {
        stage.insert(stage.end(), h + static_cast<std::size_t>(src) * S, h + static_cast<std::size_t>(src + 1) * S);
        stage_at.push_back(dst);
    };
    for (const MergeRun& u : runs) {
        for (std::int64_t k = u.from; k < u.from + u.len && k + u.shift < lo; ++k) keep(k, k + u.shift);
        for (std::int64_t k = std::max(u.from, hi - u.shift); k < u.from + u.len; ++k) keep(k, k + u.shift);
    }
    // then the moves inside it: down in increasing order, up in decreasing order (merge_records)
    const auto move = [&](const MergeRun& u) {
        const std::int64_t d0 = std::max(u.from + u.shift, lo), d1 = std::min(u.from + u.len + u.shift, hi);
        if (d1 > d0)
            std::memmove(h + static_cast<std::size_t>(d0) * S, h + static_cast<std::size_t>(d0 - u.shift) * S,
                         static_cast<std::size_t>(d1 - d0) * S * sizeof(double));
    };
    for (const MergeRun& u : runs)
        if (u.shift < 0) move(u);
    for (auto u = runs.rbegin(); u != runs.rend(); ++u)
        if (u->shift > 0) move(*u);
    // the fresh records: fresh k after the kept records before its place and the k before it
    std::size_t gi = 0;
    for (std::size_t k = 0; k < nf; ++k) {
        while (gi < ng && gone[gi] < fresh_at[k]) ++gi;
        const std::int64_t at = shift + fresh_at[k] - static_cast<std::int64_t>(gi) + static_cast<std::int64_t>(k);
        const double* v = fresh_values.data() + k * S;
        if (at >= lo && at < hi) {
            std::copy(v, v + S, h + static_cast<std::size_t>(at) * S);
        } else {
            stage.insert(stage.end(), v, v + S);
            stage_at.push_back(at);
        }
    }
}

void NeighborList::merge_block_finish(const std::vector<double>& stage, const std::vector<std::int64_t>& stage_at) {
    const std::size_t S = static_cast<std::size_t>(stride);
    double* h = hist.data();
    for (std::size_t k = 0; k < stage_at.size(); ++k)
        std::copy(stage.begin() + static_cast<std::ptrdiff_t>(k * S), stage.begin() + static_cast<std::ptrdiff_t>((k + 1) * S),
                  h + static_cast<std::size_t>(stage_at[k]) * S);
}

std::size_t NeighborList::bytes() const {
    return row_start.capacity() * sizeof(std::int32_t) + nbr.capacity() * sizeof(std::int32_t) +
           hist.capacity() * sizeof(double) +
           (wc_ball.capacity() + wc_wall.capacity()) * sizeof(std::int32_t) +
           wc_hist.capacity() * sizeof(double) + pos_at_build.capacity() * sizeof(float) +
           merge_runs_.capacity() * sizeof(MergeRun);
}

void NeighborList::build(const Particles& p, std::vector<Wall>& walls, int nthreads,
                         const std::vector<std::int64_t>* old_to_new) {
    const std::int64_t n = p.size();
    const double* x = p.pos.data();
    const double* r = p.radius.data();
    ++builds;

    BigVector<std::int32_t> old_start, old_nbr, old_wc_ball, old_wc_wall;
    Buffer<double> old_hist;
    BigVector<double> old_wc_hist;
    old_start.swap(row_start);
    old_nbr.swap(nbr);
    old_hist.swap(hist);
    old_wc_ball.swap(wc_ball);
    old_wc_wall.swap(wc_wall);
    old_wc_hist.swap(wc_hist);

    if (n >= (std::int64_t{1} << 30)) throw std::length_error("neighbour list: 2^30 or more balls (30-bit entries)");
    row_start.assign(n + 1, 0);
    pos_at_build.resize(p.pos.size());
    double xmax = 0.0;
    for (std::size_t k = 0; k < p.pos.size(); ++k) {
        pos_at_build[k] = static_cast<float>(p.pos[k]);
        xmax = std::max(xmax, std::abs(p.pos[k]));
    }
    ref_error = 2.0 * xmax * 6.0e-8 + 1e-300;   // |x - float(x)| <= |x| 2^-24 per component
    for (auto& w : walls) w.pos_at_build = w.pos;
    if (n == 0) return;

    // --- size levels -------------------------------------------------------------------
    double lo[3], hi[3];
    double rmin = std::numeric_limits<double>::max(), rmax = 0.0;
    for (int a = 0; a < 3; ++a) {
        lo[a] = std::numeric_limits<double>::max();
        hi[a] = -std::numeric_limits<double>::max();
    }
    for (std::int64_t i = 0; i < n; ++i) {
        for (int a = 0; a < 3; ++a) {
            lo[a] = std::min(lo[a], x[3 * i + a]);
            hi[a] = std::max(hi[a], x[3 * i + a]);
        }
        rmin = std::min(rmin, r[i]);
        rmax = std::max(rmax, r[i]);
    }
    const int nlev = std::min(8, 1 + static_cast<int>(std::floor(std::log2(rmax / rmin) + 1e-12)));
    std::vector<std::int8_t> level(n);
    std::vector<double> lev_rmax(nlev, 0.0);
    std::vector<std::int64_t> lev_count(nlev, 0);
    for (std::int64_t i = 0; i < n; ++i) {
        int l = static_cast<int>(std::floor(std::log2(r[i] / rmin) + 1e-12));
        l = std::max(0, std::min(nlev - 1, l));
        level[i] = static_cast<std::int8_t>(l);
        lev_rmax[l] = std::max(lev_rmax[l], r[i]);
        ++lev_count[l];
    }

    // --- one grid per level (counting sort, stable in particle index) --------------------
    std::vector<Grid> grids(nlev);
    for (int l = 0; l < nlev; ++l) {
        Grid& g = grids[l];
        if (lev_count[l] == 0) continue;
        g.rmax = lev_rmax[l];
        g.h = 2.0 * lev_rmax[l] + skin;
        // keep the number of cells proportional to the number of particles of the level
        const double cap = 8.0 * static_cast<double>(lev_count[l]) + 64.0;
        for (;;) {
            double cells = 1.0;
            for (int a = 0; a < 3; ++a) cells *= std::floor((hi[a] - lo[a]) / g.h) + 1.0;
            if (cells <= cap) break;
            g.h *= 1.25;
        }
        for (int a = 0; a < 3; ++a) {
            g.lo[a] = lo[a];
            g.n[a] = static_cast<std::int64_t>(std::floor((hi[a] - lo[a]) / g.h)) + 1;
        }
        const std::int64_t ncell = g.n[0] * g.n[1] * g.n[2];
        if (ncell >= std::numeric_limits<std::int32_t>::max())
            throw std::length_error("neighbour list: a cell grid of 2^31 or more cells");
        g.cell_start.assign(ncell + 1, 0);
        std::vector<std::int32_t> cell_of;
        cell_of.reserve(lev_count[l]);
        for (std::int64_t i = 0; i < n; ++i) {
            if (level[i] != l) continue;
            std::int64_t c = (g.coord(x[3 * i + 2], 2) * g.n[1] + g.coord(x[3 * i + 1], 1)) * g.n[0] +
                             g.coord(x[3 * i], 0);
            cell_of.push_back(static_cast<std::int32_t>(c));
            ++g.cell_start[c + 1];
        }
        for (std::int64_t c = 0; c < ncell; ++c) g.cell_start[c + 1] += g.cell_start[c];
        // counting sort, stable in particle index: cell_start[c] runs to the end of cell c,
        // then moves back one cell
        g.items.resize(lev_count[l]);
        std::int64_t k = 0;
        for (std::int64_t i = 0; i < n; ++i) {
            if (level[i] != l) continue;
            g.items[g.cell_start[cell_of[k++]]++] = static_cast<std::int32_t>(i);
        }
        for (std::int64_t c = ncell; c > 0; --c) g.cell_start[c] = g.cell_start[c - 1];
        g.cell_start[0] = 0;
    }

    // --- search: each thread builds the rows of one contiguous block of particles ---------
    const int nt = team_size(nthreads);
    std::vector<BigVector<std::int32_t>> loc_nbr(nt);
    std::vector<std::vector<std::int32_t>> loc_wcb(nt), loc_wcw(nt);
    const int nwall = static_cast<int>(walls.size());
    const double sk = skin;
    std::vector<std::int64_t> loc_near(nt, 0);
    int team = nt;   // (check_team)
#pragma omp parallel num_threads(nt)
    {
        const int t = thread_id();
        if (t == 0) team = team_now();
        const std::int64_t i0 = n * t / nt, i1 = n * (t + 1) / nt;
        // (the rows, and the wall candidates, in vectors of the thread's own, handed over at the
        // end: pushed through loc_nbr[t], two threads wrote their vectors' heads in one cache line
        // at every entry)
        BigVector<std::int32_t> my;
        std::vector<std::int32_t> my_wcb, my_wcw;
        my.reserve(static_cast<std::size_t>((i1 - i0) * 8));
        std::int64_t near = 0;
        for (std::int64_t i = i0; i < i1; ++i) {
            const double xi = x[3 * i], yi = x[3 * i + 1], zi = x[3 * i + 2], ri = r[i];
            const int li = level[i];
            for (int l = li; l < nlev; ++l) {
                const Grid& g = grids[l];
                if (lev_count[l] == 0) continue;
                // the cells within reach of the ball: a partner j of this level lies closer
                // than ri + rj + skin <= reach on every axis.  reach <= g.h (ri is at most
                // the level's largest radius), so these are some of the 27 cells around the
                // ball's own, those that can hold a partner: a small ball looks into about a
                // third of a coarse level's 27 cells.  The same entries in the same order.
                const double reach = ri + g.rmax + sk;
                const std::int64_t x0 = g.coord(xi - reach, 0), x1 = g.coord(xi + reach, 0);
                const std::int64_t y0 = g.coord(yi - reach, 1), y1 = g.coord(yi + reach, 1);
                const std::int64_t z0 = g.coord(zi - reach, 2), z1 = g.coord(zi + reach, 2);
                for (std::int64_t z = z0; z <= z1; ++z)
                    for (std::int64_t y = y0; y <= y1; ++y) {
                        const std::int64_t row = (z * g.n[1] + y) * g.n[0];
                        const std::int64_t c0 = row + x0;
                        const std::int64_t c1 = row + x1;
                        for (std::int64_t k = g.cell_start[c0]; k < g.cell_start[c1 + 1]; ++k) {
                            const std::int32_t j = g.items[k];
                            if (l == li && j <= i) continue;
                            const double dx = xi - x[3 * j], dy = yi - x[3 * j + 1], dz = zi - x[3 * j + 2];
                            const double cut = ri + r[j] + sk, d2 = dx * dx + dy * dy + dz * dz;
                            if (d2 < cut * cut) {
                                my.push_back(j);
                                const double half = cut - 0.5 * sk;
                                near += d2 < half * half ? 1 : 0;
                            }
                        }
                    }
            }
            // local count, made global below (a block of 2^31 entries fails the check there)
            row_start[i + 1] = static_cast<std::int32_t>(std::min<std::size_t>(my.size(), std::numeric_limits<std::int32_t>::max()));
            Vec3 xv{xi, yi, zi}, nn;
            double ov;
            for (int w = 0; w < nwall; ++w) {
                if (wall_contact(walls[w], xv, ri, sk, nn, ov)) {
                    my_wcb.push_back(static_cast<std::int32_t>(i));
                    my_wcw.push_back(w);
                }
            }
        }
        loc_near[t] = near;
        loc_nbr[t].swap(my);
        loc_wcb[t].swap(my_wcb);
        loc_wcw[t].swap(my_wcw);
    }
    check_team(team, nt, "neighbour build");
    // the grids are done: their memory goes back before the rows are concatenated (the
    // build's peak: old list and history, the rows twice)
    std::vector<Grid>().swap(grids);
    std::vector<std::int8_t>().swap(level);
    pairs_near = 0;
    for (int t = 0; t < nt; ++t) pairs_near += loc_near[t];
    // local row ends -> global CSR offsets
    std::int64_t base = 0;
    for (int t = 0; t < nt; ++t) base += static_cast<std::int64_t>(loc_nbr[t].size());
    if (base > std::numeric_limits<std::int32_t>::max())
        throw std::length_error("neighbour list: " + std::to_string(base) +
                                " pairs, more than the 2^31 - 1 that 32-bit row offsets hold (use a smaller skin)");
    base = 0;
    for (int t = 0; t < nt; ++t) {
        const std::int64_t i0 = n * t / nt, i1 = n * (t + 1) / nt;
        for (std::int64_t i = i0; i < i1; ++i) row_start[i + 1] += static_cast<std::int32_t>(base);
        base += static_cast<std::int64_t>(loc_nbr[t].size());
    }
    nbr.resize(base);
    for (int t = 0; t < nt; ++t) {
        const std::int64_t i0 = n * t / nt;
        std::copy(loc_nbr[t].begin(), loc_nbr[t].end(), nbr.begin() + row_start[i0]);
        BigVector<std::int32_t>().swap(loc_nbr[t]);
        wc_ball.insert(wc_ball.end(), loc_wcb[t].begin(), loc_wcb[t].end());
        wc_wall.insert(wc_wall.end(), loc_wcw[t].begin(), loc_wcw[t].end());
    }
    wc_hist.assign(wc_ball.size() * stride, 0.0);

    // --- carry the history over ------------------------------------------------------------
    // First note for each new entry the old record it inherits (2 * record + 1 if its ends
    // are swapped), then lay the records out in the new entry order.
    lost_bonds.clear();
    const std::int64_t nold = static_cast<std::int64_t>(old_start.size()) - 1;
    const std::int64_t old_records = static_cast<std::int64_t>(old_hist.size()) / stride;
    if (old_records >= (std::int64_t{1} << 30))
        throw std::length_error("neighbour list: 2^30 or more contact history records");
    auto map = [&](std::int64_t i) -> std::int64_t {
        if (old_to_new == nullptr) return i < n ? i : -1;
        return (*old_to_new)[i];
    };
    std::vector<std::int32_t> inherit;   // per new entry, -1: nothing to inherit
    std::int64_t carried = 0, rec = 0;
    // Rows that keep their order (no sort; deletions keep it) whose records all stay in their
    // own row are laid out anew inside the old history array, without a second one beside it:
    // the records carried from the rows before row a are at most the old records before it,
    // so row a's new place starts at or before its old records, and a row is read (into a
    // small buffer) before it is written.
    bool in_place = carry_in_place;
    if (in_place && old_to_new != nullptr) {
        std::int64_t last = -1;
        for (const std::int64_t k : *old_to_new) {
            if (k < 0) continue;
            if (k <= last) {
                in_place = false;
                break;
            }
            last = k;
        }
    }
    for (std::int64_t oi = 0; oi < nold; ++oi) {
        for (std::int64_t e = old_start[oi]; e < old_start[oi + 1]; ++e) {
            if (!owns_record(old_nbr[e])) continue;
            const std::int64_t os = rec++;
            const double* h = &old_hist[static_cast<std::size_t>(os) * stride];
            if (!any_nonzero(h, stride)) continue;
            const std::int64_t a = map(oi), b = map(other(old_nbr[e]));
            if (a < 0 || b < 0) continue;
            if (inherit.empty()) inherit.assign(nbr.size(), -1);
            bool done = false;
            for (std::int64_t f = row_start[a]; f < row_start[a + 1] && !done; ++f)
                if (nbr[f] == b) {
                    inherit[f] = static_cast<std::int32_t>(2 * os);
                    done = true;
                }
            for (std::int64_t f = row_start[b]; f < row_start[b + 1] && !done; ++f)
                if (nbr[f] == a) {
                    inherit[f] = static_cast<std::int32_t>(2 * os + 1);
                    done = true;
                    in_place = false;   // (its row changed)
                }
            if (done) ++carried;
            if (!done && stride > bond_slot && h[bond_slot] == 1.0) lost_bonds.push_back({a, b});
        }
    }
    BigVector<std::int32_t>().swap(old_nbr);
    std::size_t next = 0;
    if (in_place) {
        hist.swap(old_hist);
        std::vector<double> row;   // a row's records, read before the row is written
        for (std::int64_t i = 0; i < n && !inherit.empty(); ++i) {
            row.clear();
            for (std::int64_t f = row_start[i]; f < row_start[i + 1]; ++f) {
                const std::int32_t m = inherit[f];
                if (m < 0) continue;
                const double* h = &hist[static_cast<std::size_t>(m >> 1) * stride];
                row.insert(row.end(), h, h + stride);
                nbr[f] |= kRecord;
            }
            std::copy(row.begin(), row.end(), hist.begin() + static_cast<std::ptrdiff_t>(next * stride));
            next += row.size() / static_cast<std::size_t>(stride);
        }
        hist.resize(next * stride);
    } else if (carry_in_place && !inherit.empty()) {
        // After a sort, or where a record changes row: the records are permuted in place, in
        // the old array (a second one beside it raised the run's peak after every sort by the
        // history's size).  New record k (the k-th marked entry) is old record src[k] =
        // inherit >> 1 (its ends swapped: inherit & 1), and carried <= old records, so every
        // place k is an old record's place too.  A place is written once its old record has
        // moved or is not carried: a chain k <- src[k] <- src[src[k]] ... from a place whose
        // old record nobody takes runs until it reaches a place beyond the new records; what is
        // left are cycles, each run with its first record held aside.
        for (std::size_t f = 0; f < inherit.size(); ++f) {   // src per new record, over inherit
            const std::int32_t m = inherit[f];
            if (m < 0) continue;
            inherit[next++] = m;
            nbr[f] |= kRecord;
        }
        inherit.resize(next);
        const std::size_t S = static_cast<std::size_t>(stride), nnew = next;
        std::vector<bool> taken(static_cast<std::size_t>(old_records), false), done(nnew, false);   // (bits)
        for (std::size_t k = 0; k < nnew; ++k) taken[static_cast<std::size_t>(inherit[k] >> 1)] = true;
        hist.swap(old_hist);
        // place k from record `from` (the sign of the vector slots flips where the ends swapped)
        const auto fill = [&](std::size_t k, const double* from) {
            double* out = &hist[k * S];
            if (inherit[k] & 1) {
                for (std::size_t q = 0; q < S; ++q) out[q] = hist_sign[q] * from[q];
            } else if (out != from) {
                std::copy(from, from + S, out);
            }
            done[k] = true;
        };
        for (std::size_t k0 = 0; k0 < nnew; ++k0) {   // the chains
            if (taken[k0] || done[k0]) continue;
            for (std::size_t k = k0; k < nnew && !done[k];) {
                const std::size_t from = static_cast<std::size_t>(inherit[k] >> 1);
                fill(k, &hist[from * S]);
                k = from;
            }
        }
        std::vector<double> first(S);
        for (std::size_t k0 = 0; k0 < nnew; ++k0) {   // the cycles
            if (done[k0]) continue;
            std::copy(&hist[k0 * S], &hist[k0 * S] + S, first.begin());
            std::size_t k = k0;
            for (;;) {
                const std::size_t from = static_cast<std::size_t>(inherit[k] >> 1);
                if (from == k0) {
                    fill(k, first.data());
                    break;
                }
                fill(k, &hist[from * S]);
                k = from;
            }
        }
        hist.resize(next * stride);
        in_place = true;   // (the records lie in the old array: its room is trimmed below)
    } else {
        hist.reserve(room(static_cast<std::size_t>(carried)));
        hist.resize(static_cast<std::size_t>(carried) * stride);
        for (std::size_t f = 0; f < inherit.size(); ++f) {
            const std::int32_t m = inherit[f];
            if (m < 0) continue;
            const double* h = &old_hist[static_cast<std::size_t>(m >> 1) * stride];
            double* out = &hist[next * stride];
            if (m & 1) {
                for (int s = 0; s < stride; ++s) out[s] = hist_sign[s] * h[s];
            } else {
                std::copy(h, h + stride, out);
            }
            nbr[f] |= kRecord;
            ++next;
        }
    }
    for (std::size_t e = 0; e < old_wc_ball.size(); ++e) {
        const double* h = &old_wc_hist[e * stride];
        if (!any_nonzero(h, stride)) continue;
        const std::int64_t a = map(old_wc_ball[e]);
        if (a < 0) continue;
        auto it = std::lower_bound(wc_ball.begin(), wc_ball.end(), static_cast<std::int32_t>(a));
        for (; it != wc_ball.end() && *it == a; ++it) {
            const std::size_t f = static_cast<std::size_t>(it - wc_ball.begin());
            if (wc_wall[f] == old_wc_wall[e]) {
                std::copy(h, h + stride, &wc_hist[f * stride]);
                break;
            }
        }
    }
    // A history carried in the old array that shrank by more than an eighth gives the rest of its
    // room back, in place (Buffer: a std::vector's copy into an array of its size had both arrays
    // resident at once, the peak of the 2,000,000-ball bed's run).
    const std::size_t want = room(next);
    if (in_place && hist.capacity() > want + want / 8) hist.shrink_to(want);
}

std::vector<std::int64_t> NeighborList::spatial_order(const Particles& p, double cell, int slabs) {
    const std::int64_t n = p.size();
    std::vector<std::int64_t> order(n);
    if (n == 0) return order;
    double lo[3] = {p.pos[0], p.pos[1], p.pos[2]}, hi[3] = {lo[0], lo[1], lo[2]};
    for (std::int64_t i = 0; i < n; ++i)
        for (int a = 0; a < 3; ++a) {
            lo[a] = std::min(lo[a], p.pos[3 * i + a]);
            hi[a] = std::max(hi[a], p.pos[3 * i + a]);
        }
    // the slabs' bounds: the coordinates of rank n q / slabs along the longest extent (a ball
    // at a bound is in the slab above it).  With a thread's block in each, the two dense 20k
    // beds at 2 threads had 63 % and 34 % fewer balls named across the blocks' face (ghosts),
    // and ran 1.01-1.11x as fast (windows alternated in one process): the Morton curve's first
    // half is not the bed's lower half, and the face went up and down the curve's steps
    slabs = static_cast<int>(std::clamp<std::int64_t>(slabs, 1, std::min<std::int64_t>(n, 16)));
    int ax = 0;
    for (int a = 1; a < 3; ++a)
        if (hi[a] - lo[a] > hi[ax] - lo[ax]) ax = a;
    std::vector<double> bounds;
    if (slabs > 1) {
        std::vector<double> c(static_cast<std::size_t>(n));
        for (std::int64_t i = 0; i < n; ++i) c[i] = p.pos[3 * i + ax];
        for (int q = 1; q < slabs; ++q) {
            const auto at = c.begin() + n * q / slabs;
            std::nth_element(c.begin(), at, c.end());
            bounds.push_back(*at);
        }
    }   // (the copy freed before the keys: its peak and theirs do not add)
    // (with slabs, 20 bits a coordinate, the slab in the 4 bits above the 60 of the code)
    const double cmax = slabs > 1 ? 1048575.0 : 2097151.0;
    auto spread = [](std::uint64_t v) {   // 21 bits -> every third bit
        v &= 0x1fffff;
        v = (v | v << 32) & 0x1f00000000ffffULL;
        v = (v | v << 16) & 0x1f0000ff0000ffULL;
        v = (v | v << 8) & 0x100f00f00f00f00fULL;
        v = (v | v << 4) & 0x10c30c30c30c30c3ULL;
        v = (v | v << 2) & 0x1249249249249249ULL;
        return v;
    };
    std::vector<std::pair<std::uint64_t, std::int64_t>> key(n);
    for (std::int64_t i = 0; i < n; ++i) {
        std::uint64_t c[3];
        for (int a = 0; a < 3; ++a) {
            double q = std::floor((p.pos[3 * i + a] - lo[a]) / cell);
            c[a] = static_cast<std::uint64_t>(std::min(q, cmax));
        }
        std::uint64_t slab = 0;
        while (slab < bounds.size() && p.pos[3 * i + ax] >= bounds[slab]) ++slab;
        key[i] = {slab << 60 | spread(c[0]) | spread(c[1]) << 1 | spread(c[2]) << 2, i};
    }
    std::sort(key.begin(), key.end());
    for (std::int64_t i = 0; i < n; ++i) order[i] = key[i].second;
    return order;
}

}  // namespace seepdem
