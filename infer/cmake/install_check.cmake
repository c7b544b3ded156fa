# The packaging check (ctest "infer: install and run examples/embed.c against the package"):
#   1. cmake --install the "infer" component into a fresh prefix;
#   2. export a random tiny model and a window with the built `moreflow`, plus a 50-frame clip;
#   3. build examples/embed.c against the prefix three ways: pkg-config (shared), pkg-config
#      (static archive), find_package(moreflow) (moreflow::infer and moreflow::infer_static);
#   4. run each on the window (null condition) and on the clip (streamed, root-vel, guidance 2)
#      and require byte-identical output CSVs to `moreflow infer` on the same input.
# cmake -DBUILD_DIR= -DSOURCE_DIR= -DMOREFLOW= -DWORK= -DCC= -P install_check.cmake
if(DEFINED ENV{MF_SANITIZED} AND "$ENV{MF_SANITIZED}" STREQUAL "1")
  message(STATUS "install check skipped under MF_SANITIZED=1")
  return()
endif()
file(REMOVE_RECURSE ${WORK})
file(MAKE_DIRECTORY ${WORK})
set(PREFIX ${WORK}/prefix)

function(run)
  execute_process(COMMAND ${ARGN} RESULT_VARIABLE rc OUTPUT_VARIABLE out ERROR_VARIABLE err)
  if(NOT rc EQUAL 0)
    string(REPLACE ";" " " cmd "${ARGN}")
    message(FATAL_ERROR "failed (${rc}): ${cmd}\n${out}\n${err}")
  endif()
endfunction()

run(${CMAKE_COMMAND} --install ${BUILD_DIR} --prefix ${PREFIX} --component infer)
foreach(f include/moreflow.h lib/libmoreflow_infer.a lib/libmoreflow_infer.so lib/pkgconfig/moreflow.pc
          lib/cmake/moreflow/moreflowConfig.cmake)
  if(NOT EXISTS ${PREFIX}/${f})
    message(FATAL_ERROR "install check: ${PREFIX}/${f} was not installed")
  endif()
endforeach()

# model, window (32 frames) and clip (50 frames: the window, then its first 18 frames again)
run(${MOREFLOW} export-model --random tiny --source human --target small-humanoid --out ${WORK}/model.mfm
    --write-window ${WORK}/window.csv)
file(STRINGS ${WORK}/window.csv lines)
list(SUBLIST lines 1 18 extra)
list(APPEND lines ${extra})
list(JOIN lines "\n" text)
file(WRITE ${WORK}/clip.csv "${text}\n")
set(PHI 0.8 0.1 0 0 0 0.2)
string(REPLACE ";" "," PHI_CSV "${PHI}")
run(${MOREFLOW} infer --model ${WORK}/model.mfm --input ${WORK}/window.csv --out ${WORK}/cli_window.csv)
run(${MOREFLOW} infer --model ${WORK}/model.mfm --input ${WORK}/clip.csv --out ${WORK}/cli_clip.csv
    --condition root-vel --guidance 2 --phi ${PHI_CSV})

# pkg-config builds
set(ENV{PKG_CONFIG_PATH} ${PREFIX}/lib/pkgconfig)
execute_process(COMMAND pkg-config --cflags moreflow OUTPUT_VARIABLE cflags OUTPUT_STRIP_TRAILING_WHITESPACE RESULT_VARIABLE rc)
if(NOT rc EQUAL 0)
  message(FATAL_ERROR "pkg-config does not find moreflow.pc in ${PREFIX}/lib/pkgconfig")
endif()
execute_process(COMMAND pkg-config --libs moreflow OUTPUT_VARIABLE libs OUTPUT_STRIP_TRAILING_WHITESPACE)
execute_process(COMMAND pkg-config --static --libs-only-l moreflow OUTPUT_VARIABLE static_libs OUTPUT_STRIP_TRAILING_WHITESPACE)
separate_arguments(cflags)
separate_arguments(libs)
separate_arguments(static_libs)
list(REMOVE_ITEM static_libs -lmoreflow_infer)
run(${CC} -std=c99 -Wall -Wextra -Werror ${cflags} ${SOURCE_DIR}/examples/embed.c ${libs} -Wl,-rpath,${PREFIX}/lib
    -o ${WORK}/embed_pkgconfig)
run(${CC} -std=c99 ${cflags} ${SOURCE_DIR}/examples/embed.c ${PREFIX}/lib/libmoreflow_infer.a ${static_libs}
    -o ${WORK}/embed_pkgconfig_static)

# find_package build
run(${CMAKE_COMMAND} -S ${SOURCE_DIR}/examples -B ${WORK}/example-build -DCMAKE_PREFIX_PATH=${PREFIX}
    -DCMAKE_BUILD_TYPE=Release -DCMAKE_C_COMPILER=${CC})
run(${CMAKE_COMMAND} --build ${WORK}/example-build)

foreach(exe ${WORK}/embed_pkgconfig ${WORK}/embed_pkgconfig_static ${WORK}/example-build/embed ${WORK}/example-build/embed_static)
  get_filename_component(tag ${exe} NAME)
  run(${exe} ${WORK}/model.mfm ${WORK}/window.csv ${WORK}/${tag}_window.csv)
  run(${exe} ${WORK}/model.mfm ${WORK}/clip.csv ${WORK}/${tag}_clip.csv root-vel 2 ${PHI})
  foreach(case window clip)
    execute_process(COMMAND ${CMAKE_COMMAND} -E compare_files ${WORK}/cli_${case}.csv ${WORK}/${tag}_${case}.csv
                    RESULT_VARIABLE differ)
    if(differ)
      message(FATAL_ERROR "install check: ${tag} on the ${case} differs from `moreflow infer` (${WORK}/cli_${case}.csv)")
    endif()
  endforeach()
  message(STATUS "${tag}: window and clip outputs identical to moreflow infer")
endforeach()
