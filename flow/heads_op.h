// Head split / merge for multi-head attention, as autograd ops (forward and backward side by
// side in flow/heads_op.cpp). They are pure permutations of elements (no arithmetic):
//   split_heads: x [B, L, H*E] -> y [B*H, L, E],  y[b*H + h, l, e] = x[b, l, h*E + e]
//   merge_heads: y [B*H, L, E] -> x [B, L, H*E]   (the inverse)
// Backward of each is the other permutation, accumulated (+=) into the input's gradient.
// Templates over float and double (gradient checks). Not here: the attention itself
// (flow/transformer.h composes it from core ops).
#pragma once
#include <cstdint>

#include "core/tensor.h"

namespace mf::flow {

// Kernels (pure, row-major contiguous buffers). x [B, L, H*E], y [B*H, L, E].
template <class T>
void split_heads_kernel(T* y, const T* x, int64_t B, int64_t L, int64_t H, int64_t E);
// x [B, L, H*E] += permuted y [B*H, L, E] (accumulate: used by split_heads' backward).
template <class T>
void merge_heads_accumulate(T* x, const T* y, int64_t B, int64_t L, int64_t H, int64_t E);

// Throws ShapeError naming the op when x is not 3-D or its last dim is not a multiple of heads.
template <class T>
BasicTensor<T> split_heads(const BasicTensor<T>& x, int64_t heads);
// y [B*H, L, E] -> [B, L, H*E]; throws ShapeError when dim 0 is not a multiple of heads.
template <class T>
BasicTensor<T> merge_heads(const BasicTensor<T>& y, int64_t heads);

}  // namespace mf::flow
