// Classifier-free guidance of the discrete flow's posterior (MoReFlow Eq. 10): the one
// implementation both sampling paths call, the autograd engine's (flow/sampler.cpp,
// flow::guided_posterior) and the graph-free runtime's (infer/engine.cpp). It lives in core
// because infer links core alone (no flow, no training code); it is a plain loop over
// caller-owned buffers, so the runtime stays allocation-free.
//
// The guided velocity v = (1 - g) v(null) + g v(c) is affine in the posterior with the same
// coefficients, so it is the velocity of the mixed posterior p = (1 - g) p_null + g p_cond. For
// g > 1 (or g < 0) p can have negative entries: a row with any is clipped at 0 and renormalised
// (sum in double), and a row that clips to all zeros falls back to p_cond.
#pragma once
#include <cstdint>

namespace mf {

// out[r, v] = (1 - g) p_null[r, v] + g p_cond[r, v]  (float), then per row r with a negative
// entry: out[r, :] = max(out[r, :], 0) / sum_v max(out[r, v], 0), or p_cond[r, :] when that sum
// is 0. out, p_null, p_cond [rows, V] row-major contiguous; out must not alias the inputs.
void guided_posterior_rows(float* out, const float* p_null, const float* p_cond, int64_t rows, int64_t V,
                           double guidance);

}  // namespace mf
