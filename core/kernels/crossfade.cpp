// The incremental window cross-fade (see crossfade.h).
#include "core/kernels/crossfade.h"

#include <algorithm>

namespace mf {

void crossfade_accumulate(double* acc, double* wsum, const float* window, int64_t W, int64_t D, int64_t frame_step,
                          int64_t channel_step, int64_t start, int64_t first, int64_t end) {
  for (int64_t t = std::max<int64_t>(0, first - start); t < W && start + t < end; ++t) {
    const double w = double(std::min(t + 1, W - t));
    const int64_t i = start + t - first;
    wsum[i] += w;
    const float* x = window + t * frame_step;
    for (int64_t d = 0; d < D; ++d) acc[i * D + d] += w * x[d * channel_step];
  }
}

void crossfade_resolve(float* out, const double* acc, const double* wsum, int64_t n, int64_t D) {
  for (int64_t i = 0; i < n; ++i)
    for (int64_t d = 0; d < D; ++d) out[i * D + d] = static_cast<float>(acc[i * D + d] / wsum[i]);
}

}  // namespace mf
