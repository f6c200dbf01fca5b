// The compiled module seepdem._core: creates the areas, one binding file each.
#include "common.hpp"

#ifdef _OPENMP
#include <omp.h>
#endif

NB_MODULE(_core, m) {
    namespace nb = nanobind;
    m.doc() = "seepdem C++ core (particles, neighbour search, contacts, walls, integration)";
#ifdef _OPENMP
    m.attr("has_openmp") = true;
    m.def("max_threads", []() { return omp_get_max_threads(); });
    m.def("num_procs", []() { return omp_get_num_procs(); });
#else
    m.attr("has_openmp") = false;
    m.def("max_threads", []() { return 1; });
    m.def("num_procs", []() { return 1; });
#endif
    seepdem::bind::bind_contact(m);
    seepdem::bind::bind_walls(m);
    seepdem::bind::bind_engine(m);
    seepdem::bind::bind_coupling(m);
}
