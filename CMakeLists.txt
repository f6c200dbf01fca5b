cmake_minimum_required(VERSION 3.18...3.31)
project(seepdem LANGUAGES CXX)

set(CMAKE_CXX_STANDARD 17)
set(CMAKE_CXX_STANDARD_REQUIRED ON)
if(NOT CMAKE_BUILD_TYPE AND NOT CMAKE_CONFIGURATION_TYPES)
  set(CMAKE_BUILD_TYPE Release CACHE STRING "" FORCE)
endif()

option(SEEPDEM_NATIVE "Optimise for the build machine's CPU (-march=native)" OFF)
option(SEEPDEM_OPENMP "Use OpenMP when the compiler has it" ON)

find_package(Python 3.11 COMPONENTS Interpreter Development.Module REQUIRED)
find_package(nanobind CONFIG REQUIRED)

# The core: everything that loops over particles or contacts.
add_library(seepdem_core STATIC
  cpp/seepdem/engine.cpp
  cpp/seepdem/engine_state.cpp
  cpp/seepdem/neighbor/neighbor.cpp
  cpp/seepdem/coupling/porosity.cpp
  cpp/seepdem/coupling/fluid_balance.cpp
  cpp/seepdem/coupling/fluid_kernel.cpp)
set_target_properties(seepdem_core PROPERTIES POSITION_INDEPENDENT_CODE ON)
target_include_directories(seepdem_core PUBLIC cpp)
if(CMAKE_CXX_COMPILER_ID MATCHES "GNU|Clang")
  # -O3 without -ffast-math: results must be reproducible and IEEE (determinism tests).
  target_compile_options(seepdem_core PRIVATE -O3 -Wall -Wextra -Wno-unknown-pragmas)
  if(SEEPDEM_NATIVE)
    target_compile_options(seepdem_core PRIVATE -march=native)
  endif()
  # The fluid force pass (fluid_kernel.hpp): no errno from sqrt and no FP traps, so that its
  # branch-free drag-law loop vectorises; no FMA contraction, so that the vector and scalar
  # paths do the same IEEE operations (bit-identical results). None of the three changes a value.
  set_source_files_properties(cpp/seepdem/coupling/fluid_kernel.cpp PROPERTIES
    COMPILE_OPTIONS "-fno-math-errno;-fno-trapping-math;-ffp-contract=off")
endif()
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
