// Bindings of the fluid coupling (cpp/seepdem/coupling/fluid_force.hpp): push the per-cell
// fields of a flow solve into an engine, switch the fluid force off, and evaluate it.
#include "../seepdem/engine.hpp"
#include "common.hpp"

#include <nanobind/stl/array.h>

#include <cmath>
#include <stdexcept>

namespace seepdem::bind {

namespace {
using Arr1 = nb::ndarray<const double, nb::shape<-1>, nb::c_contig, nb::device::cpu>;
using Arr3 = nb::ndarray<const double, nb::shape<-1, 3>, nb::c_contig, nb::device::cpu>;
Vec3 vec(const std::array<double, 3>& a) { return {a[0], a[1], a[2]}; }
}  // namespace

void bind_coupling(nb::module_& m) {
    m.attr("CLOSURE_DRAG") = static_cast<int>(kClosureDrag);
    m.attr("CLOSURE_MOMENTUM") = static_cast<int>(kClosureMomentum);
    m.def("set_fluid_grid", [](Engine& e, std::array<double, 3> lo, std::array<double, 3> h, std::array<int, 3> n,
                               double density, double viscosity, std::array<double, 3> rho_g, int closure,
                               bool interstitial) {
        for (int a = 0; a < 3; ++a) {
            if (n[a] < 1) throw std::invalid_argument("set_fluid_grid: cell counts must be >= 1");
            if (!(h[a] > 0.0) || !std::isfinite(h[a])) throw std::invalid_argument("set_fluid_grid: cell sizes must be > 0");
        }
        if (closure != kClosureDrag && closure != kClosureMomentum)
            throw std::invalid_argument("set_fluid_grid: closure must be 0 (drag) or 1 (momentum)");
        if (!(density > 0.0) || !(viscosity > 0.0))
            throw std::invalid_argument("set_fluid_grid: density and viscosity must be > 0");
        FluidField& f = e.fluid;
        f.lo = vec(lo); f.h = vec(h);
        for (int a = 0; a < 3; ++a) f.n[a] = n[a];
        f.density = density; f.viscosity = viscosity; f.rho_g = vec(rho_g);
        f.closure = closure; f.interstitial = interstitial;
        const size_t nc = static_cast<size_t>(f.cells());
        f.flux.assign(3 * nc, 0.0);
        f.grad_p.assign(3 * nc, 0.0);
        {
            std::vector<double> one(nc, 1.0);
            f.set_porosity(one.data());
        }
        f.enabled = true;
        e.fluid_changed();
    }, nb::arg("engine"), nb::arg("lo"), nb::arg("cell_size"), nb::arg("shape"), nb::arg("density"),
       nb::arg("viscosity"), nb::arg("rho_g"), nb::arg("closure"), nb::arg("interstitial"),
       "Enable the fluid force on a grid (fields zero, porosity 1 until set_fluid_fields).")
    .def("set_fluid_fields", [](Engine& e, Arr3 flux, Arr1 porosity, Arr3 grad_p) {
        FluidField& f = e.fluid;
        const size_t nc = static_cast<size_t>(f.cells());
        if (!f.enabled) throw std::runtime_error("set_fluid_fields: call set_fluid_grid first");
        if (flux.shape(0) != nc || porosity.shape(0) != nc || grad_p.shape(0) != nc)
            throw std::invalid_argument("set_fluid_fields: expected one row per cell (" + std::to_string(nc) + ")");
        for (size_t c = 0; c < nc; ++c)
            if (!(porosity.data()[c] > 0.0)) throw std::invalid_argument("set_fluid_fields: porosity must be > 0");
        f.flux.assign(flux.data(), flux.data() + 3 * nc);
        f.set_porosity(porosity.data());
        f.grad_p.assign(grad_p.data(), grad_p.data() + 3 * nc);
        e.fluid_changed();
    }, nb::arg("engine"), nb::arg("flux"), nb::arg("porosity"), nb::arg("grad_p"),
       "Per-cell superficial velocity q (C-order flat cells, 3), porosity, dynamic pressure gradient.")
    .def("set_fluid_porosity", [](Engine& e, Arr1 porosity) {
        FluidField& f = e.fluid;
        const size_t nc = static_cast<size_t>(f.cells());
        if (!f.enabled || porosity.shape(0) != nc) throw std::invalid_argument("set_fluid_porosity: one value per cell");
        for (size_t c = 0; c < nc; ++c)
            if (!(porosity.data()[c] > 0.0)) throw std::invalid_argument("set_fluid_porosity: porosity must be > 0");
        f.set_porosity(porosity.data());
        e.fluid_changed();
    }, nb::arg("engine"), nb::arg("porosity"))
    .def("clear_fluid", [](Engine& e) {
        e.fluid = FluidField{};
        e.fluid_changed();
    }, nb::arg("engine"))
    .def("fluid_enabled", [](const Engine& e) { return e.fluid.enabled; }, nb::arg("engine"))
    .def("fluid_forces", [](Engine& e) {
        std::vector<double> f = e.fluid_forces();
        const size_t n = static_cast<size_t>(e.balls.size());
        return owned_array(std::move(f), {n, 3});
    }, nb::arg("engine"), "Fluid force on every ball at the current state [N], (N, 3); no side effects.");
}

}  // namespace seepdem::bind
