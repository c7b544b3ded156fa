# cmake -DAR=<ar> -DOUT=<archive> -DLIBS=<a;b;...> -P bundle_static.cmake
# Merges static archives into one (GNU ar MRI script), so the installed libmoreflow_infer.a is
# self-contained: mf_infer's objects plus the core kernels it calls.
set(script "CREATE ${OUT}.tmp\n")
foreach(lib IN LISTS LIBS)
  string(APPEND script "ADDLIB ${lib}\n")
endforeach()
string(APPEND script "SAVE\nEND\n")
file(WRITE ${OUT}.mri "${script}")
execute_process(COMMAND ${AR} -M INPUT_FILE ${OUT}.mri RESULT_VARIABLE rc)
if(NOT rc EQUAL 0)
  message(FATAL_ERROR "bundle_static: ${AR} -M failed (${rc})")
endif()
file(RENAME ${OUT}.tmp ${OUT})
