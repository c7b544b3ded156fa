// The training suites' --precision option (vq-train, flow-train): a comma list of layer
// precisions (core/precision.h) to time, "fp32" by default. bf16 is left out with a message on
// stderr where bf16_gemm_available() is false.
#pragma once
#include <cstdio>
#include <string>
#include <vector>

#include "bench/suite_registry.h"
#include "core/precision.h"

namespace mf::bench {

inline std::vector<Precision> precisions_option(const Args& a, const char* suite) {
  std::vector<Precision> out;
  const std::string list = a.get("--precision", "fp32");
  size_t pos = 0;
  while (pos <= list.size()) {
    size_t end = list.find(',', pos);
    if (end == std::string::npos) end = list.size();
    const Precision p = parse_precision_setting(list.substr(pos, end - pos), std::string(suite) + " --precision");
    if (p == Precision::Bf16 && !bf16_gemm_available())
      std::fprintf(stderr, "%s: bf16 skipped: no AVX512_BF16 (or kernel set below avx512)\n", suite);
    else
      out.push_back(p);
    pos = end + 1;
  }
  return out;
}

}  // namespace mf::bench
