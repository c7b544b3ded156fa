// Deterministic assignment instances shared with tests/fixtures/gen_coupling.py: every matrix is
// a pure function of (kind, seed, n, m, param) through the same counter hash, and every entry
// is exact in float32, so C++ rebuilds the matrices scipy solved (see that script's docstring).
#pragma once
#include <cstdint>
#include <stdexcept>
#include <vector>

namespace mf::test {

enum LsapInstanceKind : int { kUniform = 0, kInteger = 1, kGrid = 2 };

// splitmix64 finaliser of seed*G + index*K1 + K2 (mod 2^64).
inline uint64_t counter_hash(uint64_t seed, uint64_t index) {
  uint64_t z = seed * 0x9E3779B97F4A7C15ull + index * 0xBF58476D1CE4E5B9ull + 0x94D049BB133111EBull;
  z = (z ^ (z >> 30)) * 0xBF58476D1CE4E5B9ull;
  z = (z ^ (z >> 27)) * 0x94D049BB133111EBull;
  return z ^ (z >> 31);
}

// cost [n, m]: kind 0 (h >> 40) / 2^24; kind 1 h mod param; kind 2 squared distance of integer
// points in {0..63}^param.
inline std::vector<float> make_lsap_instance(int kind, uint64_t seed, int64_t n, int64_t m, int64_t param) {
  std::vector<float> c(static_cast<size_t>(n * m));
  if (kind == kUniform) {
    for (int64_t e = 0; e < n * m; ++e)
      c[e] = static_cast<float>(static_cast<double>(counter_hash(seed, e) >> 40) / 16777216.0);
  } else if (kind == kInteger) {
    for (int64_t e = 0; e < n * m; ++e) c[e] = static_cast<float>(counter_hash(seed, e) % param);
  } else if (kind == kGrid) {
    std::vector<int64_t> a(n * param), b(m * param);
    for (int64_t e = 0; e < n * param; ++e) a[e] = static_cast<int64_t>(counter_hash(seed, 2 * e) % 64);
    for (int64_t e = 0; e < m * param; ++e) b[e] = static_cast<int64_t>(counter_hash(seed, 2 * e + 1) % 64);
    for (int64_t i = 0; i < n; ++i)
      for (int64_t j = 0; j < m; ++j) {
        int64_t s = 0;
        for (int64_t t = 0; t < param; ++t) {
          const int64_t d = a[i * param + t] - b[j * param + t];
          s += d * d;
        }
        c[i * m + j] = static_cast<float>(s);
      }
  } else {
    throw std::invalid_argument("make_lsap_instance: unknown kind " + std::to_string(kind));
  }
  return c;
}

}  // namespace mf::test
