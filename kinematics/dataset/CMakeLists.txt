# kinematics/dataset: dataset files, splits, resampling and `prepare` (which runs IK).
file(GLOB MF_KIN_DATASET_SOURCES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/*.cpp)
mf_kinematics_library(mf_kin_dataset SOURCES ${MF_KIN_DATASET_SOURCES}
                      PUBLIC mf_kin_ik mf_kin_character)
