# kinematics/character: the Character interface and its two kinds (BVH skeleton, MJCF robot via
# MuJoCo), specs, rotations, the qpos CSV rows, motion features, condition features, jerk.
file(GLOB MF_KIN_CHARACTER_SOURCES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/*.cpp)
mf_kinematics_library(mf_kin_character SOURCES ${MF_KIN_CHARACTER_SOURCES}
                      PUBLIC mf_kin_formats PRIVATE mujoco::mujoco)
