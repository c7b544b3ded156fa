// Reductions with autograd: sum and mean along one axis or over everything, and the cumulative sum
// along an axis. Summation orders are fixed (see core/kernels/elementwise.h, sum_contiguous and
// sum_axis_forward), so results are bit-identical for any thread count.
// Templates over T = float (SIMD sums) and double (scalar loops), explicitly instantiated for both.
// Not here: max/argmin reductions, softmax/logsumexp (other files).
#pragma once
#include "core/tensor.h"

namespace mf {

// sum_k x[..., k, ...] along `axis` (negative counts from the end). keepdim keeps the axis with
// size 1. backward: dx[..., k, ...] += dy[...].
template <class T> BasicTensor<T> sum(const BasicTensor<T>& x, int axis, bool keepdim = false);
// sum / size(axis) (NaN for an empty axis, as in PyTorch). backward: dx += dy / size(axis).
template <class T> BasicTensor<T> mean(const BasicTensor<T>& x, int axis, bool keepdim = false);
// Sum of every element, as a 0-dim (one-element) tensor. backward: dx += dy.
template <class T> BasicTensor<T> sum_all(const BasicTensor<T>& x);
// sum_all / numel, 0-dim. backward: dx += dy / numel.
template <class T> BasicTensor<T> mean_all(const BasicTensor<T>& x);
// y[..., k, ...] = sum_{j <= k} x[..., j, ...] along `axis` (e.g. time), left to right.
// backward: dx[..., k, ...] += sum_{j >= k} dy[..., j, ...] (the reverse cumulative sum).
template <class T> BasicTensor<T> cumsum(const BasicTensor<T>& x, int axis);

// `axis` in [-ndim, ndim) made non-negative; throws ShapeError naming `op` and the shape.
int normalize_axis(const char* op, int axis, const Shape& shape);

}  // namespace mf
