// The machine the engine runs on, as the benchmarks report it.
#pragma once

namespace seepdem {

// One-way latency [ns] of a cache line passed back and forth between a thread pinned to CPU
// cpu_a (the caller, its CPU mask given back after) and one pinned to cpu_b, over `rounds`
// round trips.  Between two cores that share a last-level cache it is some 30-60 ns; between
// dies or sockets 100-250 ns.  On a shared virtual machine the host may move the vCPUs from
// one to the other at any time, and threads that share memory (the force pass's neighbours
// across its thread blocks) pay for it while separate processes do not: the benchmarks take
// it before each run.  Throws std::invalid_argument for a CPU outside the process's mask, the
// same CPU twice or rounds < 1; returns NaN where threads cannot be pinned (not Linux).
double core_latency_ns(int cpu_a, int cpu_b, int rounds);

}  // namespace seepdem
