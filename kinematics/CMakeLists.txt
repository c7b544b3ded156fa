# kinematics: characters (BVH skeletons, MJCF robots via MuJoCo), motion representation,
# condition features, IK. Eigen for 3-D math (column-major; say so at every boundary with the
# row-major engine and MuJoCo).
file(GLOB MF_KIN_SOURCES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/*.cpp)
add_library(mf_kinematics STATIC ${MF_KIN_SOURCES})
target_include_directories(mf_kinematics PUBLIC ${PROJECT_SOURCE_DIR})
target_link_libraries(mf_kinematics PUBLIC mf_core Eigen3::Eigen nlohmann_json::nlohmann_json
                      PRIVATE mujoco::mujoco pugixml::pugixml)
target_compile_definitions(mf_kinematics PUBLIC MF_EMBEDDED_ASSETS_DIR="${PROJECT_SOURCE_DIR}/assets")
