// Serial helpers over time-major activations ([T, C]: row t holds the C channels of frame t), the
// layout of the two plain-loop VQ-VAE runtimes (vq/fast_infer.cpp, infer/engine.cpp), which run
// on their caller's thread and enter no OpenMP region. Not for the autograd ops' channel-major
// [N, C, T] tensors (core/kernels/conv1d.h).
#pragma once
#include <cstdint>
#include <cstring>

namespace mf {

// y = max(x, 0) elementwise over n floats (NaN and -0 give +0); y must not alias x.
inline void relu_copy(float* y, const float* x, int64_t n) {
  for (int64_t i = 0; i < n; ++i) y[i] = x[i] > 0.0f ? x[i] : 0.0f;
}

// Nearest x2 upsampling in time: y [2T, C] with rows 2t and 2t + 1 = row t of x [T, C].
inline void upsample_rows_nearest_x2(float* y, const float* x, int64_t T, int64_t C) {
  for (int64_t t = 0; t < T; ++t) {
    std::memcpy(y + (2 * t) * C, x + t * C, C * sizeof(float));
    std::memcpy(y + (2 * t + 1) * C, x + t * C, C * sizeof(float));
  }
}

}  // namespace mf
