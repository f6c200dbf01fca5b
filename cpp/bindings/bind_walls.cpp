// Bindings of the wall struct (cpp/seepdem/walls).
#include "../seepdem/walls/walls.hpp"
#include "common.hpp"

#include <nanobind/stl/array.h>

namespace seepdem::bind {

namespace {
std::array<double, 3> arr(Vec3 v) { return {v.x, v.y, v.z}; }
Vec3 vec(const std::array<double, 3>& a) { return {a[0], a[1], a[2]}; }
}  // namespace

void bind_walls(nb::module_& m) {
    nb::enum_<WallKind>(m, "WallKind").value("Plane", WallKind::Plane).value("Rectangle", WallKind::Rectangle)
        .value("Cylinder", WallKind::Cylinder);
    nb::class_<Wall>(m, "WallData")
        .def(nb::init<>())
        .def_rw("kind", &Wall::kind)
        .def_prop_rw("pos", [](const Wall& w) { return arr(w.pos); }, [](Wall& w, std::array<double, 3> a) { w.pos = vec(a); })
        .def_prop_rw("normal", [](const Wall& w) { return arr(w.normal); }, [](Wall& w, std::array<double, 3> a) { w.normal = vec(a); })
        .def_prop_rw("u", [](const Wall& w) { return arr(w.u); }, [](Wall& w, std::array<double, 3> a) { w.u = vec(a); })
        .def_prop_rw("v", [](const Wall& w) { return arr(w.v); }, [](Wall& w, std::array<double, 3> a) { w.v = vec(a); })
        .def_rw("half_u", &Wall::half_u)
        .def_rw("half_v", &Wall::half_v)
        .def_rw("radius", &Wall::radius)
        .def_rw("axial_min", &Wall::axial_min)
        .def_rw("axial_max", &Wall::axial_max)
        .def_prop_rw("vel", [](const Wall& w) { return arr(w.vel); }, [](Wall& w, std::array<double, 3> a) { w.vel = vec(a); })
        .def_prop_ro("force", [](const Wall& w) { return arr(w.force); })
        .def_prop_ro("moment", [](const Wall& w) { return arr(w.moment); })
        .def_prop_ro("hole", [](const Wall& w) { return static_cast<int>(w.hole); })   // 0 none, 1 circle, 2 rectangle
        .def_ro("hole_u", &Wall::hole_u)
        .def_ro("hole_v", &Wall::hole_v)
        .def_ro("hole_a", &Wall::hole_a)
        .def_ro("hole_b", &Wall::hole_b)
        .def_rw("screen", &Wall::screen)
        .def_rw("servo", &Wall::servo)
        .def_rw("servo_stress", &Wall::servo_stress)
        .def_rw("servo_area", &Wall::servo_area)
        .def_rw("servo_alpha", &Wall::servo_alpha)
        .def_rw("servo_vmax", &Wall::servo_vmax)
        .def_ro("kn_sum", &Wall::kn_sum)
        .def_ro("contacts", &Wall::contacts);
}

}  // namespace seepdem::bind
