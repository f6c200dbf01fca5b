// Bindings of the contact-model parameters (cpp/seepdem/contact).
#include "../seepdem/contact/evaluate.hpp"
#include "common.hpp"

namespace seepdem::bind {

void bind_contact(nb::module_& m) {
    auto c = nb::class_<ContactParams>(m, "ContactParams");
    c.def(nb::init<>());
#define SEEPDEM_FIELD(name) c.def_rw(#name, &ContactParams::name)
    SEEPDEM_FIELD(normal); SEEPDEM_FIELD(from_modulus); SEEPDEM_FIELD(kn); SEEPDEM_FIELD(ks);
    SEEPDEM_FIELD(emod); SEEPDEM_FIELD(kratio); SEEPDEM_FIELD(estar); SEEPDEM_FIELD(gstar);
    SEEPDEM_FIELD(damping); SEEPDEM_FIELD(beta_n); SEEPDEM_FIELD(beta_s); SEEPDEM_FIELD(restitution);
    SEEPDEM_FIELD(no_tension); SEEPDEM_FIELD(tangential); SEEPDEM_FIELD(fric); SEEPDEM_FIELD(rolling);
    SEEPDEM_FIELD(rfric); SEEPDEM_FIELD(rdamp); SEEPDEM_FIELD(twisting); SEEPDEM_FIELD(tfric);
    SEEPDEM_FIELD(cohesion); SEEPDEM_FIELD(ced); SEEPDEM_FIELD(bond); SEEPDEM_FIELD(cb_tension);
    SEEPDEM_FIELD(cb_shear); SEEPDEM_FIELD(pb_radmult); SEEPDEM_FIELD(pb_kn); SEEPDEM_FIELD(pb_ks);
    SEEPDEM_FIELD(pb_ten); SEEPDEM_FIELD(pb_coh); SEEPDEM_FIELD(pb_tanfa); SEEPDEM_FIELD(pb_mcf);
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
