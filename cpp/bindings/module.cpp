// The compiled module seepdem._core: creates the areas, one binding file each.
#include "common.hpp"

#include "seepdem/machine/latency.hpp"
#include "seepdem/memory.hpp"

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
    m.def("core_latency_ns", &seepdem::core_latency_ns, nb::arg("cpu_a") = 0, nb::arg("cpu_b") = 1,
          nb::arg("rounds") = 100000, nb::call_guard<nb::gil_scoped_release>(),
          "one-way latency [ns] of a cache line handed between CPUs cpu_a and cpu_b (machine/latency.hpp)");
    m.def("huge_pages", []() { return seepdem::huge_pages.load(); },
          "whether the engine's arrays of 4 MB or more ask for transparent huge pages (memory.hpp)");
    m.def("set_huge_pages", [](bool on) { seepdem::huge_pages.store(on); }, nb::arg("on"),
          "ask (True, the default) or do not ask for huge pages for the arrays allocated from now on");
    seepdem::bind::bind_contact(m);
    seepdem::bind::bind_walls(m);
    seepdem::bind::bind_engine(m);
    seepdem::bind::bind_coupling(m);
}
