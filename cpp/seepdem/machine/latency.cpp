#include "latency.hpp"

#include <atomic>
#include <chrono>
#include <cmath>
#include <stdexcept>
#include <string>
#include <thread>

#if defined(__linux__)
#include <pthread.h>
#include <sched.h>
#endif

namespace seepdem {

double core_latency_ns(int cpu_a, int cpu_b, int rounds) {
    if (rounds < 1) throw std::invalid_argument("core_latency_ns: rounds = " + std::to_string(rounds) + ", need >= 1");
    if (cpu_a == cpu_b)   // (two spinning threads on one CPU would hand over once a time slice)
        throw std::invalid_argument("core_latency_ns: cpu_a = cpu_b = " + std::to_string(cpu_a) + ", need two CPUs");
#if defined(__linux__)
    cpu_set_t mask;
    CPU_ZERO(&mask);
    if (sched_getaffinity(0, sizeof(mask), &mask) != 0) return std::nan("");
    std::string allowed;
    for (int c = 0; c < CPU_SETSIZE; ++c)
        if (CPU_ISSET(c, &mask)) allowed += (allowed.empty() ? "" : " ") + std::to_string(c);
    for (const int c : {cpu_a, cpu_b})
        if (c < 0 || c >= CPU_SETSIZE || !CPU_ISSET(c, &mask))
            throw std::invalid_argument("core_latency_ns: cpu " + std::to_string(c) +
                                        " is not one this process may use (" + allowed + ")");
    const auto pin = [](int c) {
        cpu_set_t s;
        CPU_ZERO(&s);
        CPU_SET(c, &s);
        return pthread_setaffinity_np(pthread_self(), sizeof(s), &s) == 0;
    };
    cpu_set_t mine;
    CPU_ZERO(&mine);
    if (pthread_getaffinity_np(pthread_self(), sizeof(mine), &mine) != 0) return std::nan("");
    // the line the two threads hand over: odd values from the caller, even ones back
    alignas(64) std::atomic<long> turn{0};
    std::atomic<bool> ready{false}, pinned{true};
    std::thread other([&] {
        pinned = pin(cpu_b);
        ready = true;
        for (long k = 0; k < rounds; ++k) {
            while (turn.load(std::memory_order_acquire) != 2 * k + 1) {}
            turn.store(2 * k + 2, std::memory_order_release);
        }
    });
    const bool here = pin(cpu_a);
    while (!ready.load()) {}
    const auto t0 = std::chrono::steady_clock::now();
    for (long k = 0; k < rounds; ++k) {
        turn.store(2 * k + 1, std::memory_order_release);
        while (turn.load(std::memory_order_acquire) != 2 * k + 2) {}
    }
    const double s = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
    other.join();
    pthread_setaffinity_np(pthread_self(), sizeof(mine), &mine);
    if (!here || !pinned) return std::nan("");
    return s * 1e9 / (2.0 * rounds);
#else
    (void)cpu_a;
    (void)cpu_b;
    return std::nan("");
#endif
}

}  // namespace seepdem
