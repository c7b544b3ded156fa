# vq: the per-character motion tokenizer (T2M-GPT-style VQ-VAE with an EMA-reset quantizer),
# its configs, its loader (load_tokenizer.h) and its trainer. Sources: vq/*.cpp.
file(GLOB MF_VQ_SOURCES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/*.cpp)
add_library(mf_vq STATIC ${MF_VQ_SOURCES})
target_include_directories(mf_vq PUBLIC ${PROJECT_SOURCE_DIR})
target_link_libraries(mf_vq PUBLIC mf_nn mf_kinematics OpenMP::OpenMP_CXX)
mf_precompile_headers(mf_vq JSON EIGEN)
