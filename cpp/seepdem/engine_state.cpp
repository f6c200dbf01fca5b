// Engine::save_state / load_state: the whole state of a run as one binary blob, so that a
// run continued from it is bit-identical to one never stopped (same thread count).
//
// What is saved: the balls (every array, forces and torques included: the next cycle's law
// of motion uses them), walls (servos included), contact table, body forces, the neighbour
// list exactly as built (its order fixes the order of every force sum) with its contact
// history and rebuild reference, the parallel bonds, outlets, removals and bond breaks, the
// fluid fields of the last coupling push, time and counters.  What is not: scratch buffers.
// The blob is for the same build on the same platform (raw little-endian doubles); it starts
// with a magic word and a format version.
#include <cstring>
#include <stdexcept>
#include <type_traits>

#include "engine.hpp"

namespace seepdem {

namespace {

constexpr std::uint64_t kMagic = 0x5345455044454d31ULL;   // "SEEPDEM1"
// 3: history records only for the entries that touch (marked by the sign bit of nbr, in
//    entry order), 32-bit row offsets, masses from a density per group
// 4: bit 30 of nbr flags an entry held by a parallel bond; the bonds follow the entries
constexpr std::uint32_t kVersion = 5;

struct Writer {
    std::string out;
    template <class T>
    void pod(const T& v) {
        static_assert(std::is_trivially_copyable<T>::value, "raw write needs a trivially copyable type");
        out.append(reinterpret_cast<const char*>(&v), sizeof(T));
    }
    template <class V>   // a std::vector or a Buffer
    void vec(const V& v) {
        using T = typename V::value_type;
        static_assert(std::is_trivially_copyable<T>::value, "raw write needs a trivially copyable type");
        pod<std::uint64_t>(v.size());
        if (!v.empty()) out.append(reinterpret_cast<const char*>(v.data()), v.size() * sizeof(T));
    }
};

struct Reader {
    const std::string& in;
    std::size_t at = 0;
    void need(std::size_t n) {
        if (in.size() - at < n) throw std::runtime_error("engine state: truncated (the checkpoint is incomplete)");
    }
    template <class T>
    void pod(T& v) {
        need(sizeof(T));
        std::memcpy(&v, in.data() + at, sizeof(T));
        at += sizeof(T);
    }
    template <class V>   // a std::vector or a Buffer
    void vec(V& v) {
        using T = typename V::value_type;
        std::uint64_t n = 0;
        pod(n);
        if (n > (in.size() - at) / sizeof(T)) throw std::runtime_error("engine state: truncated or corrupt");
        v.resize(n);
        if (n) std::memcpy(v.data(), in.data() + at, n * sizeof(T));
        at += n * sizeof(T);
    }
};

// The same field list drives writing and reading (IO is Writer or Reader).
template <class IO, class E, class NL, class P, class B>
void fields(IO& io, E& e, NL& nl, P& p, B& bonds) {
    io.pod(e.gravity);
    io.vec(e.body_accel);
    io.pod(e.dt);
    io.pod(e.time);
    io.pod(e.step);
    io.pod(e.local_damping);
    io.pod(e.sort_interval);
    io.pod(e.auto_skin);
    io.pod(e.skin_lo);
    io.pod(e.skin_hi);
    io.pod(e.skin_bonded);
    io.pod(e.skin_build_cost);
    io.pod(e.outlet_interval);
    io.pod(e.t_build);
    io.pod(e.t_force);
    io.pod(e.t_integrate);
    // balls
    io.vec(p.pos); io.vec(p.vel); io.vec(p.omega); io.vec(p.force); io.vec(p.torque);
    io.vec(p.applied_force); io.vec(p.radius); io.vec(p.mass); io.vec(p.mass_coef); io.pod(p.masses_stored);
    io.vec(p.id); io.vec(p.group);
    io.vec(p.fixed); io.pod(p.fixed_enabled); io.pod(p.applied_enabled);
    // walls, contact table, outlets and records
    io.vec(e.walls);
    io.pod(e.table.ngroups);
    io.vec(e.table.models);
    io.vec(e.table.pair);
    io.vec(e.outlets);
    io.vec(e.removed);
    io.vec(e.breaks);
    // neighbour list as built
    io.vec(nl.row_start); io.vec(nl.nbr); io.vec(nl.hist);
    io.vec(nl.wc_ball); io.vec(nl.wc_wall); io.vec(nl.wc_hist);
    io.vec(nl.pos_at_build);
    io.pod(nl.ref_error);
    io.pod(nl.stride);
    io.vec(nl.hist_sign);
    io.pod(nl.skin);
    io.pod(nl.builds);
    io.pod(nl.pairs_near);
    io.pod(nl.bond_slot);
    // parallel bonds
    io.vec(bonds.b1); io.vec(bonds.b2); io.vec(bonds.state);
    // fluid fields of the last solve (the scratch arrays are rebuilt by every force pass)
    auto& f = e.fluid;
    io.pod(f.enabled); io.pod(f.lo); io.pod(f.h); io.pod(f.n); io.pod(f.density); io.pod(f.viscosity);
    io.pod(f.rho_g); io.pod(f.closure); io.pod(f.drag); io.pod(f.interstitial); io.pod(f.interpolate);
    io.vec(f.flux); io.vec(f.porosity); io.vec(f.grad_p); io.vec(f.log_porosity); io.vec(f.cell_terms);
}

}  // namespace

// What precedes the fields: identification, the layout check and the engine's private flags.
struct Header {
    std::uint64_t magic;
    std::uint32_t version, params_size, wall_size;
    std::int32_t threads;
    std::int64_t next_id, step_at_build;
    std::uint8_t dirty, forces_valid, unsorted;
};

std::string Engine::save_state() const {
    Writer w;
    Header h{};   // value-initialised: the padding bytes are zero, so equal states give equal blobs
    h.magic = kMagic;
    h.version = kVersion;
    h.params_size = static_cast<std::uint32_t>(sizeof(ContactParams));
    h.wall_size = static_cast<std::uint32_t>(sizeof(Wall));
    h.threads = static_cast<std::int32_t>(nthreads);
    h.next_id = next_id_;
    h.step_at_build = step_at_build_;
    h.dirty = dirty_;
    h.forces_valid = forces_valid_;
    h.unsorted = unsorted_;
    w.pod(h);
    fields(w, *this, nl, balls, bonds);
    return std::move(w.out);
}

int Engine::load_state(const std::string& blob) {
    Reader r{blob};
    Header h{};
    r.pod(h);
    if (h.magic != kMagic) throw std::runtime_error("engine state: not a seepdem engine state");
    if (h.version != kVersion)
        throw std::runtime_error("engine state: format version " + std::to_string(h.version) + ", this build reads " +
                                 std::to_string(kVersion));
    if (h.params_size != sizeof(ContactParams) || h.wall_size != sizeof(Wall))
        throw std::runtime_error("engine state: written by a different seepdem build (layout differs)");
    Engine e;   // read into a fresh engine, then swap: a failed read leaves this one as it was
    e.next_id_ = h.next_id;
    e.step_at_build_ = h.step_at_build;
    e.dirty_ = h.dirty != 0;
    e.forces_valid_ = h.forces_valid != 0;
    e.unsorted_ = h.unsorted != 0;
    fields(r, e, e.nl, e.balls, e.bonds);
    if (r.at != blob.size()) throw std::runtime_error("engine state: trailing bytes (corrupt)");
    {   // one record per marked neighbour entry, in bounds everywhere
        std::int64_t marked = 0;
        for (const std::int32_t v : e.nl.nbr) marked += NeighborList::owns_record(v) ? 1 : 0;
        const bool rows_ok = e.nl.row_start.empty()
                                 ? e.nl.nbr.empty()
                                 : e.nl.row_start.back() == static_cast<std::int64_t>(e.nl.nbr.size());
        if (e.nl.stride <= 0 || !rows_ok || marked * e.nl.stride != static_cast<std::int64_t>(e.nl.hist.size()) ||
            e.nl.wc_hist.size() != e.nl.wc_ball.size() * static_cast<std::size_t>(e.nl.stride))
            throw std::runtime_error("engine state: neighbour list and contact history disagree (corrupt)");
    }
    e.nthreads = nthreads;   // the thread count stays what this engine was given
    *this = std::move(e);
    // the bonds' layout along the entries is derived, not trusted: laid out again (the same
    // layout for a state this build wrote); a stale list is rebuilt, and laid out, before use
    bond_flags_ = true;
    if (!dirty_) attach_bonds();
    else bonds.attached = 0;
    return h.threads;
}

}  // namespace seepdem
