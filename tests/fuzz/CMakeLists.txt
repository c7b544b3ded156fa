# libFuzzer targets (MF_FUZZ=ON, clang): one per reader of hostile input, fuzz_<reader>, linked
# with -fsanitize=fuzzer (the readers' libraries are compiled with -fsanitize=fuzzer-no-link by
# the root CMakeLists.txt so their coverage guides the fuzzer). In the ASan/UBSan build (MF_SANITIZE) each
# target is also a ctest test, "fuzz: <reader>", that runs it for MF_FUZZ_SECONDS on a copy of
# its seeds with its dictionary (run_fuzzer.sh). docs/reliability.md lists the targets, their
# seeds and limits, and how to run one by hand.
set(MF_FUZZ_SECONDS 5 CACHE STRING "seconds each fuzz target runs as a ctest test")

# The seeds made by the engine's writers (make_seeds.cpp), written by a ctest fixture.
add_executable(mf_fuzz_seeds make_seeds.cpp)
target_link_libraries(mf_fuzz_seeds PRIVATE mf_kinematics mf_nn mf_infer)
target_include_directories(mf_fuzz_seeds PRIVATE ${PROJECT_SOURCE_DIR})
target_compile_definitions(mf_fuzz_seeds PRIVATE MF_SOURCE_DIR="${PROJECT_SOURCE_DIR}")
set(generated ${CMAKE_CURRENT_BINARY_DIR}/seeds)

set(dicts ${CMAKE_CURRENT_SOURCE_DIR}/dicts)
set(src ${PROJECT_SOURCE_DIR})
# mf_add_fuzzer(<reader> LIBS <libs>... DICT <file> SEEDS <files or folders>...)
function(mf_add_fuzzer reader)
  cmake_parse_arguments(PARSE_ARGV 1 arg "" "DICT" "LIBS;SEEDS")
  add_executable(fuzz_${reader} fuzz_${reader}.cpp)
  target_link_libraries(fuzz_${reader} PRIVATE ${arg_LIBS})
  target_include_directories(fuzz_${reader} PRIVATE ${PROJECT_SOURCE_DIR})
  target_compile_definitions(fuzz_${reader} PRIVATE MF_SOURCE_DIR="${PROJECT_SOURCE_DIR}")
  target_compile_options(fuzz_${reader} PRIVATE ${MF_FUZZ_COVERAGE_FLAGS})
  target_link_options(fuzz_${reader} PRIVATE -fsanitize=fuzzer)
  if(MF_SANITIZE)
    add_test(NAME "fuzz: ${reader}"
      COMMAND ${CMAKE_CURRENT_SOURCE_DIR}/run_fuzzer.sh $<TARGET_FILE:fuzz_${reader}> ${MF_FUZZ_SECONDS} ${arg_DICT} ${arg_SEEDS}
      WORKING_DIRECTORY ${CMAKE_CURRENT_BINARY_DIR})
    set_tests_properties("fuzz: ${reader}" PROPERTIES FIXTURES_REQUIRED mf_fuzz_seeds TIMEOUT 300
      ENVIRONMENT "OMP_WAIT_POLICY=PASSIVE")
  endif()
endfunction()

if(MF_SANITIZE)
  add_test(NAME "fuzz: write the generated seeds" COMMAND mf_fuzz_seeds ${generated})
  set_tests_properties("fuzz: write the generated seeds" PROPERTIES FIXTURES_SETUP mf_fuzz_seeds)
endif()

mf_add_fuzzer(bvh LIBS mf_kinematics DICT ${dicts}/bvh.dict
  SEEDS ${src}/assets/skeletons ${src}/tests/kinematics/data)
mf_add_fuzzer(mjcf LIBS mf_kinematics DICT ${dicts}/mjcf.dict SEEDS ${src}/assets/models)
mf_add_fuzzer(spec LIBS mf_kinematics DICT ${dicts}/spec_json.dict SEEDS ${src}/assets/characters)
mf_add_fuzzer(vq_config LIBS mf_vq DICT ${dicts}/vq_config.dict
  SEEDS ${src}/assets/configs/vq-cpu.json ${src}/assets/configs/vq-demo.json ${src}/assets/configs/vq-paper.json)
mf_add_fuzzer(flow_config LIBS mf_flow DICT ${dicts}/flow_config.dict
  SEEDS ${src}/assets/configs/flow-cpu.json ${src}/assets/configs/flow-cpu-continuous.json
        ${src}/assets/configs/flow-demo.json ${src}/assets/configs/flow-paper.json)
mf_add_fuzzer(dataset LIBS mf_kinematics DICT ${dicts}/dataset.dict SEEDS ${generated}/dataset)
mf_add_fuzzer(checkpoint LIBS mf_nn DICT ${dicts}/checkpoint.dict SEEDS ${generated}/checkpoint)
mf_add_fuzzer(model_file LIBS mf_infer DICT ${dicts}/model_file.dict SEEDS ${generated}/model_file)
mf_add_fuzzer(qpos_csv LIBS mf_kinematics DICT ${dicts}/qpos_csv.dict SEEDS ${generated}/qpos_csv)
mf_add_fuzzer(stream_line LIBS mf_flow DICT ${dicts}/stream_line.dict SEEDS ${generated}/stream_line)
