cmake_minimum_required(VERSION 3.18...3.31)
project(seepdem LANGUAGES CXX)

set(CMAKE_CXX_STANDARD 17)
set(CMAKE_CXX_STANDARD_REQUIRED ON)
if(NOT CMAKE_BUILD_TYPE AND NOT CMAKE_CONFIGURATION_TYPES)
  set(CMAKE_BUILD_TYPE Release CACHE STRING "" FORCE)
endif()

# pip builds seepdem from source on the machine that runs it, so the core is compiled for that
# CPU (AVX2/FMA where it has them: 12-25 % more particle-steps/s on the benchmarks here).  A
# wheel for other machines needs -Ccmake.define.SEEPDEM_NATIVE=OFF.  Results stay reproducible
# on one machine; between CPUs they differ at round-off (FMA contraction).
option(SEEPDEM_NATIVE "Optimise the core for the build machine's CPU (-march=native)" ON)
option(SEEPDEM_OPENMP "Use OpenMP when the compiler has it" ON)

find_package(Python 3.11 COMPONENTS Interpreter Development.Module REQUIRED)
find_package(nanobind CONFIG REQUIRED)

# The core: everything that loops over particles or contacts.
add_library(seepdem_core STATIC
  cpp/seepdem/engine.cpp
  cpp/seepdem/engine_state.cpp
  cpp/seepdem/contact/batch.cpp
  cpp/seepdem/neighbor/neighbor.cpp
  cpp/seepdem/coupling/porosity.cpp
  cpp/seepdem/coupling/fluid_balance.cpp
  cpp/seepdem/coupling/fluid_kernel.cpp
  cpp/seepdem/machine/latency.cpp)
# Hidden symbols: the core is linked into the one extension module, so its functions bind there
# and are called directly (with default visibility every call between them went through the
# PLT, interposable: the batch runs of the force pass, the wall contact test, the merge).
set_target_properties(seepdem_core PROPERTIES POSITION_INDEPENDENT_CODE ON CXX_VISIBILITY_PRESET hidden
                      VISIBILITY_INLINES_HIDDEN ON)
target_include_directories(seepdem_core PUBLIC cpp)
if(CMAKE_CXX_COMPILER_ID MATCHES "GNU|Clang")
  # -O3 without -ffast-math: results must be reproducible and IEEE (determinism tests).
  target_compile_options(seepdem_core PRIVATE -O3 -Wall -Wextra -Wno-unknown-pragmas)
  if(SEEPDEM_NATIVE)
    include(CheckCXXCompilerFlag)
    check_cxx_compiler_flag(-march=native SEEPDEM_HAS_MARCH_NATIVE)
    if(SEEPDEM_HAS_MARCH_NATIVE)
      target_compile_options(seepdem_core PRIVATE -march=native)
      # 256-bit vectors where the CPU has them: GCC 12 tunes a CPU it does not know (the
      # AMD EPYC of our 2-core machines) as znver1, which prefers 128-bit vectors and halves
      # the width of the vectorised kernels.  Where 256 is already the choice this is a no-op.
      check_cxx_compiler_flag(-mprefer-vector-width=256 SEEPDEM_HAS_PREFER_256)
      if(SEEPDEM_HAS_PREFER_256)
        target_compile_options(seepdem_core PRIVATE -mprefer-vector-width=256)
      endif()
    endif()
  endif()
  # The fluid force pass (fluid_kernel.hpp): no errno from sqrt and no FP traps, so that its
  # branch-free drag-law loop vectorises; no FMA contraction, so that the vector and scalar
  # paths do the same IEEE operations (bit-identical results). None of the three changes a value.
  # The batched plain contact kernel (contact/batch.hpp): the same three, for the same reasons,
  # and 512-bit vectors where the CPU has AVX-512 (a no-op elsewhere).  With AVX-512 the batch
  # runs in batch.cpp's Wide<Avx512, 2> (two 512-bit vectors side by side), with AVX in its Wide<Avx, 2> (two
  # 256-bit ones), and only a batch's last lanes, fewer than 8, go through the compiler-vectorised
  # loop that the preference widens.  The lanes' operations are the same IEEE ones at any width
  # (bit-identical results).
  set_source_files_properties(cpp/seepdem/contact/batch.cpp PROPERTIES
    COMPILE_OPTIONS "-fno-math-errno;-fno-trapping-math;-ffp-contract=off;-mprefer-vector-width=512")
  set_source_files_properties(cpp/seepdem/coupling/fluid_kernel.cpp PROPERTIES
    COMPILE_OPTIONS "-fno-math-errno;-fno-trapping-math;-ffp-contract=off")
endif()
find_package(Threads REQUIRED)   # (machine/latency.cpp: std::thread)
target_link_libraries(seepdem_core PUBLIC Threads::Threads)
if(SEEPDEM_OPENMP)
  find_package(OpenMP)
  if(OpenMP_CXX_FOUND)
    target_link_libraries(seepdem_core PUBLIC OpenMP::OpenMP_CXX)
  endif()
endif()

nanobind_add_module(_core NB_STATIC
  cpp/bindings/module.cpp
  cpp/bindings/bind_engine.cpp
  cpp/bindings/bind_contact.cpp
  cpp/bindings/bind_walls.cpp
  cpp/bindings/bind_coupling.cpp)
target_link_libraries(_core PRIVATE seepdem_core)

install(TARGETS _core LIBRARY DESTINATION seepdem)
