# mf_add_multi_isa_sources(<target> <source>...)
#
# Compiles each kernel source three times — for the portable scalar path (x86-64 baseline),
# for AVX2+FMA and for AVX-512 — and links the three object sets into <target>. Each copy sees
#   MF_ISA_NS       the namespace its functions live in (isa_scalar / isa_avx2 / isa_avx512)
#   MF_ISA_LEVEL    0, 1 or 2
# and the matching -m flags, so core/kernels/simd.h maps its vector type onto the right
# intrinsics. The dispatcher (compiled once, without -m flags) picks one copy at run time.
# Kernel sources must not include headers with non-inlined templates/inline functions
# (the linker could merge an AVX-512 copy into the scalar path): <immintrin.h>, <cstddef>,
# <cstdint>, <cmath>, <cstring> and core/kernels/simd.h only.
function(mf_add_multi_isa_sources target)
  set(levels scalar avx2 avx512)
  set(flags_scalar "")
  set(flags_avx2 -mavx2 -mfma -mf16c)
  set(flags_avx512 -mavx512f -mavx512vl -mavx512bw -mavx512dq -mavx2 -mfma -mf16c)
  set(level_scalar 0)
  set(level_avx2 1)
  set(level_avx512 2)
  foreach(lvl IN LISTS levels)
    set(objlib ${target}_isa_${lvl})
    if(NOT TARGET ${objlib})
      add_library(${objlib} OBJECT)
      # UNITY_BUILD OFF: one translation unit per kernel file in every build (MF_UNITY_BUILD).
      set_target_properties(${objlib} PROPERTIES POSITION_INDEPENDENT_CODE ON UNITY_BUILD OFF)
      target_compile_definitions(${objlib} PRIVATE MF_ISA_NS=isa_${lvl} MF_ISA_LEVEL=${level_${lvl}})
      target_compile_options(${objlib} PRIVATE ${flags_${lvl}} -fno-semantic-interposition)
      target_include_directories(${objlib} PRIVATE ${PROJECT_SOURCE_DIR})
      if(OpenMP_CXX_FOUND)
        target_link_libraries(${objlib} PRIVATE OpenMP::OpenMP_CXX)
      endif()
      target_sources(${target} PRIVATE $<TARGET_OBJECTS:${objlib}>)
    endif()
    target_sources(${objlib} PRIVATE ${ARGN})
  endforeach()
endfunction()
