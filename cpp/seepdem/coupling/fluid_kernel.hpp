// The per-step fluid force pass of the engine (coupling/fluid_kernel.cpp): the fluid force of
// fluid_force.hpp added to F for a block of balls, after their contact, gravity, body and
// applied forces (so the sum per ball is in the same order as when it was added per ball).
//
// Paths (all give the same numbers, bit for bit; tests/coupling/test_fluid_kernel.py):
//   scalar       fluid_force_at per ball: every closure, law and option;
//   batch        the drag closure without interpolation, every law: the balls of the block in
//                the grid gathered into batches of local arrays (slip, radius, G and the law
//                terms of their cells), the law (Reynolds number, exp / log) branch-free in one
//                loop the compiler vectorises (portable build: SSE2), the lanes outside the
//                fast range of exp / log redone by the scalar formula; the same IEEE operations
//                in the same order as the scalar path, no FMA (the file is compiled with
//                -ffp-contract=off);
//   batch_avx2   the same loop compiled for AVX2 (x86-64 with GCC / Clang only), chosen at run
//                time when the CPU has it.
// kFluidPathAuto picks batch_avx2, batch or scalar, in that order, as the case and CPU allow.
#pragma once

#include <cstdint>

#include "fluid_force.hpp"

namespace seepdem {

enum FluidKernelPath : int {
    kFluidPathAuto = 0,
    kFluidPathScalar = 1,
    kFluidPathBatch = 2,
    kFluidPathBatchAvx2 = 3,
};

// Whether a path can run on this build and CPU (auto and scalar always can).
bool fluid_kernel_path_available(int path);

// Whether the batch paths apply to these fields (drag closure, no interpolation).
bool fluid_batch_applies(const FluidField& f);

// F[i] += fluid force of ball i, for i in [i0, i1) with cell[i] >= 0 (cell = fluid_cell of the
// ball's centre, -1 outside the grid). vsum must be current for the momentum closure. A path
// that does not apply (or is unavailable) falls back to the next one down.
void add_fluid_forces(const FluidField& f, std::int64_t i0, std::int64_t i1, const std::int32_t* cell,
                      const double* x, const double* v, const double* r, double* F, int path = kFluidPathAuto);

}  // namespace seepdem
