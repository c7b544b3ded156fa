cmake_minimum_required(VERSION 3.25)
project(moreflow VERSION 0.1.0 LANGUAGES C CXX)

# MoReFlow in C++: unpaired motion retargeting (VQ-VAE tokenizers + discrete codebook flow).
# One library target per folder; `moreflow` (cli/) and `moreflow-bench` (bench/) programs.

set(CMAKE_CXX_STANDARD 20)
set(CMAKE_CXX_STANDARD_REQUIRED ON)
set(CMAKE_CXX_EXTENSIONS OFF)
set(CMAKE_POSITION_INDEPENDENT_CODE ON)
if(NOT CMAKE_BUILD_TYPE)
  set(CMAKE_BUILD_TYPE Release)
endif()

option(MF_SANITIZE "Build with -fsanitize=address,undefined" OFF)
# ThreadSanitizer build (scripts/test builds it with clang, whose OpenMP runtime libomp loads the
# Archer tool under TSan, so OpenMP's barriers and reductions are seen as synchronisation;
# libgomp is not instrumented and would show every parallel region as a race).
option(MF_SANITIZE_THREAD "Build with -fsanitize=thread (use clang: libomp + Archer)" OFF)
# libFuzzer targets for the readers of hostile input (tests/fuzz/, docs/reliability.md); clang
# only. The libraries that hold the readers (kinematics, nn, vq, flow, infer, and core's framed
# files, core/binary_io.cpp) get -fsanitize=fuzzer-no-link (coverage fed back to the fuzzer), the
# targets -fsanitize=fuzzer; the rest (core's tensors and kernels, coupling, eval, viz, the CLI
# and the doctest suites) stays uninstrumented,
# so the rest of the ASan/UBSan suite does not pay for coverage counters in its training loops.
# scripts/test turns it on in its ASan/UBSan build, where every target is also a short ctest run.
option(MF_FUZZ "Build the libFuzzer targets of tests/fuzz (clang)" OFF)
option(MF_BUILD_TESTS "Build the doctest suite" ON)
option(MF_BUILD_BENCH "Build moreflow-bench" ON)
option(MF_BUILD_CLI "Build the moreflow program (the ThreadSanitizer build of scripts/test skips it)" ON)
# The Python module (python/, pybind11): built when pybind11 is found. scripts/test turns it off
# in its sanitizer builds (an instrumented module cannot load into an uninstrumented interpreter).
option(MF_PYTHON "Build the moreflow Python module when pybind11 is found" ON)
# Unity build: each target's sources compiled in batches of up to 8 files per translation unit,
# so the headers' inline code (CLI11, nlohmann-json, Eigen, doctest, the standard library) is
# compiled once per batch instead of once per file. scripts/test turns it on for its three builds;
# off by default (an edit then recompiles its whole batch). The per-ISA kernel copies never take
# part (cmake/MultiIsa.cmake): each kernel file stays one translation unit, as in every build.
option(MF_UNITY_BUILD "Compile each target's sources in batches (unity build)" OFF)
if(MF_UNITY_BUILD)
  set(CMAKE_UNITY_BUILD ON)
  set(CMAKE_UNITY_BUILD_BATCH_SIZE 8)
endif()

# No -march=native: the binaries run on any x86-64 with AVX2; kernels pick their ISA at run time.
add_compile_options(-Wall -Wextra -Wno-unused-parameter)
set(CMAKE_CXX_FLAGS_RELEASE "-O2 -DNDEBUG")
if(MF_SANITIZE)
  add_compile_options(-fsanitize=address,undefined -fno-omit-frame-pointer -fno-sanitize-recover=undefined)
  add_link_options(-fsanitize=address,undefined)
endif()
if(MF_FUZZ)
  if(NOT CMAKE_CXX_COMPILER_ID STREQUAL "Clang" OR NOT CMAKE_C_COMPILER_ID STREQUAL "Clang")
    message(FATAL_ERROR "MF_FUZZ needs clang (libFuzzer): configure with -DCMAKE_C_COMPILER=clang "
                        "-DCMAKE_CXX_COMPILER=clang++ (found ${CMAKE_CXX_COMPILER_ID} ${CMAKE_CXX_COMPILER_VERSION})")
  endif()
  if(MF_SANITIZE_THREAD)
    message(FATAL_ERROR "MF_FUZZ runs with ASan/UBSan (MF_SANITIZE), not with MF_SANITIZE_THREAD")
  endif()
  if(NOT MF_BUILD_TESTS)
    message(FATAL_ERROR "MF_FUZZ builds tests/fuzz: it needs MF_BUILD_TESTS=ON")
  endif()
  set(MF_FUZZ_COVERAGE_FLAGS -fsanitize=fuzzer-no-link)
endif()
if(MF_SANITIZE_THREAD)
  if(MF_SANITIZE)
    message(FATAL_ERROR "MF_SANITIZE and MF_SANITIZE_THREAD cannot be combined (ASan and TSan exclude each other)")
  endif()
  if(NOT CMAKE_CXX_COMPILER_ID STREQUAL "Clang")
    message(WARNING "MF_SANITIZE_THREAD with ${CMAKE_CXX_COMPILER_ID}: libgomp is not TSan-aware; expect false reports from OpenMP regions (use clang)")
  endif()
  add_compile_options(-fsanitize=thread -fno-omit-frame-pointer)
  add_link_options(-fsanitize=thread)
endif()

find_package(OpenMP REQUIRED)
find_package(Eigen3 3.3 REQUIRED NO_MODULE)
find_package(nlohmann_json 3 REQUIRED)
find_package(pugixml REQUIRED)
find_package(mujoco QUIET)
if(NOT mujoco_FOUND)
  find_library(MUJOCO_LIB NAMES mujoco REQUIRED)
  find_path(MUJOCO_INC mujoco/mujoco.h REQUIRED)
  add_library(mujoco::mujoco UNKNOWN IMPORTED)
  set_target_properties(mujoco::mujoco PROPERTIES IMPORTED_LOCATION ${MUJOCO_LIB}
                        INTERFACE_INCLUDE_DIRECTORIES ${MUJOCO_INC})
endif()

include(cmake/MultiIsa.cmake)
include(cmake/PrecompiledHeaders.cmake)

add_subdirectory(core)
# Module folders after core (a folder without a CMakeLists.txt is skipped; -DMF_MODULES=... trims).
set(MF_MODULES "nn;vq;flow;coupling;kinematics;eval;viz;infer;dist" CACHE STRING "module folders to build")
foreach(dir ${MF_MODULES})
  if(EXISTS ${PROJECT_SOURCE_DIR}/${dir}/CMakeLists.txt)
    add_subdirectory(${dir})
  endif()
endforeach()
if(MF_FUZZ)  # the readers' libraries (the five kinematics ones share a precompiled header: all or none)
  foreach(lib mf_kin_formats mf_kin_character mf_kin_ik mf_kin_synth mf_kin_dataset mf_nn mf_vq mf_flow mf_infer)
    if(TARGET ${lib})  # MF_MODULES may trim some away
      target_compile_options(${lib} PRIVATE ${MF_FUZZ_COVERAGE_FLAGS})
    endif()
  endforeach()
endif()
if(MF_BUILD_CLI)
  add_subdirectory(cli)
endif()
if(MF_BUILD_BENCH)
  add_subdirectory(bench)
endif()
if(MF_PYTHON AND (MF_SANITIZE OR MF_SANITIZE_THREAD))
  message(STATUS "moreflow Python module: skipped in a sanitizer build (pass -DMF_PYTHON=OFF to silence this)")
elseif(MF_PYTHON)
  add_subdirectory(python)
endif()
if(EXISTS ${PROJECT_SOURCE_DIR}/examples/CMakeLists.txt)
  add_subdirectory(examples)
endif()
if(MF_BUILD_TESTS)
  enable_testing()
  add_subdirectory(tests)
endif()
