// Inverted dropout with a cheaper mask stream than core's dropout (which runs a Philox4x32-10
// block per element, a third of a flow training step at the cpu config). Here a counter hash
// (splitmix64's finaliser, a bijective 64-bit mix) gives four 16-bit uniforms per 64-bit word, two
// words per block of 8 elements. Forward and backward side by side in flow/dropout8.cpp.
//
//   y_i = keep_i ? x_i / (1 - p) : 0,   keep_i = u16_i >= round(p * 65536)
//   u16_i = 16-bit quarter (i mod 4) of mix64(seed + (2 (block + i / 8) + (i mod 8) / 4) * golden),
//   seed = mix64(rng.key() ^ mix64(rng.stream() + c)), golden = 0x9E3779B97F4A7C15
// so p is applied in steps of 1/65536 (p = 0.1 keeps with probability 1 - 6554/65536). The mask
// depends only on (rng, block, i): the same for any thread count; backward draws it again (saves
// nothing but the stream position). The caller advances `block` by dropout8_blocks(numel).
// Templates over float and double (gradient checks).
#pragma once
#include <cstdint>

#include "core/rng.h"
#include "core/tensor.h"

namespace mf::flow {

// Blocks a mask of n elements uses: ceil(n / 8).
inline uint64_t dropout8_blocks(int64_t n) { return static_cast<uint64_t>((n + 7) / 8); }

// y[n] = mask(x[n]) / (1 - p) (accumulate = false) or y[n] += ... (accumulate = true, backward).
template <class T>
void dropout8_kernel(T* y, const T* x, int64_t n, double p, const Rng& rng, uint64_t block, bool accumulate);

// Returns x itself when !training or p == 0; p in [0, 1). Throws std::invalid_argument otherwise.
template <class T>
BasicTensor<T> dropout8(const BasicTensor<T>& x, double p, const Rng& rng, uint64_t block, bool training);

}  // namespace mf::flow
