// The engine's large arrays in transparent huge pages, where the kernel gives them on request.
//
// Why: the force pass reads a neighbour's radius, group, position, velocity and spin and adds
// to its force and moment: seven arrays, each a different 4 kB page.  On a bed of millions of
// balls the pages that one sweep of the rows keeps in use outnumber the TLB (Zen 5: 4,096
// entries of its second level, 16 MB of 4 kB pages), so that entries miss it and walk the page
// tables.  In 2 MB pages the whole 2,000,000-ball bed (about 400 MB) takes 200 entries.
//
// How: a block of kHugeFrom bytes or more is a mapping of its own (Linux: mmap, starting on a
// 2 MB boundary; freed by munmap, so its pages go back to the OS at once), and it asks
// madvise(MADV_HUGEPAGE) for its pages before they are first touched; a growth remaps it
// (mremap: in place, or its pages moved to a new mapping on a 2 MB boundary, no bytes copied).
// (From malloc, a block under glibc's mmap threshold, which rises to 32 MB, comes from the heap,
// often in pages touched before: those stay 4 kB.)  The kernel gives huge pages where
// /sys/kernel/mm/transparent_hugepage/enabled is "madvise", as here, or "always"; elsewhere, or
// where it refuses, the advice is a hint that does nothing.  The block's last, partial 2 MB
// stays in 4 kB pages, so an array occupies no more memory than before, except that a vector's
// capacity beyond its size is resident in whole 2 MB pages once any of it is touched.  It
// changes no value.  huge_pages (on by default) decides the advice of the blocks made from then
// on; a block that grows keeps its advice, and with the switch on the whole grown block is
// advised.
// Other systems: malloc, realloc and free.
#pragma once

#include <atomic>
#include <cstddef>
#include <cstdint>
#include <cstdlib>
#include <cstring>
#include <new>
#include <vector>

#if defined(__linux__)
#include <sys/mman.h>
#include <unistd.h>
#endif

namespace seepdem {

inline std::atomic<bool> huge_pages{true};
constexpr std::size_t kHugePage = std::size_t{2} << 20;
constexpr std::size_t kHugeFrom = std::size_t{4} << 20;

namespace memory_detail {

#if defined(__linux__)
inline std::size_t page_bytes() {
    static const std::size_t page = static_cast<std::size_t>(sysconf(_SC_PAGESIZE));
    return page;
}
inline std::size_t mapped_bytes(std::size_t bytes) { return (bytes + page_bytes() - 1) & ~(page_bytes() - 1); }

// The advice for the mapping p of `bytes`, all of it: the kernel puts huge pages only on the
// 2 MB ranges wholly inside it, so its partial last 2 MB stays in 4 kB pages either way.  (An
// advice for the whole 2 MB ranges alone would split the mapping in two, an advised part and the
// rest, and mremap cannot grow a range across two mappings: EFAULT.)
inline void advise(void* p, std::size_t bytes) {
#if defined(MADV_HUGEPAGE)
    if (!huge_pages.load(std::memory_order_relaxed)) return;
    (void)madvise(p, mapped_bytes(bytes), MADV_HUGEPAGE);
#else
    (void)p;
    (void)bytes;
#endif
}

// a mapping of `bytes` (>= kHugeFrom) that starts on a 2 MB boundary, advised
inline void* map(std::size_t bytes) {
    const std::size_t len = mapped_bytes(bytes);
    void* q = mmap(nullptr, len + kHugePage, PROT_READ | PROT_WRITE, MAP_PRIVATE | MAP_ANONYMOUS, -1, 0);
    if (q == MAP_FAILED) throw std::bad_alloc();
    const std::uintptr_t a = reinterpret_cast<std::uintptr_t>(q);
    const std::uintptr_t b = (a + kHugePage - 1) & ~(kHugePage - 1);
    if (b > a) munmap(q, b - a);                                         // the head before the boundary
    const std::size_t tail = (a + len + kHugePage) - (b + len);
    if (tail > 0) munmap(reinterpret_cast<void*>(b + len), tail);         // and the rest after the block
    advise(reinterpret_cast<void*>(b), bytes);
    return reinterpret_cast<void*>(b);
}
inline void unmap(void* p, std::size_t bytes) { munmap(p, mapped_bytes(bytes)); }
#endif

}  // namespace memory_detail

// A block of `bytes` for the engine's arrays (kHugeFrom or more: a mapping of its own, see above)
inline void* big_alloc(std::size_t bytes) {
#if defined(__linux__)
    if (bytes >= kHugeFrom) return memory_detail::map(bytes);
#endif
    void* p = std::malloc(bytes == 0 ? 1 : bytes);
    if (p == nullptr) throw std::bad_alloc();
    return p;
}
inline void big_free(void* p, std::size_t bytes) noexcept {
    if (p == nullptr) return;
#if defined(__linux__)
    if (bytes >= kHugeFrom) {
        memory_detail::unmap(p, bytes);
        return;
    }
#endif
    (void)bytes;
    std::free(p);
}
// The block p of `old` bytes as one of `bytes` (the values up to the smaller kept): between two
// mappings by mremap, which moves no bytes (and frees a shrunk tail at once); else by a copy
inline void* big_realloc(void* p, std::size_t old, std::size_t bytes) {
    if (p == nullptr) return big_alloc(bytes);
#if defined(__linux__)
    if (old >= kHugeFrom && bytes >= kHugeFrom) {
        const std::size_t from = memory_detail::mapped_bytes(old), to = memory_detail::mapped_bytes(bytes);
        // in place (a shrink as a rule; a growth where the addresses after it are free), else
        // its pages moved, without a copy, to a new mapping on a 2 MB boundary
        void* q = mremap(p, from, to, 0);
        if (q == MAP_FAILED) {
            void* dst = memory_detail::map(bytes);
            q = mremap(p, from, to, MREMAP_MAYMOVE | MREMAP_FIXED, dst);
            // (on a failure p is as it was; dst is left: the kernel may have unmapped it already,
            // and another thread may have mapped something there since.  Its pages were never
            // touched, so it holds address space only.)
            if (q == MAP_FAILED) throw std::bad_alloc();
        }
        // (with the switch on, all of the mapping: it stays one mapping with one advice)
        if (bytes > old) memory_detail::advise(q, bytes);
        return q;
    }
    if (old >= kHugeFrom || bytes >= kHugeFrom) {   // across the threshold: a copy
        void* q = big_alloc(bytes);
        std::memcpy(q, p, old < bytes ? old : bytes);
        big_free(p, old);
        return q;
    }
#endif
    (void)old;
    void* q = std::realloc(p, bytes == 0 ? 1 : bytes);
    if (q == nullptr) throw std::bad_alloc();
    return q;
}

// std::allocator's interface over big_alloc
template <class T>
struct BigAllocator {
    using value_type = T;
    BigAllocator() = default;
    template <class U>
    BigAllocator(const BigAllocator<U>&) noexcept {}
    T* allocate(std::size_t n) {
        if (n > static_cast<std::size_t>(-1) / sizeof(T)) throw std::bad_alloc();
        return static_cast<T*>(big_alloc(n * sizeof(T)));
    }
    void deallocate(T* p, std::size_t n) noexcept { big_free(p, n * sizeof(T)); }
    template <class U>
    bool operator==(const BigAllocator<U>&) const noexcept { return true; }
    template <class U>
    bool operator!=(const BigAllocator<U>&) const noexcept { return false; }
};

// a per-ball or per-entry array of the engine (std::vector, with the huge-page advice)
template <class T>
using BigVector = std::vector<T, BigAllocator<T>>;

}  // namespace seepdem
