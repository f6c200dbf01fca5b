// The OpenMP teams of the core's parallel regions.
//
// Every region of the core that splits its work into one block per thread by thread number
// (balls n t / nt .. n (t + 1) / nt, or the force pass's blocks; not the work-shared loops) must
// run with the team it asked for: the block of a thread that OpenMP does not start is left
// undone.  OpenMP gives fewer threads than num_threads asks for where dynamic adjustment is on
// (OMP_DYNAMIC=true: libgomp then gives the processors, at most OMP_NUM_THREADS, less the
// load average), past the thread limit (OMP_THREAD_LIMIT) and inside an active region that
// cannot nest.  So each such region asks team_size for its count first, and checks after it
// that it got that team (check_team: an error, for instance for a region nested under a thread
// limit).  The threads a model reports (Model.threads) stay those asked for.
#pragma once

#include <algorithm>
#include <stdexcept>
#include <string>

#ifdef _OPENMP
#include <omp.h>
#endif

namespace seepdem {

// The team for `requested` threads (at least 1) that a region started from here gets: dynamic
// adjustment turned off for the calling thread (it stays off for that thread's later OpenMP
// regions, the core's or not), at most the thread limit, and 1 where the region could not nest.
inline int team_size(int requested) {
    int nt = std::max(1, requested);
#ifdef _OPENMP
    omp_set_dynamic(0);
    nt = std::min(nt, omp_get_thread_limit());
    if (omp_get_active_level() >= omp_get_max_active_levels()) nt = 1;
#else
    nt = 1;
#endif
    return nt;
}

// The number of this thread in its team (0 outside a region, or without OpenMP).
inline int thread_id() {
#ifdef _OPENMP
    return omp_get_thread_num();
#else
    return 0;
#endif
}

// The number of threads of the team running this (1 outside a region, or without OpenMP).
inline int team_now() {
#ifdef _OPENMP
    return omp_get_num_threads();
#else
    return 1;
#endif
}

// After a region that asked for nt threads and ran with `got` (team_now() in it): an error if
// they differ, since the missing threads' blocks were not done.
inline void check_team(int got, int nt, const char* what) {
    if (got != nt)
        throw std::runtime_error(std::string(what) + ": OpenMP ran " + std::to_string(got) + " of the " +
                                 std::to_string(nt) + " threads asked for, so part of the work was not done "
                                 "(the model's state is not to be trusted)");
}

}  // namespace seepdem
