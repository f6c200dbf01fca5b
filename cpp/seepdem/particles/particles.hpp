// Particle storage: a structure of arrays, one std::vector per quantity.
//
// Vector quantities are interleaved (N, 3) arrays so that Python sees them as zero-copy
// (N, 3) numpy views.  The order of particles changes (spatial sorting, deletion); the
// `id` array is the identity that survives it.
#pragma once

#include <cstdint>
#include <stdexcept>
#include <vector>

#include "../common.hpp"
#include "../memory.hpp"

namespace seepdem {

// Bits of Particles::fixed: a set bit holds that velocity component at its current value.
enum FixBits : std::uint8_t {
    kFixVx = 1, kFixVy = 2, kFixVz = 4, kFixWx = 8, kFixWy = 16, kFixWz = 32,
};

struct Particles {
    BigVector<double> pos, vel, omega;      // [m], [m/s], [rad/s]        (N, 3)
    BigVector<double> force, torque;        // unbalanced force [N] / moment [N m] (N, 3)
    BigVector<double> applied_force;        // user/fluid force added every step [N] (N, 3);
                                              // empty until enabled (saves 24 bytes a ball)
    BigVector<double> radius;               // [m]                         (N)
    // Masses: a ball's mass is mass_coef[group] r^3 (mass_coef = 4/3 pi density) while every
    // ball of a group has one density, and `mass` is empty (8 bytes a ball saved); once two
    // densities meet in a group, `mass` holds every ball's mass [kg] (N).  Read them through
    // masses() / mass_of(): the same formula either way, so switching changes nothing.
    BigVector<double> mass;
    std::vector<double> mass_coef;            // per group [kg/m^3]; NaN: no density yet
    bool masses_stored = false;
    BigVector<std::int64_t> id;             // stable identity             (N)
    BigVector<std::int32_t> group;          // material/statistics group   (N)
    BigVector<std::uint8_t> fixed;          // FixBits (N); empty until a ball is fixed
    bool fixed_enabled = false;

    std::int64_t size() const { return static_cast<std::int64_t>(radius.size()); }
    static double coef_of_density(double rho) { return rho * (4.0 / 3.0) * kPi; }
    struct Masses {   // plain view for the kernels: no hidden state
        const double* m;      // per-ball masses, or nullptr
        const double* coef;   // per group
        const std::int32_t* grp;
        const double* r;
        SEEPDEM_HD double operator()(std::int64_t i) const { return of(i, grp[i], r[i]); }
        // the same, from the ball's group and radius where the caller has them loaded
        SEEPDEM_HD double of(std::int64_t i, std::int32_t g, double ri) const {
            return m != nullptr ? m[i] : coef[g] * (ri * ri * ri);
        }
    };
    Masses masses() const {
        return {masses_stored ? mass.data() : nullptr, mass_coef.data(), group.data(), radius.data()};
    }
    double mass_of(std::int64_t i) const { return masses()(i); }
    // Store every ball's mass from now on (a group gets a second density).
    void store_masses() {
        if (masses_stored) return;
        const Masses mv = masses();
        mass.resize(radius.size());
        for (std::size_t i = 0; i < radius.size(); ++i) mass[i] = mv(static_cast<std::int64_t>(i));
        masses_stored = true;
    }
    bool has_applied() const { return !applied_force.empty() || applied_enabled; }
    void enable_applied() {
        applied_enabled = true;
        applied_force.resize(3 * radius.size(), 0.0);
    }
    bool applied_enabled = false;
    bool has_fixed() const { return !fixed.empty() || fixed_enabled; }
    void enable_fixed() {
        fixed_enabled = true;
        fixed.resize(radius.size(), 0);
    }

    // Moment of inertia of a solid sphere.
    SEEPDEM_HD static double inertia(double m, double r) { return 0.4 * m * r * r; }

    void reserve(std::int64_t n) {
        for (auto* v : {&pos, &vel, &omega, &force, &torque}) v->reserve(3 * n);
        if (has_applied()) applied_force.reserve(3 * n);
        radius.reserve(n); id.reserve(n); group.reserve(n);
        if (has_fixed()) fixed.reserve(n);
        if (masses_stored) mass.reserve(n);
    }

    // m: the ball's mass, stored only when masses are stored (see `mass`)
    void push_back(const double* x, double r, double m, std::int64_t pid, std::int32_t g) {
        for (int k = 0; k < 3; ++k) {
            pos.push_back(x[k]);
            vel.push_back(0.0); omega.push_back(0.0); force.push_back(0.0);
            torque.push_back(0.0);
        }
        if (has_applied()) applied_force.insert(applied_force.end(), 3, 0.0);
        if (masses_stored) mass.push_back(m);
        radius.push_back(r); id.push_back(pid); group.push_back(g);
        if (has_fixed()) fixed.push_back(0);
    }

    // Reorder so that new index k holds old particle order[k] (order may be shorter:
    // the particles not named are dropped).
    void permute(const std::vector<std::int64_t>& order) {
        permute3(pos, order); permute3(vel, order); permute3(omega, order);
        permute3(force, order); permute3(torque, order);
        if (has_applied()) permute3(applied_force, order);
        permute1(radius, order); permute1(id, order);
        if (masses_stored) permute1(mass, order);
        permute1(group, order);
        if (has_fixed()) permute1(fixed, order);
    }

private:
    template <class T>
    static void permute1(BigVector<T>& a, const std::vector<std::int64_t>& order) {
        BigVector<T> b(order.size());
        for (std::size_t k = 0; k < order.size(); ++k) b[k] = a[order[k]];
        a.swap(b);
    }
    static void permute3(BigVector<double>& a, const std::vector<std::int64_t>& order) {
        BigVector<double> b(3 * order.size());
        for (std::size_t k = 0; k < order.size(); ++k)
            for (int c = 0; c < 3; ++c) b[3 * k + c] = a[3 * order[k] + c];
        a.swap(b);
    }
};

}  // namespace seepdem
