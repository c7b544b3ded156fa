# mf_eval: retargeting metrics (FID, DIV, ALI, NAT on a morphology-agnostic descriptor), the
# Table 1 writer, and the IK and nearest-neighbour retrieval baselines (docs/eval.md).
add_library(mf_eval STATIC
  descriptor.cpp
  fid.cpp
  diversity.cpp
  alignment.cpp
  naturalness.cpp
  field_metrics.cpp
  table.cpp
  baseline_ik.cpp
  baseline_nn.cpp
  baseline_reference.cpp
  coverage.cpp
  evaluate.cpp)
target_include_directories(mf_eval PUBLIC ${PROJECT_SOURCE_DIR})
target_link_libraries(mf_eval PUBLIC mf_flow mf_vq mf_kinematics mf_coupling Eigen3::Eigen)
mf_precompile_headers(mf_eval JSON EIGEN)
