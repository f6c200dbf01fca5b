// Bindings of the fluid coupling (cpp/seepdem/coupling/fluid_force.hpp): push the per-cell
// fields of a flow solve into an engine, switch the fluid force off, and evaluate it; and the
// porosity deposition (cpp/seepdem/coupling/porosity.hpp) behind fluid/porosity.py.
#include "../seepdem/coupling/fluid_kernel.hpp"
#include "../seepdem/coupling/porosity.hpp"
#include "../seepdem/engine.hpp"
#include "common.hpp"

#include <nanobind/stl/array.h>

#include <cmath>
#include <stdexcept>

namespace seepdem::bind {

namespace {
using Arr1 = nb::ndarray<const double, nb::shape<-1>, nb::c_contig, nb::device::cpu>;
using Arr3 = nb::ndarray<const double, nb::shape<-1, 3>, nb::c_contig, nb::device::cpu>;
using ArrI = nb::ndarray<const std::int64_t, nb::shape<-1>, nb::c_contig, nb::device::cpu>;
Vec3 vec(const std::array<double, 3>& a) { return {a[0], a[1], a[2]}; }

// The deposition grid from Python's Grid: lo, hi, cell size and counts (edges set by the caller).
DepositGrid deposit_grid(const std::array<double, 3>& lo, const std::array<double, 3>& hi,
                         const std::array<double, 3>& h, const std::array<int, 3>& n, const char* fn) {
    DepositGrid g;
    for (int a = 0; a < 3; ++a) {
        if (n[a] < 1)
            throw std::invalid_argument(std::string(fn) + ": shape[" + std::to_string(a) + "] = " +
                                        std::to_string(n[a]) + ": must be >= 1");
        if (!(h[a] > 0.0) || !std::isfinite(h[a]))
            throw std::invalid_argument(std::string(fn) + ": cell_size[" + std::to_string(a) + "] = " +
                                        std::to_string(h[a]) + ": must be finite and > 0");
        g.n[a] = n[a];
    }
    g.lo = vec(lo); g.hi = vec(hi); g.h = vec(h);
    return g;
}

int clamp_threads(int threads, const char* fn) {
    if (threads < 1)
        throw std::invalid_argument(std::string(fn) + ": threads = " + std::to_string(threads) + ": must be >= 1");
    return threads;
}

nb::object cells_or_none(std::vector<double>& cells, bool per_cell) {
    if (!per_cell) return nb::none();
    const size_t nc = cells.size();
    return owned_array(std::move(cells), {nc});
}
}  // namespace

void bind_coupling(nb::module_& m) {
    m.attr("CLOSURE_DRAG") = static_cast<int>(kClosureDrag);
    m.attr("CLOSURE_MOMENTUM") = static_cast<int>(kClosureMomentum);
    m.attr("DRAG_DI_FELICE") = static_cast<int>(kDragDiFelice);
    m.attr("DRAG_GIDASPOW") = static_cast<int>(kDragGidaspow);
    m.attr("DRAG_KOCH_HILL") = static_cast<int>(kDragKochHill);
    m.attr("DRAG_BEETSTRA") = static_cast<int>(kDragBeetstra);
    m.attr("FLUID_PATH_AUTO") = static_cast<int>(kFluidPathAuto);
    m.attr("FLUID_PATH_SCALAR") = static_cast<int>(kFluidPathScalar);
    m.attr("FLUID_PATH_BATCH") = static_cast<int>(kFluidPathBatch);
    m.attr("FLUID_PATH_BATCH_AVX2") = static_cast<int>(kFluidPathBatchAvx2);
    m.def("set_fluid_grid", [](Engine& e, std::array<double, 3> lo, std::array<double, 3> h, std::array<int, 3> n,
                               double density, double viscosity, std::array<double, 3> rho_g, int closure,
                               bool interstitial, int drag) {
        for (int a = 0; a < 3; ++a) {
            if (n[a] < 1) throw std::invalid_argument("set_fluid_grid: cell counts must be >= 1");
            if (!(h[a] > 0.0) || !std::isfinite(h[a])) throw std::invalid_argument("set_fluid_grid: cell sizes must be > 0");
        }
        if (closure != kClosureDrag && closure != kClosureMomentum)
            throw std::invalid_argument("set_fluid_grid: closure = " + std::to_string(closure) +
                                        ": must be 0 (drag) or 1 (momentum)");
        if (drag < kDragDiFelice || drag > kDragBeetstra)
            throw std::invalid_argument("set_fluid_grid: drag = " + std::to_string(drag) +
                                        ": must be 0 (di_felice), 1 (gidaspow), 2 (koch_hill) or 3 (beetstra)");
        if (!(density > 0.0) || !(viscosity > 0.0))
            throw std::invalid_argument("set_fluid_grid: density and viscosity must be > 0");
        FluidField& f = e.fluid;
        f.lo = vec(lo); f.h = vec(h);
        for (int a = 0; a < 3; ++a) f.n[a] = n[a];
        f.density = density; f.viscosity = viscosity; f.rho_g = vec(rho_g);
        f.closure = closure; f.interstitial = interstitial; f.drag = drag;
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
       nb::arg("drag") = static_cast<int>(kDragDiFelice),
       "Enable the fluid force on a grid (fields zero, porosity 1 until set_fluid_fields).")
    .def("set_fluid_interpolation", [](Engine& e, bool on) {
        e.fluid.interpolate = on;
        e.fluid_changed();
    }, nb::arg("engine"), nb::arg("on"),
       "Drag closure: fluid velocity and pressure gradient trilinear between cell centres (on) or the cell's own.")
    .def("set_fluid_fields", [](Engine& e, Arr3 flux, Arr1 porosity, Arr3 grad_p) {
        FluidField& f = e.fluid;
        const size_t nc = static_cast<size_t>(f.cells());
        if (!f.enabled) throw std::runtime_error("set_fluid_fields: call set_fluid_grid first");
        if (flux.shape(0) != nc || porosity.shape(0) != nc || grad_p.shape(0) != nc)
            throw std::invalid_argument("set_fluid_fields: expected one row per cell (" + std::to_string(nc) + ")");
        for (size_t c = 0; c < nc; ++c)
            if (!(porosity.data()[c] > 0.0)) throw std::invalid_argument("set_fluid_fields: porosity must be > 0");
        f.flux.assign(flux.data(), flux.data() + 3 * nc);
        f.grad_p.assign(grad_p.data(), grad_p.data() + 3 * nc);
        f.set_porosity(porosity.data());      // also refreshes the per-cell terms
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
    }, nb::arg("engine"), "Fluid force on every ball at the current state [N], (N, 3); no side effects.")
    // the engine's per-step fluid force pass (coupling/fluid_kernel.hpp) by a chosen path, for the tests
    .def("_fluid_forces_path", [](Engine& e, int path) {
        if (path < kFluidPathAuto || path > kFluidPathBatchAvx2)
            throw std::invalid_argument("_fluid_forces_path: unknown path " + std::to_string(path));
        const std::int64_t n = e.balls.size();
        std::vector<double> f(3 * static_cast<size_t>(n), 0.0);
        FluidField& ff = e.fluid;
        if (ff.enabled) {
            if (ff.closure == kClosureMomentum) fluid_cell_volumes(ff, n, e.balls.pos.data(), e.balls.radius.data());
            std::vector<std::int32_t> cell(static_cast<size_t>(n));
            for (std::int64_t i = 0; i < n; ++i)
                cell[i] = static_cast<std::int32_t>(fluid_cell(ff.lo, ff.h, ff.n, load3(e.balls.pos.data(), i)));
            add_fluid_forces(ff, 0, n, cell.data(), e.balls.pos.data(), e.balls.vel.data(), e.balls.radius.data(),
                             f.data(), path);
        }
        return owned_array(std::move(f), {static_cast<size_t>(n), 3});
    }, nb::arg("engine"), nb::arg("path"),
       "Fluid force on every ball by the engine's force pass on one path (FLUID_PATH_*) [N], (N, 3).")
    .def("_fluid_path_available", [](int path) { return fluid_kernel_path_available(path); }, nb::arg("path"))
    .def("_fluid_batch_applies", [](const Engine& e) { return fluid_batch_applies(e.fluid); }, nb::arg("engine"))
    .def("fluid_force_sum", [](Engine& e) {
        double vol = 0.0;
        const Vec3 s = fluid_force_total(e.fluid, e.balls.size(), e.balls.pos.data(), e.balls.vel.data(),
                                         e.balls.radius.data(), e.nthreads, &vol);
        return nb::make_tuple(std::array<double, 3>{s.x, s.y, s.z}, vol);
    }, nb::arg("engine"),
       "(sum of the fluid force over the balls in the grid [N], their volume [m^3]) at the current state.");

    // the kernels' inline exp and ln (coupling/fast_math.hpp), elementwise, for the tests
    m.def("_fast_exp", [](Arr1 x) {
        std::vector<double> y(x.shape(0));
        for (size_t k = 0; k < y.size(); ++k) y[k] = fast_exp(x.data()[k]);
        const size_t n = y.size();
        return owned_array(std::move(y), {n});
    }, nb::arg("x"));
    m.def("_fast_log", [](Arr1 x) {
        std::vector<double> y(x.shape(0));
        for (size_t k = 0; k < y.size(); ++k) y[k] = fast_log(x.data()[k]);
        const size_t n = y.size();
        return owned_array(std::move(y), {n});
    }, nb::arg("x"));

    m.attr("POROSITY_EXACT") = static_cast<int>(kPorosityExact);
    m.attr("POROSITY_CENTRE") = static_cast<int>(kPorosityCentre);
    m.def("deposit_spheres", [](Arr1 ex, Arr1 ey, Arr1 ez, std::array<double, 3> lo, std::array<double, 3> hi,
                                std::array<double, 3> h, Arr3 centers, Arr1 radii, int method, int threads) {
        const char* fn = "deposit_spheres";
        std::array<int, 3> n{static_cast<int>(ex.shape(0)) - 1, static_cast<int>(ey.shape(0)) - 1,
                             static_cast<int>(ez.shape(0)) - 1};
        DepositGrid g = deposit_grid(lo, hi, h, n, fn);
        g.edges[0] = ex.data(); g.edges[1] = ey.data(); g.edges[2] = ez.data();
        if (method != kPorosityExact && method != kPorosityCentre)
            throw std::invalid_argument("deposit_spheres: method = " + std::to_string(method) +
                                        ": must be 0 (exact) or 1 (centre)");
        if (radii.shape(0) != centers.shape(0))
            throw std::invalid_argument("deposit_spheres: radii: expected " + std::to_string(centers.shape(0)) +
                                        " values, got " + std::to_string(radii.shape(0)));
        const int nt = clamp_threads(threads, fn);
        DepositSums s;
        {
            nb::gil_scoped_release release;
            s = deposit_spheres(g, method, static_cast<std::int64_t>(radii.shape(0)), centers.data(), radii.data(), nt);
        }
        const size_t nc = s.volume.size();
        return nb::make_tuple(owned_array(std::move(s.volume), {nc}), owned_array(std::move(s.w2), {nc}),
                              owned_array(std::move(s.w3), {nc}), s.outside, s.total);
    }, nb::arg("edges_x"), nb::arg("edges_y"), nb::arg("edges_z"), nb::arg("lo"), nb::arg("hi"), nb::arg("cell_size"),
       nb::arg("centers"), nb::arg("radii"), nb::arg("method"), nb::arg("threads"),
       "Per-cell solid volume, sum f r^2, sum f r^3 (flat C-order cells), outside volume and total volume.");
    m.def("lens_volumes", [](std::array<double, 3> lo, std::array<double, 3> hi, std::array<double, 3> h,
                             std::array<int, 3> n, Arr3 centers, Arr1 radii, ArrI i, ArrI j, bool per_cell,
                             int threads) {
        const char* fn = "lens_volumes";
        const DepositGrid g = deposit_grid(lo, hi, h, n, fn);
        const int nt = clamp_threads(threads, fn);
        if (i.shape(0) != j.shape(0))
            throw std::invalid_argument("lens_volumes: pairs: i and j differ in length (" +
                                        std::to_string(i.shape(0)) + " and " + std::to_string(j.shape(0)) + ")");
        const std::int64_t nb_ = static_cast<std::int64_t>(radii.shape(0));
        for (size_t k = 0; k < i.shape(0); ++k)
            for (const std::int64_t q : {i.data()[k], j.data()[k]})
                if (q < 0 || q >= nb_)
                    throw std::invalid_argument("lens_volumes: pairs: index " + std::to_string(q) +
                                                " out of range [0, " + std::to_string(nb_) + ")");
        std::vector<double> cells;
        double total;
        {
            nb::gil_scoped_release release;
            total = deposit_lenses(g, centers.data(), radii.data(), static_cast<std::int64_t>(i.shape(0)), i.data(),
                                   j.data(), per_cell ? &cells : nullptr, nt);
        }
        return nb::make_tuple(total, cells_or_none(cells, per_cell));
    }, nb::arg("lo"), nb::arg("hi"), nb::arg("cell_size"), nb::arg("shape"), nb::arg("centers"), nb::arg("radii"),
       nb::arg("i"), nb::arg("j"), nb::arg("per_cell"), nb::arg("threads"),
       "Total lens volume of the overlapping candidate pairs, and (per_cell) the lens volume per cell of the "
       "lens centres.");
}

}  // namespace seepdem::bind
