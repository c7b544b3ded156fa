# flow: the discrete flow-matching transformer (codebook flow, MoReFlow stage 2): multi-head
# attention and the post-norm encoder layer, the flow model, the mixture path and its loss,
# the guided Euler sampler, the trainer and the retargeting pipeline; the continuous-latent
# variant (continuous_model, continuous_trainer, continuous_sampler) on the shared backbone.
# Sources: flow/*.cpp.
file(GLOB MF_FLOW_SOURCES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/*.cpp)
add_library(mf_flow STATIC ${MF_FLOW_SOURCES})
target_include_directories(mf_flow PUBLIC ${PROJECT_SOURCE_DIR})
target_link_libraries(mf_flow PUBLIC mf_vq mf_coupling mf_kinematics mf_nn OpenMP::OpenMP_CXX)
mf_precompile_headers(mf_flow JSON EIGEN)
