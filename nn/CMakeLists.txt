# nn: the Module/parameter registry, layers, AdamW, LR schedules, checkpoints and the
# training-run utilities every trainer uses. Sources: nn/*.cpp (compiled once) and
# nn/kernels/isa_*.cpp (compiled once per ISA level, see cmake/MultiIsa.cmake).
file(GLOB MF_NN_SOURCES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/*.cpp)
file(GLOB MF_NN_ISA_KERNELS CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/kernels/isa_*.cpp)

add_library(mf_nn STATIC ${MF_NN_SOURCES})
target_include_directories(mf_nn PUBLIC ${PROJECT_SOURCE_DIR})
target_link_libraries(mf_nn PUBLIC mf_core nlohmann_json::nlohmann_json)
mf_precompile_headers(mf_nn JSON)
if(MF_NN_ISA_KERNELS)
  mf_add_multi_isa_sources(mf_nn ${MF_NN_ISA_KERNELS})
endif()
