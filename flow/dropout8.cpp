// Inverted dropout with 8 masks per Philox block (see dropout8.h).
#include "flow/dropout8.h"

#include <algorithm>
#include <cmath>
#include <cstring>
#include <stdexcept>
#include <string>
#include <type_traits>

#include "core/autograd.h"
#include "core/parallel.h"

namespace mf::flow {

namespace {
// splitmix64's finaliser (Steele et al. 2014): a bijective 64-bit mix.
inline uint64_t mix64(uint64_t z) {
  z = (z ^ (z >> 30)) * 0xBF58476D1CE4E5B9ull;
  z = (z ^ (z >> 27)) * 0x94D049BB133111EBull;
  return z ^ (z >> 31);
}
}  // namespace

// Blocks [b0, b1) of 8 elements. The select is branch-free (p = 0.1 drops one element in ten at
// random, which a branch mispredicts): keep ? x * scale : +0 as an AND of the product's bits with
// an all-ones or all-zeros mask, the same bits as the select.
template <class T, class Bits, bool Accumulate>
void dropout8_blocks_range(T* y, const T* x, int64_t n, uint32_t threshold, T scale, uint64_t seed, uint64_t block,
                           int64_t b0, int64_t b1) {
  static_assert(sizeof(T) == sizeof(Bits), "Bits must be T's width");
  for (int64_t bi = b0; bi < b1; ++bi) {
    const int64_t i0 = bi * 8;
    // two 64-bit words per block of 8: word j = mix64(seed + (2 block + j) * golden)
    const uint64_t b2 = 2 * (block + static_cast<uint64_t>(bi));
    const uint64_t w[2] = {mix64(seed + b2 * 0x9E3779B97F4A7C15ull), mix64(seed + (b2 + 1) * 0x9E3779B97F4A7C15ull)};
    const int64_t m = std::min<int64_t>(8, n - i0);
    for (int64_t k = 0; k < m; ++k) {
      const uint32_t u16 = static_cast<uint32_t>(w[k >> 2] >> (16 * (k & 3))) & 0xFFFFu;
      const T kept = x[i0 + k] * scale;
      Bits bits;
      std::memcpy(&bits, &kept, sizeof bits);
      bits &= Bits(0) - static_cast<Bits>(u16 >= threshold);
      T v;
      std::memcpy(&v, &bits, sizeof v);
      if constexpr (Accumulate) y[i0 + k] += v;
      else y[i0 + k] = v;
    }
  }
}

template <class T>
void dropout8_kernel(T* y, const T* x, int64_t n, double p, const Rng& rng, uint64_t block, bool accumulate) {
  const uint32_t threshold = static_cast<uint32_t>(std::lround(p * 65536.0));
  const T scale = static_cast<T>(1.0 / (1.0 - p));
  const uint64_t seed = mix64(rng.key() ^ mix64(rng.stream() + 0x632BE59BD9B4E019ull));
  using Bits = std::conditional_t<sizeof(T) == 4, uint32_t, uint64_t>;
  // each block's mask depends only on its index: chunks of blocks on any thread give the same result
  const int64_t blocks = (n + 7) / 8, per_chunk = 512, chunks = (blocks + per_chunk - 1) / per_chunk;
  parallel_for(chunks, worth_parallel(n), [&](int64_t c) {
    const int64_t b0 = c * per_chunk, b1 = std::min(blocks, b0 + per_chunk);
    if (accumulate) dropout8_blocks_range<T, Bits, true>(y, x, n, threshold, scale, seed, block, b0, b1);
    else dropout8_blocks_range<T, Bits, false>(y, x, n, threshold, scale, seed, block, b0, b1);
  });
}

template <class T>
BasicTensor<T> dropout8(const BasicTensor<T>& x_in, double p, const Rng& rng, uint64_t block, bool training) {
  if (!(p >= 0 && p < 1)) throw std::invalid_argument("dropout8: p must be in [0, 1) (got " + std::to_string(p) + ")");
  if (!training || p == 0) return x_in;
  BasicTensor<T> x = x_in.contiguous();
  BasicTensor<T> y = BasicTensor<T>::empty(x.shape());
  const int64_t n = x.numel();
  dropout8_kernel(y.data(), x.data(), n, p, rng, block, false);
  if (needs_grad(x)) {
    attach_grad_fn(y, "dropout8", {x}, [x, n, p, rng, block](const BasicTensor<T>& dy) {
      // forward: y = mask * x / (1 - p)  =>  dx += mask * dy / (1 - p) (the same mask, drawn again)
      if (T* dx = grad_buffer(x)) dropout8_kernel(dx, dy.data(), n, p, rng, block, true);
    });
  }
  return y;
}

template void dropout8_kernel<float>(float*, const float*, int64_t, double, const Rng&, uint64_t, bool);
template void dropout8_kernel<double>(double*, const double*, int64_t, double, const Rng&, uint64_t, bool);
template BasicTensor<float> dropout8<float>(const BasicTensor<float>&, double, const Rng&, uint64_t, bool);
template BasicTensor<double> dropout8<double>(const BasicTensor<double>&, double, const Rng&, uint64_t, bool);

}  // namespace mf::flow
