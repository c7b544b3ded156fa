# dist: data-parallel training over MPI (issue #10). mf_dist exists only when MPI is found;
# without it the CLI builds and runs single-process (nn/distributed.h's LocalCommunicator).
# mf_dist's users get MF_HAVE_MPI defined (cli/cmd_train_*.cpp #ifdef on it).
find_package(MPI COMPONENTS C)
if(NOT MPI_C_FOUND)
  message(STATUS "moreflow: MPI not found; mpirun data-parallel training disabled (single process only)")
  return()
endif()

add_library(mf_dist STATIC mpi_communicator.cpp)
target_include_directories(mf_dist PUBLIC ${PROJECT_SOURCE_DIR})
target_link_libraries(mf_dist PUBLIC mf_nn MPI::MPI_C)
target_compile_definitions(mf_dist INTERFACE MF_HAVE_MPI=1 MF_MPIEXEC="${MPIEXEC_EXECUTABLE}")

# End-to-end checks with `mpirun -np 2` on the built moreflow binary (tests/dist/run_mpi_checks.sh).
if(MF_BUILD_TESTS AND MF_BUILD_CLI)
  enable_testing()
  set(MF_DIST_CHECKS ${PROJECT_SOURCE_DIR}/tests/dist/run_mpi_checks.sh)
  foreach(check vq-bit-identity flow-bit-identity resume-2-to-1 dead-rank-hang dead-rank-exit)
    add_test(NAME "dist: mpirun ${check}"
             COMMAND sh ${MF_DIST_CHECKS} ${check} $<TARGET_FILE:moreflow> ${MPIEXEC_EXECUTABLE}
                     ${CMAKE_CURRENT_BINARY_DIR}/mpi-check-${check})
    set_tests_properties("dist: mpirun ${check}" PROPERTIES ENVIRONMENT "OMP_WAIT_POLICY=PASSIVE" TIMEOUT 240
                         SKIP_RETURN_CODE 77)
  endforeach()
endif()
