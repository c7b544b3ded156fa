# infer: the embeddable inference library (C API moreflow.h) over an exported .mfm model.
# mf_infer (static, in-tree users: cli, bench, tests) and mf_infer_shared, both named
# moreflow_infer. They link mf_core for its GEMM micro-kernels, ISA dispatch and OpenMP pool
# (core is tensor/autograd/kernels: no MuJoCo, no Eigen); nothing of nn, vq, flow, kinematics.
# The shared library exports only the mf_* C functions (core's symbols stay hidden:
# --exclude-libs); the installed static archive bundles mf_core's objects (cmake/bundle_static.cmake).
include(GNUInstallDirs)
find_path(MF_INFER_XXHASH_INCLUDE_DIR xxhash.h REQUIRED)
find_library(MF_INFER_XXHASH_LIBRARY NAMES xxhash REQUIRED)

set(MF_INFER_SOURCES model_file.cpp engine.cpp api.cpp)

add_library(mf_infer STATIC ${MF_INFER_SOURCES})
add_library(mf_infer_shared SHARED ${MF_INFER_SOURCES})
foreach(t mf_infer mf_infer_shared)
  target_include_directories(${t} PUBLIC ${PROJECT_SOURCE_DIR} ${MF_INFER_XXHASH_INCLUDE_DIR})
  target_compile_definitions(${t} PRIVATE MF_VERSION="${PROJECT_VERSION}")
  target_link_libraries(${t} PRIVATE nlohmann_json::nlohmann_json)
  set_target_properties(${t} PROPERTIES OUTPUT_NAME moreflow_infer)
endforeach()
target_link_libraries(mf_infer PUBLIC mf_core ${MF_INFER_XXHASH_LIBRARY})
target_link_libraries(mf_infer_shared PRIVATE mf_core ${MF_INFER_XXHASH_LIBRARY})
set_target_properties(mf_infer_shared PROPERTIES
  CXX_VISIBILITY_PRESET hidden VISIBILITY_INLINES_HIDDEN ON
  VERSION ${PROJECT_VERSION} SOVERSION ${PROJECT_VERSION_MAJOR})
target_link_options(mf_infer_shared PRIVATE -Wl,--exclude-libs,ALL -Wl,--gc-sections -Wl,--as-needed)
add_library(moreflow::infer ALIAS mf_infer)

# The self-contained static archive that is installed: mf_infer + mf_core objects.
set(MF_INFER_BUNDLE ${CMAKE_CURRENT_BINARY_DIR}/bundle/libmoreflow_infer.a)
add_custom_command(OUTPUT ${MF_INFER_BUNDLE}
  COMMAND ${CMAKE_COMMAND} -E make_directory ${CMAKE_CURRENT_BINARY_DIR}/bundle
  COMMAND ${CMAKE_COMMAND} -DAR=${CMAKE_AR} -DOUT=${MF_INFER_BUNDLE}
          "-DLIBS=$<TARGET_FILE:mf_infer>\;$<TARGET_FILE:mf_core>" -P ${CMAKE_CURRENT_SOURCE_DIR}/cmake/bundle_static.cmake
  DEPENDS mf_infer mf_core ${CMAKE_CURRENT_SOURCE_DIR}/cmake/bundle_static.cmake
  COMMENT "Bundling libmoreflow_infer.a (mf_infer + mf_core)")
add_custom_target(mf_infer_bundle ALL DEPENDS ${MF_INFER_BUNDLE})

# Install (component "infer"): header, shared + static library, CMake package, pkg-config file.
configure_file(cmake/moreflowConfig.cmake.in ${CMAKE_CURRENT_BINARY_DIR}/moreflowConfig.cmake @ONLY)
include(CMakePackageConfigHelpers)
write_basic_package_version_file(${CMAKE_CURRENT_BINARY_DIR}/moreflowConfigVersion.cmake
  VERSION ${PROJECT_VERSION} COMPATIBILITY SameMajorVersion)
configure_file(cmake/moreflow.pc.in ${CMAKE_CURRENT_BINARY_DIR}/moreflow.pc @ONLY)
install(FILES moreflow.h DESTINATION ${CMAKE_INSTALL_INCLUDEDIR} COMPONENT infer)
install(TARGETS mf_infer_shared LIBRARY DESTINATION ${CMAKE_INSTALL_LIBDIR} COMPONENT infer)
install(FILES ${MF_INFER_BUNDLE} DESTINATION ${CMAKE_INSTALL_LIBDIR} COMPONENT infer)
install(FILES ${CMAKE_CURRENT_BINARY_DIR}/moreflowConfig.cmake ${CMAKE_CURRENT_BINARY_DIR}/moreflowConfigVersion.cmake
  DESTINATION ${CMAKE_INSTALL_LIBDIR}/cmake/moreflow COMPONENT infer)
install(FILES ${CMAKE_CURRENT_BINARY_DIR}/moreflow.pc DESTINATION ${CMAKE_INSTALL_LIBDIR}/pkgconfig COMPONENT infer)

# ctest: install into a temporary prefix, build examples/embed.c against it (pkg-config, shared
# and static; find_package), run it and compare its output with `moreflow infer` (identical
# bytes). Not registered in sanitizer builds (the installed library would carry ASan).
if(MF_BUILD_TESTS)
  enable_testing()  # before the top level's (infer/ is added first), as dist/ does
endif()
if(MF_BUILD_TESTS AND MF_BUILD_CLI AND NOT MF_SANITIZE AND NOT MF_SANITIZE_THREAD)
  add_test(NAME "infer: install and run examples/embed.c against the package"
    COMMAND ${CMAKE_COMMAND} -DBUILD_DIR=${CMAKE_BINARY_DIR} -DSOURCE_DIR=${PROJECT_SOURCE_DIR}
            -DMOREFLOW=$<TARGET_FILE:moreflow> -DWORK=${CMAKE_CURRENT_BINARY_DIR}/install-check
            -DCC=${CMAKE_C_COMPILER} -P ${CMAKE_CURRENT_SOURCE_DIR}/cmake/install_check.cmake)
  set_tests_properties("infer: install and run examples/embed.c against the package" PROPERTIES
    ENVIRONMENT "OMP_WAIT_POLICY=PASSIVE" TIMEOUT 300)
endif()
if(MF_BUILD_TESTS AND MF_BUILD_CLI)
  add_test(NAME "infer: export-model --verify matches the flow retarget path"
    COMMAND $<TARGET_FILE:moreflow> export-model --random tiny --source human --target small-humanoid
            --out ${CMAKE_CURRENT_BINARY_DIR}/verify-tiny.mfm --verify 6)
  set_tests_properties("infer: export-model --verify matches the flow retarget path" PROPERTIES
    ENVIRONMENT "OMP_WAIT_POLICY=PASSIVE" TIMEOUT 300)
endif()
