# kinematics/synth: procedurally generated motion for the embedded defaults (locomotion, gestures).
file(GLOB MF_KIN_SYNTH_SOURCES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/*.cpp)
mf_kinematics_library(mf_kin_synth SOURCES ${MF_KIN_SYNTH_SOURCES} PUBLIC mf_kin_character)
