# mf_precompile_headers(<target> [JSON] [EIGEN] [DOCTEST])
#
# Precompiles the heavy third-party headers a target's sources include (each costs 1.5-2 s of
# g++ per translation unit: nlohmann-json 1.9 s, Eigen/Dense 1.6 s, plus the standard library
# headers most files use), so a build parses them once per target instead of once per file.
# Only headers the target can already see: JSON and EIGEN where it links nlohmann_json / Eigen,
# DOCTEST for the test suites. MF_PRECOMPILED_HEADERS=OFF turns it off (e.g. to check that every
# file includes what it uses).
option(MF_PRECOMPILED_HEADERS "Precompile the heavy third-party headers" ON)
function(mf_precompile_headers target)
  if(NOT MF_PRECOMPILED_HEADERS)
    return()
  endif()
  cmake_parse_arguments(PARSE_ARGV 1 arg "JSON;EIGEN;DOCTEST" "" "")
  set(headers <algorithm> <cmath> <cstdint> <filesystem> <functional> <map> <memory> <sstream> <string> <vector>)
  if(arg_DOCTEST)
    list(PREPEND headers <doctest/doctest.h>)
  endif()
  if(arg_JSON)
    list(APPEND headers <nlohmann/json.hpp>)
  endif()
  if(arg_EIGEN)
    list(APPEND headers <Eigen/Dense> <Eigen/Geometry>)
  endif()
  target_precompile_headers(${target} PRIVATE ${headers})
endfunction()
