// Matrix products as autograd ops: matmul (batched, or with a right operand shared by the batch),
// bmm (strictly 3-D) and linear (x W^T + b). The arithmetic is mf::gemm (core/kernels/gemm.h):
// transposed operands are passed as GEMM flags, never copied, and a shared right operand folds
// the batch into one large GEMM. Forward and backward side by side in core/ops/linalg.cpp.
//
// Strided inputs: an operand whose last two dims are a plain transpose of contiguous storage
// (what transpose_last2() returns), or whose rows have a larger stride (narrow/select views),
// is read in place; any other layout is copied once with contiguous().
// Determinism: results are bit-identical for any OpenMP thread count (gemm's contract; batch
// loops split independent outputs; a gradient summed over the batch is summed in batch order).
#pragma once
#include "core/tensor.h"

namespace mf {

// out[..., M, N] = a[..., M, K] · b[..., K, N]. a has >= 2 dims; b is either 2-D [K, N] (shared
// by every batch element of a) or has exactly a's batch dims.
// Backward: da += g b^T, db += a^T g (summed over the batch when b is shared). Saves a and b.
template <class T>
BasicTensor<T> matmul(const BasicTensor<T>& a, const BasicTensor<T>& b);

// out[B, M, N] = a[B, M, K] · b[B, K, N] (both 3-D, equal B). Same as matmul otherwise.
template <class T>
BasicTensor<T> bmm(const BasicTensor<T>& a, const BasicTensor<T>& b);

// y[..., out] = x[..., in] · weight^T + bias.   weight [out, in], bias [out] or undefined.
// Backward: dx += g W, dW += g^T x (over all leading rows of x), dbias += sum_rows g. Saves x, W.
template <class T>
BasicTensor<T> linear(const BasicTensor<T>& x, const BasicTensor<T>& weight, const BasicTensor<T>& bias = {});

}  // namespace mf
