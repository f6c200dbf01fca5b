// Bindings of the contact sub-model parameter structs (cpp/seepdem/contact).
#include "../seepdem/contact/linear.hpp"
#include "common.hpp"

namespace seepdem::bind {

void bind_contact(nb::module_& m) {
    nb::class_<LinearParams>(m, "LinearParams")
        .def(nb::init<>())
        .def_rw("from_modulus", &LinearParams::from_modulus)
        .def_rw("kn", &LinearParams::kn)
        .def_rw("ks", &LinearParams::ks)
        .def_rw("emod", &LinearParams::emod)
        .def_rw("kratio", &LinearParams::kratio)
        .def_rw("fric", &LinearParams::fric)
        .def_rw("beta_n", &LinearParams::beta_n)
        .def_rw("beta_s", &LinearParams::beta_s)
        .def_rw("no_tension", &LinearParams::no_tension);
    m.def("linear_stiffness", [](const LinearParams& p, double r1, double r2) {
        double kn, ks;
        linear_stiffness(p, r1, r2, kn, ks);
        return nb::make_tuple(kn, ks);
    }, nb::arg("params"), nb::arg("r1"), nb::arg("r2"),
       "(kn, ks) of a contact between radii r1 and r2 [m] (r2 <= 0: a wall).");
}

}  // namespace seepdem::bind
