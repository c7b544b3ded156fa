// Counter-based random numbers (Philox4x32-10, Salmon et al. 2011, "Parallel random numbers:
// as easy as 1, 2, 3"). A generator is a 64-bit key plus a 64-bit counter: the value at a
// counter depends on nothing else, so parallel code draws element i from counter base+i and
// gets the same numbers with any thread count. No global hidden state: every user owns its Rng
// and seeds it explicitly; split(k) derives an independent stream (for ops, data loaders, ranks).
#pragma once
#include <array>
#include <cmath>
#include <cstdint>

namespace mf {

// One Philox4x32-10 block: 4 random 32-bit words for (key, counter).
inline std::array<uint32_t, 4> philox4x32(uint64_t key, uint64_t counter_hi, uint64_t counter_lo) {
  uint32_t c0 = static_cast<uint32_t>(counter_lo), c1 = static_cast<uint32_t>(counter_lo >> 32);
  uint32_t c2 = static_cast<uint32_t>(counter_hi), c3 = static_cast<uint32_t>(counter_hi >> 32);
  uint32_t k0 = static_cast<uint32_t>(key), k1 = static_cast<uint32_t>(key >> 32);
  for (int round = 0; round < 10; ++round) {
    const uint64_t p0 = uint64_t{0xD2511F53u} * c0;
    const uint64_t p1 = uint64_t{0xCD9E8D57u} * c2;
    const uint32_t n0 = static_cast<uint32_t>(p1 >> 32) ^ c1 ^ k0;
    const uint32_t n1 = static_cast<uint32_t>(p1);
    const uint32_t n2 = static_cast<uint32_t>(p0 >> 32) ^ c3 ^ k1;
    const uint32_t n3 = static_cast<uint32_t>(p0);
    c0 = n0; c1 = n1; c2 = n2; c3 = n3;
    k0 += 0x9E3779B9u;
    k1 += 0xBB67AE85u;
  }
  return {c0, c1, c2, c3};
}

class Rng {
 public:
  explicit Rng(uint64_t seed = 0, uint64_t stream = 0) : key_(seed), stream_(stream) {}

  // An independent generator for sub-stream k (same seed, different stream id).
  Rng split(uint64_t k) const { return Rng(key_, mix(stream_ * 0x9E3779B97F4A7C15ull + k + 1)); }

  // Stateless draws at an explicit counter (for parallel loops).
  uint32_t u32_at(uint64_t i) const { return philox4x32(key_, stream_, i >> 2)[i & 3]; }
  // Uniform in [0, 1) with 24 random bits (exactly representable in float).
  float uniform_at(uint64_t i) const { return static_cast<float>(u32_at(i) >> 8) * (1.0f / 16777216.0f); }

  // Sequential draws (advance the counter).
  uint32_t next_u32() { return u32_at(counter_++); }
  uint64_t next_u64() {
    const uint64_t hi = next_u32();
    return (hi << 32) | next_u32();
  }
  float uniform() { return uniform_at(counter_++); }
  double uniform_double() { return static_cast<double>(next_u64() >> 11) * (1.0 / 9007199254740992.0); }
  // Uniform in [lo, hi).
  float uniform(float lo, float hi) { return lo + (hi - lo) * uniform(); }
  // Integer in [0, n), unbiased (Lemire's rejection).
  uint64_t below(uint64_t n) {
    if (n == 0) return 0;
    const uint64_t limit = (~uint64_t{0} - n + 1) % n;
    for (;;) {
      const uint64_t x = next_u64();
      if (x >= limit) return x % n;
    }
  }
  // Standard normal (Box–Muller, double internally).
  double normal() {
    double u1 = uniform_double();
    if (u1 < 1e-300) u1 = 1e-300;
    const double u2 = uniform_double();
    return std::sqrt(-2.0 * std::log(u1)) * std::cos(6.283185307179586 * u2);
  }

  // State for checkpoints: (key, stream, counter) restores the exact sequence.
  uint64_t key() const { return key_; }
  uint64_t stream() const { return stream_; }
  uint64_t counter() const { return counter_; }
  void set_counter(uint64_t c) { counter_ = c; }
  static Rng restore(uint64_t key, uint64_t stream, uint64_t counter) {
    Rng r(key, stream);
    r.counter_ = counter;
    return r;
  }

 private:
  static uint64_t mix(uint64_t z) {  // splitmix64 finaliser
    z = (z ^ (z >> 30)) * 0xBF58476D1CE4E5B9ull;
    z = (z ^ (z >> 27)) * 0x94D049BB133111EBull;
    return z ^ (z >> 31);
  }
  uint64_t key_;
  uint64_t stream_;
  uint64_t counter_ = 0;
};

}  // namespace mf
