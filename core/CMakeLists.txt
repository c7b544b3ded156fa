# core: tensor, autograd, ops, the SIMD kernels and the framed binary files (binary_io).
file(GLOB MF_CORE_OPS CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/ops/*.cpp)
file(GLOB MF_CORE_KERNEL_DISPATCH CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/kernels/*_dispatch.cpp)
# Multi-ISA kernel bodies: kernels/isa_*.cpp are compiled once per ISA level.
file(GLOB MF_CORE_ISA_KERNELS CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/kernels/isa_*.cpp)

# xxHash (Debian libxxhash-dev): the XXH3-64 checksums of binary_io's framed files.
find_path(MF_XXHASH_INCLUDE_DIR xxhash.h REQUIRED)
find_library(MF_XXHASH_LIBRARY NAMES xxhash REQUIRED)

add_library(mf_core STATIC
  pool.cpp tensor.cpp autograd.cpp parallel.cpp profile.cpp version.cpp binary_io.cpp precision.cpp kernels/isa.cpp
  kernels/guided_posterior.cpp kernels/crossfade.cpp
  ${MF_CORE_OPS} ${MF_CORE_KERNEL_DISPATCH})
if(MF_FUZZ_COVERAGE_FLAGS)  # MF_FUZZ (root CMakeLists.txt): the framed-file parser the binary fuzz targets reach first
  set_source_files_properties(binary_io.cpp PROPERTIES COMPILE_OPTIONS "${MF_FUZZ_COVERAGE_FLAGS}"
                              SKIP_UNITY_BUILD_INCLUSION ON)
endif()
target_include_directories(mf_core PUBLIC ${PROJECT_SOURCE_DIR} ${MF_XXHASH_INCLUDE_DIR})
target_link_libraries(mf_core PUBLIC ${MF_XXHASH_LIBRARY})  # also used directly: dataset spec hashes, tests
target_compile_definitions(mf_core PRIVATE MF_VERSION="${PROJECT_VERSION}")
target_link_libraries(mf_core PUBLIC OpenMP::OpenMP_CXX)
if(MF_CORE_ISA_KERNELS)
  mf_add_multi_isa_sources(mf_core ${MF_CORE_ISA_KERNELS})
endif()

# The bf16 GEMM kernels (AVX512_BF16, vdpbf16ps): one translation unit with its own -m flags, never
# in a unity batch; chosen at run time only where cpuid reports AVX512_BF16 (gemm_dispatch.cpp).
include(CheckCXXCompilerFlag)
check_cxx_compiler_flag(-mavx512bf16 MF_COMPILER_HAS_AVX512BF16)
if(MF_COMPILER_HAS_AVX512BF16)
  add_library(mf_core_bf16 OBJECT kernels/bf16_gemm.cpp)
  set_target_properties(mf_core_bf16 PROPERTIES POSITION_INDEPENDENT_CODE ON UNITY_BUILD OFF)
  target_compile_options(mf_core_bf16 PRIVATE -mavx512f -mavx512vl -mavx512bw -mavx512dq -mavx512bf16 -mavx2
                         -mfma -fno-semantic-interposition)
  target_include_directories(mf_core_bf16 PRIVATE ${PROJECT_SOURCE_DIR})
  target_sources(mf_core PRIVATE $<TARGET_OBJECTS:mf_core_bf16>)
  target_compile_definitions(mf_core PRIVATE MF_HAVE_BF16_GEMM=1)
else()
  target_compile_definitions(mf_core PRIVATE MF_HAVE_BF16_GEMM=0)
endif()
