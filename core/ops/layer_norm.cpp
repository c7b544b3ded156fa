// Layer norm over the last axis (torch.nn.functional.layer_norm semantics, biased variance):
// forward, backward and tape glue. Saves x, gamma and per-row mean / rstd (not x-hat).
#include <string>

#include "core/autograd.h"
#include "core/kernels/nn_kernels.h"
#include "core/ops/nn.h"

namespace mf {

// mean, var over the last axis; y = (x - mean) * rstd * gamma + beta, rstd = 1/sqrt(var + eps).
// backward: dx += rstd (g - mean(g) - xhat mean(g xhat)), g = dy gamma;
//           dgamma += sum_rows dy xhat;  dbeta += sum_rows dy.
template <class T>
BasicTensor<T> layer_norm(const BasicTensor<T>& x_in, const BasicTensor<T>& gamma_in, const BasicTensor<T>& beta_in,
                          double eps) {
  if (!x_in.defined() || x_in.ndim() < 1)
    throw ShapeError("layer_norm: expected x with at least 1 dim" +
                     std::string(x_in.defined() ? ", got " + x_in.shape().str() : ", got an undefined tensor"));
  const int64_t D = x_in.size(-1);
  if (gamma_in.defined() && gamma_in.shape() != Shape{D})
    throw_shape_error("layer_norm", "gamma must be [D] for x [..., D]", x_in.shape(), gamma_in.shape());
  if (beta_in.defined() && beta_in.shape() != Shape{D})
    throw_shape_error("layer_norm", "beta must be [D] for x [..., D]", x_in.shape(), beta_in.shape());
  if (!(eps >= 0)) throw std::invalid_argument("layer_norm: eps must be >= 0 (got " + std::to_string(eps) + ")");
  BasicTensor<T> x = x_in.contiguous();
  BasicTensor<T> gamma = gamma_in.defined() ? gamma_in.contiguous() : BasicTensor<T>();
  BasicTensor<T> beta = beta_in.defined() ? beta_in.contiguous() : BasicTensor<T>();
  const int64_t rows = D > 0 ? x.numel() / D : 0;
  BasicTensor<T> y = BasicTensor<T>::empty(x.shape());  // [..., D]
  BasicTensor<T> mean = BasicTensor<T>::empty({rows});  // [rows]
  BasicTensor<T> rstd = BasicTensor<T>::empty({rows});  // [rows]
  layer_norm_forward(y.data(), mean.data(), rstd.data(), x.data(), gamma.defined() ? gamma.data() : nullptr,
                     beta.defined() ? beta.data() : nullptr, rows, D, static_cast<T>(eps));
  if (needs_grad(x, gamma, beta)) {
    attach_grad_fn(y, "layer_norm", {x, gamma, beta}, [x, gamma, beta, mean, rstd, rows, D](const BasicTensor<T>& dy) {
      const T* gamma_p = gamma.defined() ? gamma.data() : nullptr;
      if (T* dx = grad_buffer(x))
        layer_norm_backward_input(dx, dy.data(), x.data(), mean.data(), rstd.data(), gamma_p, rows, D);
      T* dgamma = grad_buffer(gamma);
      T* dbeta = grad_buffer(beta);
      if (dgamma || dbeta) layer_norm_backward_params(dgamma, dbeta, dy.data(), x.data(), mean.data(), rstd.data(), rows, D);
    });
  }
  return y;
}

template BasicTensor<float> layer_norm(const BasicTensor<float>&, const BasicTensor<float>&, const BasicTensor<float>&,
                                       double);
template BasicTensor<double> layer_norm(const BasicTensor<double>&, const BasicTensor<double>&,
                                        const BasicTensor<double>&, double);

}  // namespace mf
