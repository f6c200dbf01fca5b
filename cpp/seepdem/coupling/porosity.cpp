// Porosity deposition (see porosity.hpp): exact sphere-box volumes or centres, per-thread
// partial grids added in thread order, and overlap lenses.
#include "porosity.hpp"

#include <algorithm>
#include <cmath>

#include "../threads.hpp"

namespace seepdem {

namespace {

// Index of the cell holding x along one axis, clamped to [0, n - 1]: (number of faces <= x) - 1,
// as numpy's searchsorted(edges, x, side="right") - 1 (geometry._plane_index).
int plane_index(const double* edges, int n, double x) {
    const std::int64_t k = std::upper_bound(edges, edges + n + 1, x) - edges;
    return static_cast<int>(std::clamp<std::int64_t>(k - 1, 0, n - 1));
}

// Flat index of x by Grid.flat_index arithmetic (clamped), and whether Grid.contains(x).
bool centre_cell(const DepositGrid& g, Vec3 x, std::int64_t& flat) {
    if (!(x.x >= g.lo.x && x.y >= g.lo.y && x.z >= g.lo.z && x.x < g.hi.x && x.y < g.hi.y && x.z < g.hi.z))
        return false;
    const double p[3] = {x.x, x.y, x.z}, lo[3] = {g.lo.x, g.lo.y, g.lo.z}, h[3] = {g.h.x, g.h.y, g.h.z};
    std::int64_t ijk[3];
    for (int a = 0; a < 3; ++a) {
        const double f = std::floor((p[a] - lo[a]) / h[a]);
        ijk[a] = std::clamp<std::int64_t>(static_cast<std::int64_t>(f), 0, g.n[a] - 1);
    }
    flat = (ijk[0] * g.n[1] + ijk[1]) * g.n[2] + ijk[2];
    return true;
}

struct Partial {
    double* vol;
    double* w2;
    double* w3;
};

// One sphere, exact method, into the partial grid p. scratch holds the G lattice.
void deposit_exact_one(const DepositGrid& g, Vec3 c, double r, Partial p, std::vector<double>& scratch) {
    const double cc[3] = {c.x, c.y, c.z};
    int first[3], last[3];
    bool whole = true;
    for (int a = 0; a < 3; ++a) {
        first[a] = plane_index(g.edges[a], g.n[a], cc[a] - r);
        last[a] = plane_index(g.edges[a], g.n[a], cc[a] + r);
        whole = whole && first[a] == last[a] && cc[a] - r >= g.edges[a][first[a]] &&
                cc[a] + r <= g.edges[a][first[a] + 1];
    }
    const double r2 = r * r, r3 = r2 * r;
    const double vs = (4.0 * kPi / 3.0) * r3;
    const std::int64_t s0 = static_cast<std::int64_t>(g.n[1]) * g.n[2], s1 = g.n[2];
    if (whole) {
        const std::int64_t f = first[0] * s0 + first[1] * s1 + first[2];
        p.vol[f] += vs;
        p.w2[f] += r2;
        p.w3[f] += r3;
        return;
    }
    // planes first .. last + 1 per axis (a plane past the grid end repeats the last face),
    // as unit-ball coordinates
    int m[3];
    double u[3][64];
    double* uu[3];
    std::vector<double> big;
    std::size_t nu = 0;
    for (int a = 0; a < 3; ++a) {
        m[a] = last[a] - first[a] + 1;
        nu += static_cast<std::size_t>(m[a]) + 1;
    }
    if (nu > 3 * 64) {
        big.resize(nu);
        uu[0] = big.data();
        uu[1] = uu[0] + m[0] + 1;
        uu[2] = uu[1] + m[1] + 1;
    } else {
        uu[0] = u[0]; uu[1] = u[1]; uu[2] = u[2];
    }
    for (int a = 0; a < 3; ++a)
        for (int k = 0; k <= m[a]; ++k) uu[a][k] = (g.edges[a][std::min(first[a] + k, g.n[a])] - cc[a]) / r;
    const int nx = m[0] + 1, ny = m[1] + 1, nz = m[2] + 1;
    scratch.resize(static_cast<std::size_t>(nx) * ny * nz);
    double* G = scratch.data();
    for (int i = 0; i < nx; ++i)
        for (int j = 0; j < ny; ++j)
            for (int k = 0; k < nz; ++k) G[(i * ny + j) * nz + k] = unit_corner(uu[0][i], uu[1][j], uu[2][k]);
    const double to_w2 = r2 / vs, to_w3 = r3 / vs;
    for (int i = 0; i < m[0]; ++i) {
        const int ci = first[0] + i;
        if (ci >= g.n[0]) continue;
        for (int j = 0; j < m[1]; ++j) {
            const int cj = first[1] + j;
            if (cj >= g.n[1]) continue;
            for (int k = 0; k < m[2]; ++k) {
                const int ck = first[2] + k;
                if (ck >= g.n[2]) continue;
                auto at = [&](int a, int b, int q) { return G[((i + a) * ny + (j + b)) * nz + (k + q)]; };
                // triple difference in the order of numpy's diff along axes 1, 2, 3
                const double d00 = at(1, 0, 0) - at(0, 0, 0), d01 = at(1, 0, 1) - at(0, 0, 1);
                const double d10 = at(1, 1, 0) - at(0, 1, 0), d11 = at(1, 1, 1) - at(0, 1, 1);
                const double e0 = d10 - d00, e1 = d11 - d01;
                const double v = (e1 - e0) * r3;
                if (v == 0.0) continue;
                const std::int64_t f = ci * s0 + cj * s1 + ck;
                p.vol[f] += v;
                p.w2[f] += v * to_w2;
                p.w3[f] += v * to_w3;
            }
        }
    }
}

// Add per-thread partial grids (nt blocks of `len` values) in thread order into out.
void reduce_partials(const std::vector<double>& part, int nt, std::size_t len, double* out) {
    const std::int64_t n = static_cast<std::int64_t>(len);
#pragma omp parallel for num_threads(nt) schedule(static)
    for (std::int64_t c = 0; c < n; ++c) {
        double s = 0.0;
        for (int t = 0; t < nt; ++t) s += part[static_cast<std::size_t>(t) * len + c];
        out[c] = s;
    }
}

}  // namespace

DepositSums deposit_spheres(const DepositGrid& g, int method, std::int64_t nballs, const double* x, const double* r,
                            int nthreads) {
    const int nt = team_size(static_cast<int>(std::min<std::int64_t>(nthreads, std::max<std::int64_t>(nballs, 1))));
    const std::size_t nc = static_cast<std::size_t>(g.cells());
    const std::size_t len = 3 * nc;     // vol, w2, w3 per thread
    std::vector<double> part(static_cast<std::size_t>(nt) * len, 0.0);
    std::vector<double> tot(static_cast<std::size_t>(nt), 0.0), ins(static_cast<std::size_t>(nt), 0.0);
    int team = nt;   // (check_team)
#pragma omp parallel num_threads(nt)
    {
        const int t = thread_id();
        if (t == 0) team = team_now();
        const std::int64_t i0 = nballs * t / nt, i1 = nballs * (t + 1) / nt;
        double* base = part.data() + static_cast<std::size_t>(t) * len;
        Partial p{base, base + nc, base + 2 * nc};
        std::vector<double> scratch;
        double total = 0.0, inside = 0.0;
        for (std::int64_t i = i0; i < i1; ++i) {
            const double ri = r[i];
            const double vs = (4.0 * kPi / 3.0) * (ri * ri * ri);
            total += vs;
            if (method == kPorosityExact) {
                deposit_exact_one(g, load3(x, i), ri, p, scratch);
            } else {
                std::int64_t f;
                if (centre_cell(g, load3(x, i), f)) {
                    p.vol[f] += vs;
                    p.w2[f] += ri * ri;
                    p.w3[f] += ri * ri * ri;
                    inside += vs;
                }
            }
        }
        tot[t] = total;
        ins[t] = inside;
    }
    check_team(team, nt, "porosity deposit");
    DepositSums out;
    std::vector<double> sum(len);
    reduce_partials(part, nt, len, sum.data());
    out.volume.assign(sum.begin(), sum.begin() + nc);
    out.w2.assign(sum.begin() + nc, sum.begin() + 2 * nc);
    out.w3.assign(sum.begin() + 2 * nc, sum.end());
    for (int t = 0; t < nt; ++t) out.total += tot[t];
    if (method == kPorosityExact) {
        double in_grid = 0.0;
        for (double v : out.volume) in_grid += v;
        out.outside = out.total - in_grid;
    } else {
        double inside = 0.0;
        for (int t = 0; t < nt; ++t) inside += ins[t];
        out.outside = out.total - inside;
    }
    return out;
}

namespace {

// One candidate pair: lens volume (0 when apart) and, for cell_lens, its centre's cell.
inline double lens_of_pair(const DepositGrid& g, const double* x, const double* r, std::int64_t a, std::int64_t b,
                           double* cells) {
    const std::int64_t i = std::min(a, b), j = std::max(a, b);
    const Vec3 ci = load3(x, i);
    const Vec3 dv = load3(x, j) - ci;
    const double d = std::sqrt(norm2(dv));
    const double ri = r[i], rj = r[j];
    if (!(d < ri + rj)) return 0.0;
    const double v = sphere_lens_volume(d, ri, rj);
    if (cells != nullptr) {
        const double dsafe = d > 0.0 ? d : 1.0;
        const double t = std::clamp((d * d + ri * ri - rj * rj) / (2.0 * dsafe), 0.0, d);
        const Vec3 lc = ci + (t / dsafe) * dv;
        std::int64_t f;
        if (centre_cell(g, lc, f)) cells[f] += v;
    }
    return v;
}

template <class PairAt>
double lenses(const DepositGrid& g, std::int64_t nitems, std::vector<double>* cell_lens, int nthreads, PairAt body) {
    const int nt = team_size(static_cast<int>(std::min<std::int64_t>(nthreads, std::max<std::int64_t>(nitems, 1))));
    const std::size_t nc = cell_lens != nullptr ? static_cast<std::size_t>(g.cells()) : 0;
    std::vector<double> part(static_cast<std::size_t>(nt) * nc, 0.0), tot(static_cast<std::size_t>(nt), 0.0);
    int team = nt;   // (check_team)
#pragma omp parallel num_threads(nt)
    {
        const int t = thread_id();
        if (t == 0) team = team_now();
        const std::int64_t k0 = nitems * t / nt, k1 = nitems * (t + 1) / nt;
        double* cells = cell_lens != nullptr ? part.data() + static_cast<std::size_t>(t) * nc : nullptr;
        double s = 0.0;
        for (std::int64_t k = k0; k < k1; ++k) s += body(k, cells);
        tot[t] = s;
    }
    check_team(team, nt, "porosity lenses");
    if (cell_lens != nullptr) {
        cell_lens->assign(nc, 0.0);
        reduce_partials(part, nt, nc, cell_lens->data());
    }
    double total = 0.0;
    for (int t = 0; t < nt; ++t) total += tot[t];
    return total;
}

}  // namespace

double deposit_lenses(const DepositGrid& g, const double* x, const double* r, std::int64_t npairs,
                      const std::int64_t* i, const std::int64_t* j, std::vector<double>* cell_lens, int nthreads) {
    return lenses(g, npairs, cell_lens, nthreads,
                  [&](std::int64_t k, double* cells) { return lens_of_pair(g, x, r, i[k], j[k], cells); });
}

}  // namespace seepdem
