# examples/: embed.c, a C program on the installed moreflow package.
# Standalone (the CI's install check and users):
#   cmake -S examples -B build-example -DCMAKE_PREFIX_PATH=<install prefix> && cmake --build build-example
# In the moreflow tree (added by the top-level CMakeLists) it is built against the in-tree
# shared library only to keep it compiling; the installed-package build is the one tested.
cmake_minimum_required(VERSION 3.25)
if(CMAKE_SOURCE_DIR STREQUAL CMAKE_CURRENT_SOURCE_DIR)
  project(moreflow_embed_example LANGUAGES C)
  find_package(moreflow REQUIRED)
  add_executable(embed embed.c)
  target_link_libraries(embed PRIVATE moreflow::infer)
  if(TARGET moreflow::infer_static)
    add_executable(embed_static embed.c)
    target_link_libraries(embed_static PRIVATE moreflow::infer_static)
  endif()
elseif(TARGET mf_infer_shared)
  add_executable(moreflow-embed-example embed.c)
  target_include_directories(moreflow-embed-example PRIVATE ${PROJECT_SOURCE_DIR}/infer)
  target_link_libraries(moreflow-embed-example PRIVATE mf_infer_shared)
  set_target_properties(moreflow-embed-example PROPERTIES C_STANDARD 99 C_STANDARD_REQUIRED ON C_EXTENSIONS OFF)
  if(MF_SANITIZE)
    # The sanitized library carries clang's C++ UBSan checks (vptr, function type), whose runtime
    # only the C++ driver links.
    set_target_properties(moreflow-embed-example PROPERTIES LINKER_LANGUAGE CXX)
  endif()
endif()
