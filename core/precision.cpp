// The per-thread layer precision (core/precision.h).
#include "core/precision.h"

#include <stdexcept>

namespace mf {
namespace {
thread_local Precision t_layer_precision = Precision::Fp32;
}  // namespace

Precision layer_precision() { return t_layer_precision; }

void set_layer_precision(Precision p) { t_layer_precision = p; }

Precision effective_precision(Precision requested) {
  return requested == Precision::Bf16 && bf16_gemm_available() ? Precision::Bf16 : Precision::Fp32;
}

Precision parse_precision_setting(const std::string& value, const std::string& where) {
  try {
    return parse_precision(value.c_str());
  } catch (const std::invalid_argument& e) {
    throw std::invalid_argument(where + ": " + e.what());
  }
}

}  // namespace mf
