// Helpers shared by the binding files.
#pragma once

#include <nanobind/nanobind.h>
#include <nanobind/ndarray.h>

#include <vector>

namespace seepdem::bind {

namespace nb = nanobind;

// A numpy array that owns a std::vector (moved to the heap, freed with the array).
template <class T>
nb::object owned_array(std::vector<T>&& v, std::initializer_list<size_t> shape) {
    auto* heap = new std::vector<T>(std::move(v));
    nb::capsule owner(heap, [](void* p) noexcept { delete static_cast<std::vector<T>*>(p); });
    return nb::cast(nb::ndarray<nb::numpy, T>(heap->data(), shape, owner));
}

// A zero-copy numpy view of a std::vector owned by `owner` (kept alive by the view).
template <class T, class A>
nb::object view(std::vector<T, A>& v, std::initializer_list<size_t> shape, nb::handle owner) {
    return nb::cast(nb::ndarray<nb::numpy, T>(v.data(), shape, owner), nb::rv_policy::reference);
}

void bind_engine(nb::module_& m);
void bind_contact(nb::module_& m);
void bind_walls(nb::module_& m);
void bind_coupling(nb::module_& m);

}  // namespace seepdem::bind
