# python/: the `moreflow` Python module (pybind11; README "Python"). Built when pybind11 and the
# interpreter's development files are found; the interpreter is /usr/bin/python3 unless
# -DPython3_EXECUTABLE=... names another (the one that will import it: its ABI and site-packages).
# The module lands in <build>/python (PYTHONPATH=<build>/python imports it from the build tree);
# `cmake --install` copies it into the interpreter's site-packages (MF_PYTHON_INSTALL_DIR).
# Four translation units on purpose: pybind11's headers cost seconds per file.
if(NOT DEFINED Python3_EXECUTABLE AND EXISTS /usr/bin/python3)
  set(Python3_EXECUTABLE /usr/bin/python3)
endif()
find_package(Python3 COMPONENTS Interpreter Development.Module QUIET)
# pybind11's own Python search is REQUIRED (fatal even under QUIET): look for it only when the
# development files are there (pybind11-dev does not pull in python3-dev).
if(Python3_FOUND)
  set(PYBIND11_FINDPYTHON ON)
  find_package(pybind11 2.6 CONFIG QUIET)
endif()
set(mf_python_libs mf_flow mf_vq mf_kinematics mf_infer mf_core)
set(mf_python_libs_present TRUE)
foreach(lib ${mf_python_libs})
  if(NOT TARGET ${lib})
    set(mf_python_libs_present FALSE)  # MF_MODULES trimmed one away
  endif()
endforeach()

if(Python3_FOUND AND pybind11_FOUND AND mf_python_libs_present)
  pybind11_add_module(moreflow_python MODULE NO_EXTRAS
                      module.cpp bind_kinematics.cpp bind_models.cpp bind_training.cpp)
  set_target_properties(moreflow_python PROPERTIES OUTPUT_NAME moreflow
                        LIBRARY_OUTPUT_DIRECTORY ${CMAKE_BINARY_DIR}/python)
  target_include_directories(moreflow_python PRIVATE ${PROJECT_SOURCE_DIR})
  target_link_libraries(moreflow_python PRIVATE ${mf_python_libs})
  set(MF_PYTHON_INSTALL_DIR ${Python3_SITEARCH} CACHE PATH "where cmake --install puts the Python module")
  install(TARGETS moreflow_python LIBRARY DESTINATION ${MF_PYTHON_INSTALL_DIR} COMPONENT python)
  message(STATUS "moreflow Python module: ${Python3_EXECUTABLE} (pybind11 ${pybind11_VERSION}), installs to ${MF_PYTHON_INSTALL_DIR}")
else()
  message(STATUS "moreflow Python module: skipped (pybind11, the Python development files or one of "
                 "${mf_python_libs} not found; Debian: pybind11-dev python3-pybind11 python3-dev)")
endif()

# The unittest suite (tests/python): it skips with a message when the module or NumPy is
# missing, which ctest reports as skipped. enable_testing() here: this folder is added before
# the top level's call (as infer/ and dist/ do).
if(MF_BUILD_TESTS AND MF_BUILD_CLI AND Python3_Interpreter_FOUND)
  enable_testing()
  add_test(NAME "python: the moreflow module (unittest)"
           COMMAND ${Python3_EXECUTABLE} -m unittest -v test_moreflow
           WORKING_DIRECTORY ${PROJECT_SOURCE_DIR}/tests/python)
  set_tests_properties("python: the moreflow module (unittest)" PROPERTIES
    ENVIRONMENT "PYTHONPATH=${CMAKE_BINARY_DIR}/python;MOREFLOW_CLI=$<TARGET_FILE:moreflow>;MOREFLOW_TEST_WORK=${CMAKE_CURRENT_BINARY_DIR}/test-work;OMP_WAIT_POLICY=PASSIVE;MOREFLOW_REQUIRE_MODULE=$<BOOL:$<TARGET_EXISTS:moreflow_python>>"
    SKIP_REGULAR_EXPRESSION "moreflow Python module not available"
    TIMEOUT 600)
endif()
