// Inputs for kernel tests: the awkward lengths every SIMD kernel is checked on against its
// scalar reference (STYLE.md practice 3: below, at and past one vector, odd tails, large), and
// uniform random floats from the engine's counter-based Rng (same seed, same values).
#pragma once
#include <cstdint>
#include <vector>

#include "core/rng.h"
#include "core/tensor.h"

namespace mf::test {

inline constexpr int64_t kAwkwardSizes[] = {1, 3, 7, 15, 16, 17, 33, 255, 513, 1000};

// [n] values uniform in [lo, hi): Rng(seed).uniform(lo, hi) in order.
inline std::vector<float> uniform_floats(int64_t n, uint64_t seed, float lo = -1.0f, float hi = 1.0f) {
  Rng rng(seed);
  std::vector<float> v(static_cast<size_t>(n));
  for (float& e : v) e = rng.uniform(lo, hi);
  return v;
}

// A tensor of shape s holding uniform_floats(s.numel(), seed, lo, hi) in row-major order.
inline Tensor uniform_tensor(const Shape& s, uint64_t seed, float lo = -1.0f, float hi = 1.0f) {
  const std::vector<float> v = uniform_floats(s.numel(), seed, lo, hi);
  return Tensor::from(s, v.data());
}

}  // namespace mf::test
