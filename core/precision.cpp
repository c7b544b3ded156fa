// The process-wide layer precision (core/precision.h).
#include "core/precision.h"

#include <atomic>
#include <stdexcept>

namespace mf {
namespace {
std::atomic<int> g_layer_precision{static_cast<int>(Precision::Fp32)};
}  // namespace

Precision layer_precision() { return static_cast<Precision>(g_layer_precision.load(std::memory_order_relaxed)); }

void set_layer_precision(Precision p) { g_layer_precision.store(static_cast<int>(p), std::memory_order_relaxed); }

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
