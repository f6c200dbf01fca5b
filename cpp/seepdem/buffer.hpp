// A growable array of a trivially copyable type in one block (memory.hpp's big_alloc), which
// grows and shrinks in place where it can: the contact history of a large bed
// (NeighborList::hist).
//
// Why not std::vector: a vector changes its capacity by allocating a second block, copying and
// freeing the first, so that for a moment both are resident.  A block of 4 MB or more is a
// mapping of its own, which big_realloc remaps (mremap): growing moves no bytes, and shrinking
// gives the tail back to the OS in place.  On the 2,000,000-ball bench_scale bed the history is
// 50-90 MB, and its shrink after a build (a vector's copy) was the peak of the run's resident
// memory.
//
// The interface is the part of std::vector that the engine uses; resize() zero-fills what it
// adds (as a vector's value-initialisation does: all bits zero is 0.0).
#pragma once

#include <cstddef>
#include <cstdlib>
#include <cstring>
#include <new>
#include <type_traits>
#include <utility>

#include "memory.hpp"

namespace seepdem {

template <class T>
class Buffer {
    static_assert(std::is_trivially_copyable<T>::value, "Buffer holds trivially copyable values");

public:
    using value_type = T;

    Buffer() = default;
    Buffer(std::size_t n, const T& v) { assign(n, v); }
    Buffer(const Buffer& o) { *this = o; }
    Buffer(Buffer&& o) noexcept { swap(o); }
    Buffer& operator=(const Buffer& o) {
        if (this != &o) {
            n_ = 0;
            reserve(o.n_);
            if (o.n_ != 0) std::memcpy(p_, o.p_, o.n_ * sizeof(T));
            n_ = o.n_;
        }
        return *this;
    }
    Buffer& operator=(Buffer&& o) noexcept {
        Buffer(std::move(o)).swap(*this);
        return *this;
    }
    ~Buffer() { big_free(p_, cap_ * sizeof(T)); }

    std::size_t size() const { return n_; }
    std::size_t capacity() const { return cap_; }
    bool empty() const { return n_ == 0; }
    T* data() { return p_; }
    const T* data() const { return p_; }
    T* begin() { return p_; }
    T* end() { return p_ + n_; }
    const T* begin() const { return p_; }
    const T* end() const { return p_ + n_; }
    T& operator[](std::size_t k) { return p_[k]; }
    const T& operator[](std::size_t k) const { return p_[k]; }

    void swap(Buffer& o) noexcept {
        std::swap(p_, o.p_);
        std::swap(n_, o.n_);
        std::swap(cap_, o.cap_);
    }
    // capacity at least c (exactly c where it grows: no doubling)
    void reserve(std::size_t c) {
        if (c > cap_) set_capacity(c);
    }
    // n values; those added are zero (bits)
    void resize(std::size_t n) {
        reserve(n);
        if (n > n_) std::memset(static_cast<void*>(p_ + n_), 0, (n - n_) * sizeof(T));
        n_ = n;
    }
    void assign(std::size_t n, const T& v) {
        n_ = 0;
        reserve(n);
        for (std::size_t k = 0; k < n; ++k) p_[k] = v;
        n_ = n;
    }
    // capacity down to max(c, size()) where it is larger, in place (big_realloc)
    void shrink_to(std::size_t c) {
        if (c < n_) c = n_;
        if (c < cap_) set_capacity(c);
    }

private:
    void set_capacity(std::size_t c) {
        if (c == 0) {
            big_free(p_, cap_ * sizeof(T));
            p_ = nullptr;
            cap_ = 0;
            return;
        }
        p_ = static_cast<T*>(big_realloc(p_, cap_ * sizeof(T), c * sizeof(T)));
        cap_ = c;
    }

    T* p_ = nullptr;
    std::size_t n_ = 0, cap_ = 0;
};

}  // namespace seepdem
