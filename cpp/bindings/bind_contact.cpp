// Bindings of the contact-model parameters (cpp/seepdem/contact).
#include "../seepdem/contact/evaluate.hpp"
#include "common.hpp"

namespace seepdem::bind {

void bind_contact(nb::module_& m) {
    auto c = nb::class_<ContactParams>(m, "ContactParams");
    c.def(nb::init<>());
#define SEEPDEM_FIELD(name) c.def_rw(#name, &ContactParams::name);
    SEEPDEM_CONTACT_PARAMS_FIELDS(SEEPDEM_FIELD)
#undef SEEPDEM_FIELD
    m.def("contact_stiffness", [](const ContactParams& p, double r1, double r2, double overlap) {
        double kn, ks;
        contact_stiffness(p, r1, r2, overlap, kn, ks);
        return nb::make_tuple(kn, ks);
    }, nb::arg("params"), nb::arg("r1"), nb::arg("r2"), nb::arg("overlap") = 0.0,
       "(kn, ks) [N/m] between radii r1 and r2 [m] (r2 <= 0: a wall) at an overlap [m].");
    m.def("history_size", [](const ContactParams& p) { return history_size(p); });
}

}  // namespace seepdem::bind
