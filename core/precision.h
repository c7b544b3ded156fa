// The engine's layer precision: which arithmetic the GEMMs of the linear and conv1d layers use
// (core/kernels/gemm.h, layer_gemm). Fp32 is the default and is exactly the engine as it was;
// Bf16 rounds the operands of those GEMMs (forward and both backward products) to bfloat16 and
// accumulates in fp32. Weights, gradients, optimizer state, reductions, attention matmuls, the
// VQ nearest-code distances and every other op stay fp32 either way.
//
// A per-thread setting, read by the layer op on the thread that calls it (forward) or that runs
// backward(): the GEMM then splits its work over the OpenMP pool itself, so the pool's threads
// never read it and the result does not depend on the thread count. (No layer op runs inside an
// OpenMP region today; one that did would see its worker thread's own setting, fp32.) Per thread
// so that ranks run as threads of one process (nn/distributed.h ThreadCommunicator) each keep
// their own scope. Set it through PrecisionScope around a training or inference run.
#pragma once
#include <string>

#include "core/kernels/gemm.h"

namespace mf {

// The precision layer_gemm uses now on this thread.
Precision layer_precision();
// Sets it for this thread. Bf16 on a machine without bf16_gemm_available() is stored as asked, and layer_gemm
// then runs fp32 (see effective_precision).
void set_layer_precision(Precision p);
// What a request gives on this machine: Bf16 only where bf16_gemm_available(), else Fp32.
Precision effective_precision(Precision requested);
// Parses a config / CLI value ("fp32", "bf16"); `where` names the file or option in the error.
Precision parse_precision_setting(const std::string& value, const std::string& where);

// Sets the layer precision for its lifetime, then restores the previous one.
class PrecisionScope {
 public:
  explicit PrecisionScope(Precision p) : previous_(layer_precision()) { set_layer_precision(p); }
  ~PrecisionScope() { set_layer_precision(previous_); }
  PrecisionScope(const PrecisionScope&) = delete;
  PrecisionScope& operator=(const PrecisionScope&) = delete;

 private:
  Precision previous_;
};

}  // namespace mf
