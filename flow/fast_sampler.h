// The hook through which a FlowRun samples tokens without the autograd graph.
//
// retarget_tokens (flow/retarget.h) runs the guided Euler sampler of flow/sampler.h over the
// FlowModel's graph ops: every step builds [2N, L] tensors, records nothing (NoGradGuard) but
// still allocates and dispatches per op. When a FastTokenSampler is attached to the run
// (FlowRun::fast, set by infer/fast_sampler.h from the run's own weights) and the request is
// one it computes — most-likely jumps (sample = false), whole-window condition input — each
// window's codes come from it instead: the same equations on raw pointers and one preallocated
// arena (infer/engine.h). Encoding and decoding stay on the tokenizers' batched graph path, so a
// window's output differs from the graph path's only where its codes do (the posteriors agree
// to float rounding; a near-tie in the confidence order or the argmax can flip a token).
// flow/ defines only the interface: the implementation lives above it, in infer/.
#pragma once
#include <cstdint>

namespace mf::flow {

struct TokenSampleRequest {
  int64_t condition = 0;        // index in the run's set (0 = null)
  const float* phi = nullptr;   // [phi_dim] raw condition input of the window (null for c = 0)
  int64_t phi_dim = 0;
  double guidance = 1.0;
  int steps = 16;
  bool reverse = false;
  const int32_t* held = nullptr;  // [L] output tokens held (>= 0) or free (-1), or null
  int first_step = 0;             // sampling starts at q = first_step / steps
};

class FastTokenSampler {
 public:
  virtual ~FastTokenSampler() = default;
  // codes_in [L] of the direction's input character -> codes_out [L] of the output character.
  virtual void sample(const TokenSampleRequest& request, const int32_t* codes_in, int32_t* codes_out) = 0;
};

}  // namespace mf::flow
