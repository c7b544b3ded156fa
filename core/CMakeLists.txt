# core: tensor, autograd, ops and the SIMD kernels.
file(GLOB MF_CORE_OPS CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/ops/*.cpp)
file(GLOB MF_CORE_KERNEL_DISPATCH CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/kernels/*_dispatch.cpp)
# Multi-ISA kernel bodies: kernels/isa_*.cpp are compiled once per ISA level.
file(GLOB MF_CORE_ISA_KERNELS CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/kernels/isa_*.cpp)

add_library(mf_core STATIC
  pool.cpp tensor.cpp autograd.cpp parallel.cpp version.cpp kernels/isa.cpp
  kernels/guided_posterior.cpp kernels/crossfade.cpp
  ${MF_CORE_OPS} ${MF_CORE_KERNEL_DISPATCH})
target_include_directories(mf_core PUBLIC ${PROJECT_SOURCE_DIR})
target_compile_definitions(mf_core PRIVATE MF_VERSION="${PROJECT_VERSION}")
target_link_libraries(mf_core PUBLIC OpenMP::OpenMP_CXX)
if(MF_CORE_ISA_KERNELS)
  mf_add_multi_isa_sources(mf_core ${MF_CORE_ISA_KERNELS})
endif()
