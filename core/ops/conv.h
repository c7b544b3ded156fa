// conv1d and nearest x2 upsampling as autograd ops (forward and backward side by side in
// core/ops/conv.cpp; the kernels are in core/kernels/conv1d.h). Semantics are PyTorch's:
//   conv1d(x, w, bias, stride, padding, dilation) == torch.nn.functional.conv1d(..., groups=1)
//   upsample_nearest_x2(x) == torch.nn.Upsample(scale_factor=2, mode='nearest')(x)
// Not here: groups, non-zero padding modes, transposed convolution.
#pragma once
#include <cstdint>

#include "core/tensor.h"

namespace mf {

// y[n, co, t] = bias[co] + sum_{ci,k} w[co, ci, k] * x[n, ci, t*stride - padding + k*dilation]
// x [N, C_in, T], weight [C_out, C_in, K], bias [C_out] or undefined -> y [N, C_out, T_out],
// T_out = floor((T + 2*padding - dilation*(K-1) - 1) / stride) + 1 (must be >= 1).
// Saves x and weight for backward (the im2col buffer is recomputed there, not kept).
// Throws ShapeError naming conv1d and the offending shapes / arguments.
template <class T>
BasicTensor<T> conv1d(const BasicTensor<T>& x, const BasicTensor<T>& weight, const BasicTensor<T>& bias = {},
                      int64_t stride = 1, int64_t padding = 0, int64_t dilation = 1);

// y[n, c, 2t] = y[n, c, 2t+1] = x[n, c, t].   x [N, C, T] -> y [N, C, 2T]. Saves nothing.
template <class T>
BasicTensor<T> upsample_nearest_x2(const BasicTensor<T>& x);

}  // namespace mf
