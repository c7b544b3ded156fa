# coupling: pairing source and target batches by condition features (paper §3.3, App. A.3,
# Alg. 1): the exact assignment solver, cost matrices, nearest neighbours and couple().
add_library(mf_coupling STATIC lsap.cpp cost.cpp couple.cpp kernels_dispatch.cpp)
target_link_libraries(mf_coupling PUBLIC mf_core)
# SIMD bodies, compiled once per ISA level (scalar / AVX2 / AVX-512).
mf_add_multi_isa_sources(mf_coupling ${CMAKE_CURRENT_SOURCE_DIR}/isa_kernels.cpp)
