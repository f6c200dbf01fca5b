// The fluid force summed over the balls (the momentum-balance record of every flow solve,
// src/seepdem/coupling.py): per-thread partial sums over contiguous blocks of balls, added in
// thread order, so a given thread count gives bit-identical sums.
#include "fluid_force.hpp"

#include <algorithm>

#include "../threads.hpp"

namespace seepdem {

Vec3 fluid_force_total(FluidField& f, std::int64_t n, const double* x, const double* v, const double* r,
                       int nthreads, double* inside_volume) {
    *inside_volume = 0.0;
    if (!f.enabled || n == 0) return {0.0, 0.0, 0.0};
    if (f.closure == kClosureMomentum) fluid_cell_volumes(f, n, x, r);
    const int nt = team_size(static_cast<int>(std::max<std::int64_t>(1, std::min<std::int64_t>(nthreads, n))));
    std::vector<double> part(4 * static_cast<std::size_t>(nt), 0.0);
    const FluidField& ff = f;
    int team = nt;   // (check_team)
#pragma omp parallel num_threads(nt)
    {
        const int t = thread_id();
        if (t == 0) team = team_now();
        const std::int64_t i0 = n * t / nt, i1 = n * (t + 1) / nt;
        Vec3 s{0.0, 0.0, 0.0};
        double vol = 0.0;
        for (std::int64_t i = i0; i < i1; ++i) {
            const std::int64_t c = fluid_cell(ff.lo, ff.h, ff.n, load3(x, i));
            if (c < 0) continue;
            s = s + fluid_force_at(ff, c, load3(x, i), load3(v, i), r[i]);
            vol += sphere_volume(r[i]);
        }
        double* p = part.data() + 4 * static_cast<std::size_t>(t);
        p[0] = s.x; p[1] = s.y; p[2] = s.z; p[3] = vol;
    }
    check_team(team, nt, "fluid force sum");
    Vec3 total{0.0, 0.0, 0.0};
    for (int t = 0; t < nt; ++t) {
        const double* p = part.data() + 4 * static_cast<std::size_t>(t);
        total = total + Vec3{p[0], p[1], p[2]};
        *inside_volume += p[3];
    }
    return total;
}

}  // namespace seepdem
