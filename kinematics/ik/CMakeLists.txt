# kinematics/ik: differential IK onto MJCF robots (tasks, QP solver, reference pose).
file(GLOB MF_KIN_IK_SOURCES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/*.cpp)
mf_kinematics_library(mf_kin_ik SOURCES ${MF_KIN_IK_SOURCES} PUBLIC mf_kin_character PRIVATE mujoco::mujoco)
