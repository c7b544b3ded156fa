# One doctest executable per module folder (tests/<module>/*.cpp), each test case registered
# with ctest. Fixtures live in tests/fixtures (written by tests/fixtures/make_fixtures.py).
find_package(doctest REQUIRED)
include(doctest)

add_library(mf_test_main STATIC support/test_main.cpp)
target_link_libraries(mf_test_main PUBLIC doctest::doctest mf_core)
target_include_directories(mf_test_main PUBLIC ${PROJECT_SOURCE_DIR})
target_compile_definitions(mf_test_main PUBLIC
  MF_FIXTURE_DIR="${CMAKE_CURRENT_SOURCE_DIR}/fixtures"
  MF_SHARED_DATA_DIR="${PROJECT_SOURCE_DIR}/../shared/data"
  MF_SOURCE_DIR="${PROJECT_SOURCE_DIR}")

# mf_add_test_suite(<module> <libs>...): builds tests/<module>/*.cpp into mf_tests_<module>.
function(mf_add_test_suite module)
  file(GLOB srcs CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/${module}/*.cpp)
  if(MF_SANITIZE_THREAD)
    # The allocation-counting tests replace operator new/delete, which TSan's static runtime
    # defines as well (the link fails); they test no threading and run in the other two builds.
    list(FILTER srcs EXCLUDE REGEX "/(test_pool|test_no_alloc)\\.cpp$")
  endif()
  if(NOT srcs)
    return()
  endif()
  add_executable(mf_tests_${module} ${srcs})
  # Unity builds (MF_UNITY_BUILD): these files define file-local helpers under the same names as
  # another file of their suite (e.g. a toy config or a scratch folder tuned to that file), which
  # would clash in one translation unit; they compile on their own.
  set(alone core/test_determinism coupling/test_couple flow/test_flow_accumulate flow/test_pair_draw
      flow/test_continuous nn/test_resume vq/test_vq_accumulate vq/test_vq_run kinematics/test_ik kinematics/test_synth
      core/test_gemm_bf16 vq/test_vq_bf16 flow/test_flow_bf16)
  foreach(f ${alone})
    if(EXISTS ${CMAKE_CURRENT_SOURCE_DIR}/${f}.cpp)
      set_source_files_properties(${CMAKE_CURRENT_SOURCE_DIR}/${f}.cpp PROPERTIES SKIP_UNITY_BUILD_INCLUSION ON)
    endif()
  endforeach()
  target_link_libraries(mf_tests_${module} PRIVATE mf_test_main ${ARGN})
  if(CMAKE_CXX_COMPILER_ID STREQUAL "GNU" AND CMAKE_CXX_COMPILER_VERSION VERSION_LESS 13)
    # GCC 12's -Warray-bounds / -Wstringop-overflow false positives on std::string operator+ with
    # a literal (GCC bugs 105329, 105651), which the precompiled headers' inlining exposes in the
    # tests' path helpers (MF_SHARED_DATA_DIR + "/...").
    target_compile_options(mf_tests_${module} PRIVATE -Wno-array-bounds -Wno-stringop-overflow)
  endif()
  if(module MATCHES "^(core|coupling|infer|dist)$")
    mf_precompile_headers(mf_tests_${module} DOCTEST)
  elseif(module STREQUAL "nn")
    mf_precompile_headers(mf_tests_${module} DOCTEST JSON)
  else()  # the suites on kinematics: nlohmann-json and Eigen come with it
    mf_precompile_headers(mf_tests_${module} DOCTEST JSON EIGEN)
  endif()
  doctest_discover_tests(mf_tests_${module} TEST_PREFIX "${module}: "
    PROPERTIES ENVIRONMENT "OMP_WAIT_POLICY=PASSIVE"
    # An entry that ran no test case (e.g. a name that ctest split) fails instead of passing.
    FAIL_REGULAR_EXPRESSION "test cases: *0 [|]")
endfunction()

mf_add_test_suite(core mf_core)
foreach(module nn vq flow coupling kinematics eval viz infer dist)
  if(TARGET mf_${module})
    mf_add_test_suite(${module} mf_${module})
  endif()
endforeach()
if(TARGET mf_tests_flow AND TARGET mf_infer)
  # tests/flow/test_fast_sampler.cpp checks flow/fast_sampler.h against infer's engine
  target_link_libraries(mf_tests_flow PRIVATE mf_infer)
endif()
if(TARGET mf_cli_lib)
  mf_add_test_suite(cli mf_cli_lib)
endif()
if(MF_FUZZ)
  add_subdirectory(fuzz)
endif()
