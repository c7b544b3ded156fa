// Regression losses with autograd, reduction "mean" over all elements (PyTorch's default), as
// 0-dim tensors. pred and target must have the same shape (no broadcasting); both receive gradients
// when they require grad. The per-element terms are summed in the fixed order of sum_contiguous
// (core/kernels/elementwise.h), so the loss is bit-identical for any thread count.
// Templates over T = float and double, explicitly instantiated for both.
// Not here: classification losses (cross entropy lives with the flow model).
#pragma once
#include <type_traits>

#include "core/tensor.h"

namespace mf {

// mean_i l(d_i), d = pred - target, l(d) = d^2 / (2 beta) if |d| < beta else |d| - beta/2, exactly as
// torch.nn.functional.smooth_l1_loss (beta = 0 is the L1 loss). d l/d pred = d/beta inside, sign(d)
// outside (sign(0) = 0 for beta = 0). Throws std::invalid_argument for beta < 0.
template <class T>
BasicTensor<T> smooth_l1_loss(const BasicTensor<T>& pred, const BasicTensor<T>& target,
                              std::type_identity_t<T> beta = 1);

// mean_i (pred_i - target_i)^2; d/d pred = 2 (pred - target) / n.
template <class T>
BasicTensor<T> mse_loss(const BasicTensor<T>& pred, const BasicTensor<T>& target);

}  // namespace mf
