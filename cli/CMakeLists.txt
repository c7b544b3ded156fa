# The `moreflow` program. Every cli/cmd_*.cpp registers one subcommand (command_registry.h);
# they are compiled straight into the executable so their static registrations are kept.
find_package(CLI11 REQUIRED)
file(GLOB MF_CLI_COMMANDS CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/cmd_*.cpp)
add_executable(moreflow main.cpp ${MF_CLI_COMMANDS})
target_link_libraries(moreflow PRIVATE mf_core CLI11::CLI11)
# Every subcommand includes CLI11 (header-only: about 6 s of g++ per file), most also
# nlohmann-json and Eigen through the kinematics headers: parse them once.
mf_precompile_headers(moreflow JSON EIGEN)
if(MF_PRECOMPILED_HEADERS)
  target_precompile_headers(moreflow PRIVATE <CLI/CLI.hpp>)
endif()
foreach(lib mf_nn mf_vq mf_flow mf_coupling mf_kinematics mf_eval mf_viz mf_infer mf_dist)
  if(TARGET ${lib})
    target_link_libraries(moreflow PRIVATE ${lib})
  endif()
endforeach()
