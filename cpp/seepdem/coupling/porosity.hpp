// Porosity deposition of spheres onto a structured fluid grid (the C++ path of
// src/seepdem/fluid/porosity.py, whose numpy implementation stays as the reference).
//
// Exact method: each sphere's volume is split among the cells it intersects by the analytic
// sphere-box volume, written with the corner function of the unit ball
//
//   G(x, y, z) = |B_1 ∩ {X < x, Y < y, Z < z}|
//
// (closed form, the construction of src/seepdem/geometry.py: caps V1, wedges V2 and the corner
// V3 from Gauss-Bonnet and the divergence theorem, Strobl, Formella & Pöschel, J. Comput. Phys.
// 311 (2016) 158). A sphere's cell volumes are the triple differences of G on the lattice of
// the grid planes within its extent, so its deposited total telescopes to (4/3) π r³ for any
// cell size; a sphere wholly inside one cell skips G. Centre method: the whole volume goes to
// the cell holding the centre (the goaf study's method). Both also deposit the per-cell sums
// of (volume fraction) r² and r³ for the Sauter-mean diameter.
//
// Threads: the spheres are split into one contiguous block per thread; each thread deposits
// into its own partial grid and the partial grids are added in thread order, so a given
// thread count gives bit-identical results (different counts agree to round-off).
//
// Overlap lenses: the pairwise lens volumes of overlapping spheres from candidate pairs (a
// neighbour list), their total, and optionally their volumes per cell of the lens centres.
#pragma once

#include <cstdint>
#include <vector>

#include "../common.hpp"

namespace seepdem {

// ---------------------------------------------------------------- unit-ball building blocks
// Distances a, b, c >= 0 from the centre of the unit ball.

// |B ∩ {X > a}|, a in [0, 1].
SEEPDEM_HD double unit_cap(double a) { return kPi * (1.0 - a) * (1.0 - a) * (2.0 + a) / 3.0; }

// |B ∩ {X > a, Y > b}| (0 when a² + b² >= 1).
SEEPDEM_HD double unit_wedge(double a, double b) {
    const double zab2 = 1.0 - a * a - b * b;
    if (!(zab2 > 0.0)) return 0.0;
    const double zab = std::sqrt(zab2);
    const double phi_a = std::atan2(zab, b);
    const double phi_b = std::atan2(zab, a);
    const double gamma = std::atan2(zab, a * b);
    const double s = 2.0 * gamma - 2.0 * a * phi_a - 2.0 * b * phi_b;
    const double area_x = (1.0 - a * a) * phi_a - b * zab;
    const double area_y = (1.0 - b * b) * phi_b - a * zab;
    return (s - a * area_x - b * area_y) / 3.0;
}

// |B ∩ {X > a, Y > b, Z > c}| (0 when a² + b² + c² >= 1).
SEEPDEM_HD double unit_octant(double a, double b, double c) {
    if (!(a * a + b * b + c * c < 1.0)) return 0.0;
    const double zab = std::sqrt(std::fmax(1.0 - a * a - b * b, 0.0));
    const double yac = std::sqrt(std::fmax(1.0 - a * a - c * c, 0.0));
    const double xbc = std::sqrt(std::fmax(1.0 - b * b - c * c, 0.0));
    const double g_ab = std::atan2(zab, a * b);
    const double g_ac = std::atan2(yac, a * c);
    const double g_bc = std::atan2(xbc, b * c);
    const double d_a = std::atan2(zab, b) - std::atan2(c, yac);
    const double d_b = std::atan2(xbc, c) - std::atan2(a, zab);
    const double d_c = std::atan2(yac, a) - std::atan2(b, xbc);
    const double s = g_ab + g_ac + g_bc - kPi - a * d_a - b * d_b - c * d_c;
    const double area_a = 0.5 * ((1.0 - a * a) * d_a - c * yac - b * zab) + b * c;
    const double area_b = 0.5 * ((1.0 - b * b) * d_b - a * zab - c * xbc) + c * a;
    const double area_c = 0.5 * ((1.0 - c * c) * d_c - b * xbc - a * yac) + a * b;
    const double v = (s - a * area_a - b * area_b - c * area_c) / 3.0;
    return std::fmax(v, 0.0);
}

// The corner function G of the unit ball, arguments clipped to [-1, 1]: [X < x] = H(x) - s(x)
// [X > |x|] per axis (s = +1, H = 1 for x >= 0; s = -1, H = 0 for x < 0), expanded over the three
// axes (geometry._unit_corner). Zero as soon as one argument is <= -1.
SEEPDEM_HD double unit_corner(double x, double y, double z) {
    if (x <= -1.0 || y <= -1.0 || z <= -1.0) return 0.0;
    x = std::fmin(x, 1.0);
    y = std::fmin(y, 1.0);
    z = std::fmin(z, 1.0);
    const double sx = x >= 0.0 ? 1.0 : -1.0, sy = y >= 0.0 ? 1.0 : -1.0, sz = z >= 0.0 ? 1.0 : -1.0;
    const double hx = (sx + 1.0) * 0.5, hy = (sy + 1.0) * 0.5, hz = (sz + 1.0) * 0.5;
    const double ax = std::fabs(x), ay = std::fabs(y), az = std::fabs(z);
    double g = (4.0 / 3.0) * kPi * hx * hy * hz;
    g = g - sx * unit_cap(ax) * hy * hz - sy * unit_cap(ay) * hx * hz - sz * unit_cap(az) * hx * hy;
    g = g + sx * sy * unit_wedge(ax, ay) * hz + sx * sz * unit_wedge(ax, az) * hy +
        sy * sz * unit_wedge(ay, az) * hx;
    g = g - sx * sy * sz * unit_octant(ax, ay, az);
    return g;
}

// Lens volume of two spheres of radii r1, r2 with centres d apart (contained: the smaller
// sphere; apart: 0), as geometry.sphere_lens_volume.
SEEPDEM_HD double sphere_lens_volume(double d, double r1, double r2) {
    const double s = r1 + r2;
    if (d <= std::fabs(r1 - r2)) {
        const double m = std::fmin(r1, r2);
        return (4.0 * kPi / 3.0) * (m * m * m);
    }
    if (!(d < s)) return 0.0;
    const double dr = r1 - r2;
    return kPi * (s - d) * (s - d) * (d * d + 2.0 * d * s - 3.0 * dr * dr) / (12.0 * d);
}

// ---------------------------------------------------------------- deposition
// The grid: face coordinates per axis (n[a] + 1 increasing values, as Grid.edges) for the
// exact method; lo, hi and the cell size for the centre method and the lens centres (the
// arithmetic of Grid.contains / Grid.flat_index).
struct DepositGrid {
    const double* edges[3] = {nullptr, nullptr, nullptr};
    int n[3] = {0, 0, 0};
    Vec3 lo{0.0, 0.0, 0.0}, hi{0.0, 0.0, 0.0}, h{1.0, 1.0, 1.0};
    std::int64_t cells() const { return static_cast<std::int64_t>(n[0]) * n[1] * n[2]; }
};

// Per-cell solid volume [m³] and the Sauter weights Σ f r², Σ f r³ (f: the fraction of a
// sphere's volume in the cell), plus the volume outside the grid and the total.
struct DepositSums {
    std::vector<double> volume, w2, w3;
    double outside = 0.0, total = 0.0;
};

enum PorosityMethod : int { kPorosityExact = 0, kPorosityCentre = 1 };

DepositSums deposit_spheres(const DepositGrid& g, int method, std::int64_t nballs, const double* x, const double* r,
                            int nthreads);

// Lenses of the overlapping pairs among the candidates (i[k], j[k]) (any order, repeats of a
// pair are counted again, as pair_overlaps). Returns the total lens volume; when cell_lens is
// given it receives (cells) the lens volume per cell of the lens centres (inside the grid).
double deposit_lenses(const DepositGrid& g, const double* x, const double* r, std::int64_t npairs,
                      const std::int64_t* i, const std::int64_t* j, std::vector<double>* cell_lens, int nthreads);

}  // namespace seepdem
