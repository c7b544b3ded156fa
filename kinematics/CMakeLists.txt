# kinematics: characters (BVH skeletons, MJCF robots via MuJoCo), motion representation,
# condition features, IK, synthesis and datasets, as five libraries with one-way dependencies:
#
#   formats/    mf_kin_formats    BVH, .npz, MJCF rewrite, the embedded assets    -> core
#   character/  mf_kin_character  Character, spec, rotation, MJCF model/character,
#                                 qpos CSV, motion features, conditions, jerk      -> formats
#   ik/         mf_kin_ik         the IK solver and its tasks                      -> character
#   synth/      mf_kin_synth      procedural motion (locomotion, gestures)         -> character
#   dataset/    mf_kin_dataset    dataset files, splits, prepare, resampling       -> ik, character
#
# mf_kinematics links all five (what the folders above kinematics/ use). Eigen for 3-D math
# (column-major; say so at every boundary with the row-major engine and MuJoCo).

# Debian's mujocoTargets.cmake (libmujoco-dev 2.2.2) lists /usr/include/libqhull_r/ among the
# include folders although nothing installs it unless libqhull-dev is present, and CMake refuses
# a target with a missing include folder. Keep only the folders that exist.
if(TARGET mujoco::mujoco)
  get_target_property(mf_mujoco_inc mujoco::mujoco INTERFACE_INCLUDE_DIRECTORIES)
  if(mf_mujoco_inc)
    set(mf_mujoco_inc_ok "")
    foreach(d ${mf_mujoco_inc})
      if(EXISTS "${d}")
        list(APPEND mf_mujoco_inc_ok "${d}")
      endif()
    endforeach()
    set_target_properties(mujoco::mujoco PROPERTIES INTERFACE_INCLUDE_DIRECTORIES "${mf_mujoco_inc_ok}")
  endif()
endif()

# The five libraries share one precompiled header (same flags; REUSE_FROM needs that), built by
# the lowest one.
function(mf_kinematics_library name)
  cmake_parse_arguments(PARSE_ARGV 1 arg "" "" "SOURCES;PUBLIC;PRIVATE")
  add_library(${name} STATIC ${arg_SOURCES})
  target_include_directories(${name} PUBLIC ${PROJECT_SOURCE_DIR})
  target_link_libraries(${name} PUBLIC mf_core Eigen3::Eigen nlohmann_json::nlohmann_json ${arg_PUBLIC}
                        PRIVATE ${arg_PRIVATE})
  target_compile_definitions(${name} PUBLIC MF_EMBEDDED_ASSETS_DIR="${PROJECT_SOURCE_DIR}/assets")
  if(name STREQUAL "mf_kin_formats")
    mf_precompile_headers(${name} JSON EIGEN)
  elseif(MF_PRECOMPILED_HEADERS)
    target_precompile_headers(${name} REUSE_FROM mf_kin_formats)
  endif()
endfunction()

add_subdirectory(formats)
add_subdirectory(character)
add_subdirectory(ik)
add_subdirectory(synth)
add_subdirectory(dataset)

add_library(mf_kinematics INTERFACE)
target_link_libraries(mf_kinematics INTERFACE mf_kin_dataset mf_kin_synth mf_kin_ik mf_kin_character mf_kin_formats)
