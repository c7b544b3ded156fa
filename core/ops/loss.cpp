// Regression losses: per-element kernels (plain loops) beside the op, the mean through
// sum_contiguous. The backward kernels take null for an argument that needs no gradient and
// accumulate into the other; pred and target may be the same tensor.
#include "core/ops/loss.h"

#include <cmath>
#include <stdexcept>
#include <string>

#include "core/autograd.h"
#include "core/kernels/elementwise.h"
#include "core/parallel.h"

namespace mf {

namespace {

void check_same_shape(const char* op, const Shape& pred, const Shape& target) {
  if (pred != target) throw_shape_error(op, "pred and target must have the same shape", pred, target);
}

// loss[i] = (p[i] - t[i])^2
template <class T>
void mse_forward(T* loss, const T* p, const T* t, int64_t n) {
  parallel_for(n, worth_parallel(n), [&](int64_t i) {
    const T d = p[i] - t[i];
    loss[i] = d * d;
  });
}
// dp[i] += norm (p - t) g, dt[i] -= the same; norm = 2/n, g = d loss (PyTorch's order of products)
template <class T>
void mse_backward(T* dp, T* dt, const T* p, const T* t, T norm, T g, int64_t n) {
  parallel_for(n, worth_parallel(n), [&](int64_t i) {
    const T v = norm * (p[i] - t[i]) * g;
    if (dp) dp[i] += v;
    if (dt) dt[i] -= v;
  });
}

// loss[i] = z < beta ? 0.5 z^2 / beta : z - 0.5 beta, z = |p - t|
template <class T>
void smooth_l1_forward(T* loss, const T* p, const T* t, T beta, int64_t n) {
  parallel_for(n, worth_parallel(n), [&](int64_t i) {
    const T z = std::fabs(p[i] - t[i]);
    loss[i] = z < beta ? T(0.5) * z * z / beta : z - T(0.5) * beta;
  });
}
// v = norm g * (d <= -beta ? -1 : d >= beta ? 1 : d / beta), d = p - t, norm = 1/n (beta = 0: sign(d));
// dp[i] += v, dt[i] -= v
template <class T>
void smooth_l1_backward(T* dp, T* dt, const T* p, const T* t, T beta, T norm, T g, int64_t n) {
  parallel_for(n, worth_parallel(n), [&](int64_t i) {
    const T d = p[i] - t[i];
    T v;
    if (beta == T(0)) v = norm * (T(d > T(0)) - T(d < T(0))) * g;
    else if (d <= -beta) v = -norm * g;
    else if (d >= beta) v = norm * g;
    else v = norm * d * g / beta;
    if (dp) dp[i] += v;
    if (dt) dt[i] -= v;
  });
}

// mean of the per-element terms, 0-dim
template <class T>
BasicTensor<T> mean_of(const BasicTensor<T>& per_element) {
  const int64_t n = per_element.numel();
  return BasicTensor<T>::scalar(sum_contiguous(per_element.data(), n) / static_cast<T>(n));
}

}  // namespace

template <class T>
BasicTensor<T> smooth_l1_loss(const BasicTensor<T>& pred_in, const BasicTensor<T>& target_in,
                              std::type_identity_t<T> beta) {
  check_same_shape("smooth_l1_loss", pred_in.shape(), target_in.shape());
  if (!(beta >= T(0)))
    throw std::invalid_argument("smooth_l1_loss: beta must be >= 0 (got " + std::to_string(beta) + ")");
  const BasicTensor<T> pred = pred_in.contiguous(), target = target_in.contiguous();
  const int64_t n = pred.numel();
  BasicTensor<T> per_element = BasicTensor<T>::empty(pred.shape());
  smooth_l1_forward(per_element.data(), pred.data(), target.data(), beta, n);
  BasicTensor<T> loss = mean_of(per_element);
  if (needs_grad(pred, target)) {
    attach_grad_fn(loss, "smooth_l1_loss", {pred, target}, [pred, target, beta, n](const BasicTensor<T>& dy) {
      T* dp = grad_buffer(pred);
      T* dt = grad_buffer(target);
      smooth_l1_backward(dp, dt, pred.data(), target.data(), beta, T(1) / static_cast<T>(n), dy.data()[0], n);
    });
  }
  return loss;
}

template <class T>
BasicTensor<T> mse_loss(const BasicTensor<T>& pred_in, const BasicTensor<T>& target_in) {
  check_same_shape("mse_loss", pred_in.shape(), target_in.shape());
  const BasicTensor<T> pred = pred_in.contiguous(), target = target_in.contiguous();
  const int64_t n = pred.numel();
  BasicTensor<T> per_element = BasicTensor<T>::empty(pred.shape());
  mse_forward(per_element.data(), pred.data(), target.data(), n);
  BasicTensor<T> loss = mean_of(per_element);
  if (needs_grad(pred, target)) {
    attach_grad_fn(loss, "mse_loss", {pred, target}, [pred, target, n](const BasicTensor<T>& dy) {
      T* dp = grad_buffer(pred);
      T* dt = grad_buffer(target);
      mse_backward(dp, dt, pred.data(), target.data(), T(2) / static_cast<T>(n), dy.data()[0], n);
    });
  }
  return loss;
}

template BasicTensor<float> smooth_l1_loss<float>(const BasicTensor<float>&, const BasicTensor<float>&, float);
template BasicTensor<double> smooth_l1_loss<double>(const BasicTensor<double>&, const BasicTensor<double>&, double);
template BasicTensor<float> mse_loss<float>(const BasicTensor<float>&, const BasicTensor<float>&);
template BasicTensor<double> mse_loss<double>(const BasicTensor<double>&, const BasicTensor<double>&);

}  // namespace mf
