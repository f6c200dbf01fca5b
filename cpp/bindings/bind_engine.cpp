// Bindings of the engine (cpp/seepdem/engine.hpp): state arrays as zero-copy numpy views,
// set-up calls, and cycling with the GIL released.
#include "../seepdem/engine.hpp"
#include "common.hpp"

#include <nanobind/stl/array.h>
#include <nanobind/stl/optional.h>
#include <nanobind/stl/string.h>
#include <nanobind/stl/vector.h>

#include <algorithm>
#include <stdexcept>
#include <string>
#include <utility>

namespace seepdem::bind {

namespace {

using Arr3 = nb::ndarray<const double, nb::shape<-1, 3>, nb::c_contig, nb::device::cpu>;
using Arr1 = nb::ndarray<const double, nb::shape<-1>, nb::c_contig, nb::device::cpu>;
using ArrI = nb::ndarray<const std::int32_t, nb::shape<-1>, nb::c_contig, nb::device::cpu>;
using ArrL = nb::ndarray<const std::int64_t, nb::shape<-1>, nb::c_contig, nb::device::cpu>;

Wall& wall_at(Engine& e, std::int64_t i) {
    if (i < 0 || i >= static_cast<std::int64_t>(e.walls.size())) throw nb::index_error("wall index out of range");
    return e.walls[i];
}
std::array<double, 3> arr(Vec3 v) { return {v.x, v.y, v.z}; }
Vec3 vec(const std::array<double, 3>& a) { return {a[0], a[1], a[2]}; }

// The setter of a count of the engine's, from lo to hi (the error names the key, the value,
// the range and what it counts).
template <std::int64_t Engine::*Field>
auto bounded_count(const char* key, std::int64_t lo, std::int64_t hi, const char* what) {
    return [=](Engine& e, std::int64_t k) {
        if (k < lo || k > hi)
            throw std::invalid_argument(std::string(key) + " = " + std::to_string(k) + ": must be from " +
                                        std::to_string(lo) + " to " + std::to_string(hi) + " (" + what + ")");
        e.*Field = k;
    };
}

}  // namespace

void bind_engine(nb::module_& m) {
    nb::class_<Engine>(m, "Engine")
        .def(nb::init<>())
        // --- state views (valid until balls are added or removed, or the engine re-sorts) ---
        .def_prop_ro("pos", [](nb::handle_t<Engine> h) {
            Engine& e = nb::cast<Engine&>(h);
            return view(e.balls.pos, {static_cast<size_t>(e.balls.size()), 3}, h); })
        .def_prop_ro("vel", [](nb::handle_t<Engine> h) {
            Engine& e = nb::cast<Engine&>(h);
            return view(e.balls.vel, {static_cast<size_t>(e.balls.size()), 3}, h); })
        .def_prop_ro("omega", [](nb::handle_t<Engine> h) {
            Engine& e = nb::cast<Engine&>(h);
            return view(e.balls.omega, {static_cast<size_t>(e.balls.size()), 3}, h); })
        .def_prop_ro("force", [](nb::handle_t<Engine> h) {
            Engine& e = nb::cast<Engine&>(h);
            return view(e.balls.force, {static_cast<size_t>(e.balls.size()), 3}, h); })
        .def_prop_ro("torque", [](nb::handle_t<Engine> h) {
            Engine& e = nb::cast<Engine&>(h);
            return view(e.balls.torque, {static_cast<size_t>(e.balls.size()), 3}, h); })
        .def_prop_ro("applied_force", [](nb::handle_t<Engine> h) {
            Engine& e = nb::cast<Engine&>(h);
            e.balls.enable_applied();
            return view(e.balls.applied_force, {static_cast<size_t>(e.balls.size()), 3}, h); })
        .def_prop_ro("radius", [](nb::handle_t<Engine> h) {
            Engine& e = nb::cast<Engine&>(h);
            return view(e.balls.radius, {static_cast<size_t>(e.balls.size())}, h); })
        .def_prop_ro("mass", [](nb::handle_t<Engine> h) {
            Engine& e = nb::cast<Engine&>(h);
            // a copy: the masses are stored only when a group holds two densities
            const size_t n = static_cast<size_t>(e.balls.size());
            std::vector<double> m(n);
            const auto mv = e.balls.masses();
            for (size_t i = 0; i < n; ++i) m[i] = mv(static_cast<std::int64_t>(i));
            return owned_array(std::move(m), {n}); })
        .def_prop_ro("id", [](nb::handle_t<Engine> h) {
            Engine& e = nb::cast<Engine&>(h);
            return view(e.balls.id, {static_cast<size_t>(e.balls.size())}, h); })
        .def_prop_ro("group", [](nb::handle_t<Engine> h) {
            Engine& e = nb::cast<Engine&>(h);
            return view(e.balls.group, {static_cast<size_t>(e.balls.size())}, h); })
        .def_prop_ro("fixed", [](nb::handle_t<Engine> h) {
            Engine& e = nb::cast<Engine&>(h);
            e.balls.enable_fixed();   // allocated on first use (one byte a ball)
            return view(e.balls.fixed, {static_cast<size_t>(e.balls.size())}, h); })
        .def_prop_ro("size", [](const Engine& e) { return e.balls.size(); })
        // --- scalars ---
        .def_rw("dt", &Engine::dt)
        .def_rw("time", &Engine::time)
        .def_rw("step", &Engine::step)
        .def_rw("local_damping", &Engine::local_damping)
        .def_rw("nthreads", &Engine::nthreads)
        .def_rw("sort_interval", &Engine::sort_interval)
        .def_rw("contact_batch", &Engine::contact_batch,
                "1: plain (PFC linear) contacts through the batched, vectorised kernel; 0: the scalar loop")
        .def_prop_rw(
            "batch_lanes", [](const Engine& e) { return e.batch_lanes; },
            [](Engine& e, int k) {
                const int top = batch_lanes_max();
                if (!(k == 1 || k == 8 || k == 16) || k > top)
                    throw std::invalid_argument("batch_lanes = " + std::to_string(k) + ": must be one of " +
                                                std::string(top >= 16 ? "1, 8, 16" : top >= 8 ? "1, 8" : "1") +
                                                " (pairs a call of the batched kernel; this build's widest is " +
                                                std::to_string(top) + ")");
                e.batch_lanes = k;
            },
            "the most pairs a call of the batched kernel's lane arithmetic takes: 16 (AVX-512), 8 (AVX) or 1 "
            "(the same numbers at every width; default the build's widest)")
        .def_prop_ro_static("batch_lanes_max", [](nb::handle) { return batch_lanes_max(); },
                            "the widest batch_lanes this build has")
        .def_prop_ro_static("scalar_fma", [](nb::handle) { return scalar_fma(); },
                            "the scalar kernels contract FMAs (a native build on an FMA CPU): the batched kernel "
                            "then agrees with them to round-off; without, it gives their bits")
        .def_rw("prefetch_from", &Engine::prefetch_from,
                "balls from which the force pass prefetches its neighbours' state (beds larger than the caches)")
        .def_rw("premake_from", &Engine::premake_from,
                "first touches from which an advancing pass makes their records in place beforehand "
                "(the peak memory of a new bed's first step; the same results either way)")
        .def_rw("wall_batch", &Engine::wall_batch,
                "with contact_batch, the touching ball-wall contacts of an advancing pass of the plain or rrlinear "
                "kernel through the batched kernel too (false: the scalar loop; the same numbers to round-off)")
        .def_ro("wall_batch_passes", &Engine::wall_batch_passes, "force passes that batched the wall contacts so far (wall_batch)")
        .def_prop_rw(
            "wall_rows", [](const Engine& e) { return e.wall_rows; },
            bounded_count<&Engine::wall_rows>("wall_rows", 1, std::int64_t{1} << 30, "rows between two takes"),
            "with wall_batch, the batched pass takes the wall contacts of every wall_rows rows it has finished "
            "(the same numbers to round-off: in a graded bed a later row may add to a ball after its walls)")
        .def_rw("ghost_copies", &Engine::ghost_copies,
                "several threads: other blocks' balls read from packed copies (false: from the arrays; the same numbers)")
        .def_rw("block_merge", &Engine::block_merge,
                "several threads: each merges its block's contact records after the pass (false: one thread; the same records)")
        .def_rw("flat_gather", &Engine::flat_gather,
                "the batched gather of one model and one density in flat passes over chunks of entries "
                "(false: row by row; the same numbers)")
        .def_prop_rw(
            "flat_chunk", [](const Engine& e) { return e.flat_chunk; },
            bounded_count<&Engine::flat_chunk>("flat_chunk", 1, std::int64_t{1} << 20, "entries a chunk"),
            "entries a chunk of the flat gather takes, at most (and no more than a thread's block has); "
            "a row with more grows the chunk to its length for the rest of the pass")
        .def_ro("flat_passes", &Engine::flat_passes, "force passes that gathered flat so far (flat_gather)")
        .def_prop_ro("num_ghosts", &Engine::num_ghosts, "balls copied for other threads' blocks at the last pass that used copies")
        .def_rw("uniform_gather", &Engine::uniform_gather,
                "the batched gather's instance for one contact model and one density (False: the general one; "
                "the same numbers)")
        .def_ro("records_premade", &Engine::records_premade, "records made in place so far (premake_from)")
        .def_prop_rw("carry_in_place", [](const Engine& e) { return e.nl.carry_in_place; },
                     [](Engine& e, bool on) { e.nl.carry_in_place = on; },
                     "rebuilds carry the history in its own array: row by row where the balls keep their order, "
                     "else permuted in place (false: into a second array)")
        .def_prop_rw("skin", &Engine::skin, &Engine::set_skin)
        .def_rw("auto_skin", &Engine::auto_skin, "the skin follows the measured drift (Engine::auto_skin)")
        .def_rw("skin_lo", &Engine::skin_lo)
        .def_rw("skin_hi", &Engine::skin_hi)
        .def_rw("skin_bonded", &Engine::skin_bonded)
        .def_rw("skin_build_cost", &Engine::skin_build_cost)
        .def_prop_ro("step_at_build", &Engine::step_at_build)
        .def_prop_ro("pairs_near", [](const Engine& e) { return e.nl.pairs_near; },
                     "entries of the last build closer than r1 + r2 + skin / 2")
        .def("optimal_skin", &Engine::optimal_skin, nb::arg("used"), nb::arg("since"),
             "the automatic skin for the current list, had it used `used` [m] of its skin in `since` steps")
        .def_prop_rw("gravity", [](const Engine& e) { return arr(e.gravity); },
                     [](Engine& e, std::array<double, 3> g) { e.gravity = vec(g); })
        .def_prop_ro("next_id", &Engine::next_id)
        .def_prop_ro("num_pairs", [](const Engine& e) { return e.nl.num_pairs(); })
        .def_prop_ro("num_contact_models", [](const Engine& e) { return e.table.models.size(); },
                     "distinct contact models in the table (pairs of groups with the same model share one)")
        .def_prop_ro("num_history_records", [](const Engine& e) { return e.nl.num_records(); })
        .def_prop_ro("num_wall_candidates", [](const Engine& e) { return static_cast<std::int64_t>(e.nl.wc_ball.size()); })
        .def_prop_ro("builds", [](const Engine& e) { return e.nl.builds; })
        .def_prop_ro("bytes", &Engine::bytes)
        .def_prop_ro("memory", [](const Engine& e) {
            nb::dict d;
            for (const auto& kv : e.memory()) d[kv.first.c_str()] = kv.second;
            return d; })
        .def_prop_ro("timers", [](const Engine& e) {
            nb::dict d;
            d["build"] = e.t_build; d["force"] = e.t_force; d["integrate"] = e.t_integrate;
            double wait = 0.0;   // (summed over the threads, in thread order)
            for (const double q : e.t_force_wait_thread) wait += q;
            d["force_wait"] = wait;
            d["force_wait_thread"] = e.t_force_wait_thread;
            double walls = 0.0;   // (the same for the ball-wall candidates, a part of force)
            for (const double q : e.t_force_walls_thread) walls += q;
            d["force_walls"] = walls;
            d["force_walls_thread"] = e.t_force_walls_thread;
            return d; })
        // --- set-up ---
        .def("set_groups", &Engine::set_groups, nb::arg("ngroups"))
        .def("set_contact", &Engine::set_contact, nb::arg("ga"), nb::arg("gb"), nb::arg("params"))
        .def("clear_contacts", &Engine::clear_contacts)
        .def_prop_ro("history_stride", [](const Engine& e) { return e.nl.stride; })
        .def("bond_pairs", [](Engine& e, nb::ndarray<const std::uint8_t, nb::shape<-1>, nb::c_contig, nb::device::cpu> mask,
                              double gap) {
            std::vector<std::uint8_t> v(mask.data(), mask.data() + mask.shape(0));
            return e.bond_pairs(v, gap);
        }, nb::arg("mask"), nb::arg("gap"))
        .def_prop_ro("bonds_intact", &Engine::bonds_intact)
        .def_prop_ro("bonds_attached", [](const Engine& e) { return e.bonds.attached; },
                     "Parallel bonds evaluated with their pair's neighbour entry (the rest lie beyond the cutoff).")
        .def("save_state", [](const Engine& e) {
            const std::string s = e.save_state();
            return nb::bytes(s.data(), s.size());
        }, "The whole engine state as bytes (bit-identical restart, fluid fields included).")
        .def("load_state", [](Engine& e, nb::bytes b) {
            return e.load_state(std::string(b.c_str(), b.size()));
        }, nb::arg("state"), "Restore a state from save_state(); returns the thread count it was saved with.")
        .def("parallel_bonds", [](const Engine& e) {
            const size_t k = static_cast<size_t>(e.bonds.size());
            std::vector<std::int64_t> a(k), b(k);
            std::vector<double> fn(k), mt(k), fs(3 * k), mb(3 * k);
            // the engine orients a bond as its neighbour entry (which changes with the ball
            // order): reported with id1 < id2, by (id1, id2), the vectors on ball id1
            std::vector<size_t> order(k);
            for (size_t q = 0; q < k; ++q) order[q] = q;
            auto ends = [&](size_t q) {
                const std::int64_t u = e.balls.id[e.bonds.b1[q]], w = e.balls.id[e.bonds.b2[q]];
                return std::make_pair(std::min(u, w), std::max(u, w));
            };
            std::sort(order.begin(), order.end(), [&](size_t p, size_t q) { return ends(p) < ends(q); });
            for (size_t o = 0; o < k; ++o) {
                const size_t q = order[o];
                const bool flip = e.balls.id[e.bonds.b1[q]] > e.balls.id[e.bonds.b2[q]];
                const double sg = flip ? -1.0 : 1.0;
                a[o] = ends(q).first;
                b[o] = ends(q).second;
                const double* s = &e.bonds.state[q * kPBState];
                fn[o] = s[kPBFn];
                mt[o] = s[kPBMt];
                for (int c = 0; c < 3; ++c) {
                    fs[3 * o + c] = sg * s[kPBFs + c];
                    mb[3 * o + c] = sg * s[kPBMb + c];
                }
            }
            nb::dict d;
            d["id1"] = owned_array(std::move(a), {k});
            d["id2"] = owned_array(std::move(b), {k});
            d["fn"] = owned_array(std::move(fn), {k});
            d["fs"] = owned_array(std::move(fs), {k, 3});
            d["mt"] = owned_array(std::move(mt), {k});
            d["mb"] = owned_array(std::move(mb), {k, 3});
            return d;
        }, "Intact parallel bonds, by (id1, id2) with id1 < id2: normal force fn (tension +) [N], shear force "
           "fs on ball id1 (K, 3) [N], twisting moment mt [N m], bending moment mb on ball id1 (K, 3) [N m].")
        .def("breaks", [](const Engine& e) {
            const size_t k = e.breaks.size();
            std::vector<double> t(k), p(3 * k);
            std::vector<std::int64_t> a(k), b(k);
            std::vector<std::int32_t> mode(k);
            for (size_t q = 0; q < k; ++q) {
                const BondBreak& x = e.breaks[q];
                t[q] = x.time; a[q] = x.id1; b[q] = x.id2; mode[q] = x.mode;
                p[3 * q] = x.x; p[3 * q + 1] = x.y; p[3 * q + 2] = x.z;
            }
            nb::dict d;
            d["time"] = owned_array(std::move(t), {k});
            d["id1"] = owned_array(std::move(a), {k});
            d["id2"] = owned_array(std::move(b), {k});
            d["mode"] = owned_array(std::move(mode), {k});
            d["point"] = owned_array(std::move(p), {k, 3});
            return d;
        }, "Bond breaks so far: time [s], id1, id2, mode (1 tension, 2 shear, 3 separated), point [m].")
        .def("set_body_accel", [](Engine& e, int g, std::array<double, 3> a) {
            if (g < 0 || g >= e.table.ngroups) throw nb::index_error("group index out of range");
            for (int c = 0; c < 3; ++c) e.body_accel[3 * g + c] = a[c];
            e.invalidate(); }, nb::arg("group"), nb::arg("accel"))
        .def("add_balls", [](Engine& e, Arr3 pos, Arr1 radius, Arr1 density, ArrI group) {
            const size_t n = pos.shape(0);
            if (radius.shape(0) != n || density.shape(0) != n || group.shape(0) != n)
                throw std::invalid_argument("add_balls: arrays of different lengths");
            return e.add_balls(static_cast<std::int64_t>(n), pos.data(), radius.data(), density.data(), group.data());
        }, nb::arg("pos"), nb::arg("radius"), nb::arg("density"), nb::arg("group"))
        .def("remove_indices", [](Engine& e, ArrL idx) {
            std::vector<std::int64_t> v(idx.data(), idx.data() + idx.shape(0));
            e.remove_indices(v);
        }, nb::arg("indices"))
        .def("add_wall", &Engine::add_wall, nb::arg("wall"))
        .def_prop_ro("num_walls", [](const Engine& e) { return static_cast<std::int64_t>(e.walls.size()); })
        .def("get_wall", [](Engine& e, std::int64_t i) { return wall_at(e, i); }, nb::arg("index"))
        .def("set_wall_pos", [](Engine& e, std::int64_t i, std::array<double, 3> p) {
            wall_at(e, i).pos = vec(p); e.invalidate(); }, nb::arg("index"), nb::arg("pos"))
        .def("set_wall_vel", [](Engine& e, std::int64_t i, std::array<double, 3> v) {
            wall_at(e, i).vel = vec(v); }, nb::arg("index"), nb::arg("vel"))
        .def("set_wall_servo", [](Engine& e, std::int64_t i, int on, double stress, double area, double alpha,
                                  double vmax) {
            Wall& w = wall_at(e, i);
            w.servo = on; w.servo_stress = stress; w.servo_area = area; w.servo_alpha = alpha; w.servo_vmax = vmax;
            if (!on) w.vel = {0.0, 0.0, 0.0};
        }, nb::arg("index"), nb::arg("on"), nb::arg("stress"), nb::arg("area"), nb::arg("alpha"), nb::arg("vmax"))
        .def("set_wall_hole", [](Engine& e, std::int64_t i, int kind, double cu, double cv, double a, double b,
                                 std::array<double, 3> u, std::array<double, 3> v) {
            Wall& w = wall_at(e, i);
            w.hole = static_cast<HoleKind>(kind); w.hole_u = cu; w.hole_v = cv; w.hole_a = a; w.hole_b = b;
            if (w.kind == WallKind::Plane) { w.u = vec(u); w.v = vec(v); }
            e.invalidate();
        }, nb::arg("index"), nb::arg("kind"), nb::arg("cu"), nb::arg("cv"), nb::arg("a"), nb::arg("b"),
           nb::arg("u"), nb::arg("v"))
        .def("add_outlet", [](Engine& e, std::array<double, 3> lo, std::array<double, 3> hi) {
            return e.add_outlet(vec(lo), vec(hi)); }, nb::arg("lo"), nb::arg("hi"))
        .def_rw("outlet_interval", &Engine::outlet_interval)
        .def("removed", [](const Engine& e) {
            const size_t k = e.removed.size();
            std::vector<double> t(k), mass(k);
            std::vector<std::int64_t> id(k);
            std::vector<std::int32_t> g(k), o(k);
            for (size_t q = 0; q < k; ++q) {
                t[q] = e.removed[q].time; id[q] = e.removed[q].id; g[q] = e.removed[q].group;
                mass[q] = e.removed[q].mass; o[q] = e.removed[q].outlet;
            }
            nb::dict d;
            d["time"] = owned_array(std::move(t), {k});
            d["id"] = owned_array(std::move(id), {k});
            d["group"] = owned_array(std::move(g), {k});
            d["mass"] = owned_array(std::move(mass), {k});
            d["outlet"] = owned_array(std::move(o), {k});
            return d; })
        .def("invalidate", &Engine::invalidate)
        .def("sort_now", &Engine::sort_now)
        // --- running ---
        .def("cycle", &Engine::cycle, nb::arg("n"), nb::call_guard<nb::gil_scoped_release>())
        .def("ensure_forces", &Engine::ensure_forces)
        .def("critical_timestep", &Engine::critical_timestep)
        .def("sanity_scan", [](const Engine& e, double dt, std::optional<std::array<double, 3>> lo,
                               std::optional<std::array<double, 3>> hi) {
            if (lo.has_value() != hi.has_value()) throw nb::value_error("sanity_scan: give both lo and hi, or neither");
            Vec3 l{0, 0, 0}, u{0, 0, 0};
            if (lo) {
                l = vec(*lo);
                u = vec(*hi);
            }
            Engine::SanityScan s;
            {
                nb::gil_scoped_release release;
                s = e.sanity_scan(dt, lo ? &l : nullptr, lo ? &u : nullptr);
            }
            return nb::make_tuple(s.nonfinite, s.fastest, s.fraction, s.outside);
        }, nb::arg("dt"), nb::arg("lo").none() = nb::none(), nb::arg("hi").none() = nb::none(),
           "(first non-finite ball, fastest ball, its |v| dt / r, first ball outside the widened box); -1: none")
        .def("contacts", [](Engine& e) {
            ContactRecords c = e.contacts();
            const size_t k = c.i1.size();
            nb::dict d;
            d["i1"] = owned_array(std::move(c.i1), {k});
            d["i2"] = owned_array(std::move(c.i2), {k});
            d["id1"] = owned_array(std::move(c.id1), {k});
            d["id2"] = owned_array(std::move(c.id2), {k});
            d["fn"] = owned_array(std::move(c.fn), {k, 3});
            d["fs"] = owned_array(std::move(c.fs), {k, 3});
            d["normal"] = owned_array(std::move(c.normal), {k, 3});
            d["point"] = owned_array(std::move(c.point), {k, 3});
            d["overlap"] = owned_array(std::move(c.overlap), {k});
            d["kn"] = owned_array(std::move(c.kn), {k});
            d["ks"] = owned_array(std::move(c.ks), {k});
            d["bonded"] = owned_array(std::move(c.bonded), {k});
            d["torque1"] = owned_array(std::move(c.torque1), {k, 3});
            return d;
        })
        .def("neighbor_pairs", [](Engine& e) {
            e.ensure_forces();
            const size_t k = e.nl.nbr.size();
            std::vector<std::int64_t> a(k), b(k);
            for (std::int64_t i = 0; i < e.balls.size(); ++i)
                for (std::int64_t q = e.nl.row_start[i]; q < e.nl.row_start[i + 1]; ++q) {
                    a[q] = i;
                    b[q] = NeighborList::other(e.nl.nbr[q]);
                }
            return nb::make_tuple(owned_array(std::move(a), {k}), owned_array(std::move(b), {k}));
        }, "Index pairs (i, j) of the neighbour list (each pair once).");
}

}  // namespace seepdem::bind
