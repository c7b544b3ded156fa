// The guided posterior of the discrete flow (see guided_posterior.h).
#include "core/kernels/guided_posterior.h"

#include <algorithm>

namespace mf {

void guided_posterior_rows(float* out, const float* p_null, const float* p_cond, int64_t rows, int64_t V,
                           double guidance) {
  const float a = static_cast<float>(1.0 - guidance), c = static_cast<float>(guidance);
  for (int64_t r = 0; r < rows; ++r) {
    const float* n = p_null + r * V;
    const float* k = p_cond + r * V;
    float* o = out + r * V;
    bool negative = false;
    for (int64_t v = 0; v < V; ++v) {
      o[v] = a * n[v] + c * k[v];
      negative |= o[v] < 0;
    }
    if (!negative) continue;
    double sum = 0;
    for (int64_t v = 0; v < V; ++v) sum += (o[v] = std::max(o[v], 0.0f));
    if (sum > 0) {
      for (int64_t v = 0; v < V; ++v) o[v] = static_cast<float>(o[v] / sum);
    } else {
      std::copy(k, k + V, o);
    }
  }
}

}  // namespace mf
