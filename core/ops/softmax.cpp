// The softmax family and the cross-entropy losses built on it (forward, backward, tape glue).
// Kernels: core/kernels/nn_kernels.h. Not here: attention masking (callers add -inf first).
#include <cmath>
#include <limits>
#include <string>

#include "core/autograd.h"
#include "core/kernels/nn_kernels.h"
#include "core/ops/nn.h"

namespace mf {

namespace {
// Rows of the last axis: x viewed as [rows, D].
template <class T>
void last_axis_rows(const BasicTensor<T>& x, int64_t& rows, int64_t& D) {
  D = x.size(-1);
  rows = D > 0 ? x.numel() / D : 0;
}
}  // namespace

namespace {
// y = f(x) row by row over the last axis with the gradient from the saved y:
// forward(y, x, rows, D), backward(dx, dy, y, rows, D) accumulating into dx. `name` is the op
// (node and message); `why` ends the message for a tensor without dims.
template <class T>
BasicTensor<T> last_axis_op_saving_output(const char* name, const char* why, const BasicTensor<T>& x_in,
                                          void (*forward)(T*, const T*, int64_t, int64_t),
                                          void (*backward)(T*, const T*, const T*, int64_t, int64_t)) {
  if (!x_in.defined() || x_in.ndim() < 1)
    throw ShapeError(std::string(name) + ": expected a tensor with at least 1 dim (" + why + ")" +
                     std::string(x_in.defined() ? ", got " + x_in.shape().str() : ", got an undefined tensor"));
  BasicTensor<T> x = x_in.contiguous();
  int64_t rows, D;
  last_axis_rows(x, rows, D);
  BasicTensor<T> y = BasicTensor<T>::empty(x.shape());  // [..., D]
  forward(y.data(), x.data(), rows, D);
  if (needs_grad(x)) {
    BasicTensor<T> y_saved = y.detach();
    attach_grad_fn(y, name, {x}, [x, y_saved, rows, D, backward](const BasicTensor<T>& dy) {
      if (T* dx = grad_buffer(x)) backward(dx, dy.data(), y_saved.data(), rows, D);
    });
  }
  return y;
}
}  // namespace

// y = softmax(x) over the last axis; backward dx += y * (dy - sum(dy * y)) from the saved y.
template <class T>
BasicTensor<T> softmax(const BasicTensor<T>& x_in) {
  return last_axis_op_saving_output("softmax", "softmax runs over the last axis", x_in, softmax_forward,
                                    softmax_backward);
}

// y = log_softmax(x) over the last axis; backward dx += dy - exp(y) * sum(dy) from the saved y.
template <class T>
BasicTensor<T> log_softmax(const BasicTensor<T>& x_in) {
  return last_axis_op_saving_output("log_softmax", "it runs over the last axis", x_in, log_softmax_forward,
                                    log_softmax_backward);
}

// loss = (1/K) sum_{i: t_i != ignore} (lse_i - x[i, t_i]),  K = number of such rows.
// backward: dx[i, :] += (g/K) (softmax(x_i) - onehot(t_i)) for non-ignored rows.
template <class T>
BasicTensor<T> cross_entropy(const BasicTensor<T>& logits_in, const IndexTensor& targets_in, int32_t ignore_index) {
  if (!logits_in.defined() || !targets_in.defined())
    throw ShapeError("cross_entropy: logits and targets must be defined tensors");
  if (logits_in.ndim() != 2 || targets_in.ndim() != 1 || targets_in.size(0) != logits_in.size(0))
    throw_shape_error("cross_entropy", "expected logits [N, C] and targets [N]", logits_in.shape(), targets_in.shape());
  const int64_t N = logits_in.size(0), C = logits_in.size(1);
  if (C < 1) throw_shape_error("cross_entropy", "expected at least one class", logits_in.shape());
  IndexTensor targets = targets_in.contiguous();
  const int32_t* t = targets.data();
  int64_t count = 0;
  for (int64_t i = 0; i < N; ++i) {
    if (t[i] == ignore_index) continue;
    if (t[i] < 0 || t[i] >= C)
      throw ShapeError("cross_entropy: target " + std::to_string(t[i]) + " at row " + std::to_string(i) +
                       " outside [0, C=" + std::to_string(C) + ") and not ignore_index " +
                       std::to_string(ignore_index) + " (logits " + logits_in.shape().str() + ")");
    ++count;
  }
  BasicTensor<T> x = logits_in.contiguous();  // [N, C]
  BasicTensor<T> lse = BasicTensor<T>::empty({N});
  logsumexp_forward(lse.data(), x.data(), N, C);
  double total = 0;  // serial, fixed order
  for (int64_t i = 0; i < N; ++i)
    if (t[i] != ignore_index) total += static_cast<double>(lse.data()[i]) - static_cast<double>(x.data()[i * C + t[i]]);
  const double loss = count > 0 ? total / static_cast<double>(count) : std::numeric_limits<double>::quiet_NaN();
  BasicTensor<T> out = BasicTensor<T>::full(Shape{}, static_cast<T>(loss));
  if (needs_grad(x)) {
    attach_grad_fn(out, "cross_entropy", {x}, [x, lse, targets, ignore_index, count, N, C](const BasicTensor<T>& g) {
      T* dx = grad_buffer(x);
      if (!dx || count == 0) return;
      const T scale = g.data()[0] / static_cast<T>(count);
      const int32_t* tt = targets.data();
      BasicTensor<T> coef = BasicTensor<T>::empty({N});  // [N]: g/K, or 0 for ignored rows
      for (int64_t i = 0; i < N; ++i) coef.data()[i] = tt[i] == ignore_index ? T(0) : scale;
      softmax_from_lse_accumulate(dx, x.data(), lse.data(), coef.data(), N, C);
      for (int64_t i = 0; i < N; ++i)
        if (tt[i] != ignore_index) dx[i * C + tt[i]] -= scale;
    });
  }
  return out;
}

// loss = (1/N) sum_i (lse_i * S_i - sum_j q_ij x_ij),  S_i = sum_j q_ij.
// backward: dx_ij += (g/N)(softmax_ij S_i - q_ij);  dq_ij += -(g/N)(x_ij - lse_i).
template <class T>
BasicTensor<T> cross_entropy_with_probs(const BasicTensor<T>& logits_in, const BasicTensor<T>& probs_in) {
  if (!logits_in.defined() || !probs_in.defined())
    throw ShapeError("cross_entropy_with_probs: logits and target_probs must be defined tensors");
  if (logits_in.ndim() != 2 || probs_in.shape() != logits_in.shape())
    throw_shape_error("cross_entropy_with_probs", "expected logits [N, C] and target_probs of the same shape",
                      logits_in.shape(), probs_in.shape());
  const int64_t N = logits_in.size(0), C = logits_in.size(1);
  if (C < 1) throw_shape_error("cross_entropy_with_probs", "expected at least one class", logits_in.shape());
  BasicTensor<T> x = logits_in.contiguous();  // [N, C]
  BasicTensor<T> q = probs_in.contiguous();   // [N, C]
  BasicTensor<T> lse = BasicTensor<T>::empty({N});
  logsumexp_forward(lse.data(), x.data(), N, C);
  double total = 0;
  for (int64_t i = 0; i < N; ++i) {
    const double l = lse.data()[i];
    for (int64_t j = 0; j < C; ++j) total += static_cast<double>(q.data()[i * C + j]) * (l - x.data()[i * C + j]);
  }
  const double loss = N > 0 ? total / static_cast<double>(N) : std::numeric_limits<double>::quiet_NaN();
  BasicTensor<T> out = BasicTensor<T>::full(Shape{}, static_cast<T>(loss));
  if (needs_grad(x, q)) {
    attach_grad_fn(out, "cross_entropy_with_probs", {x, q}, [x, q, lse, N, C](const BasicTensor<T>& g) {
      if (N == 0) return;
      const T scale = g.data()[0] / static_cast<T>(N);
      const T* qp = q.data();
      if (T* dx = grad_buffer(x)) {
        BasicTensor<T> coef = BasicTensor<T>::empty({N});  // [N]: (g/N) S_i
        for (int64_t i = 0; i < N; ++i) {
          T s = 0;
          for (int64_t j = 0; j < C; ++j) s += qp[i * C + j];
          coef.data()[i] = scale * s;
        }
        softmax_from_lse_accumulate(dx, x.data(), lse.data(), coef.data(), N, C);
        for (int64_t k = 0; k < N * C; ++k) dx[k] -= scale * qp[k];
      }
      if (T* dq = grad_buffer(q)) {
        const T* xp = x.data();
        for (int64_t i = 0; i < N; ++i)
          for (int64_t j = 0; j < C; ++j) dq[i * C + j] -= scale * (xp[i * C + j] - lse.data()[i]);
      }
    });
  }
  return out;
}

template BasicTensor<float> softmax(const BasicTensor<float>&);
template BasicTensor<double> softmax(const BasicTensor<double>&);
template BasicTensor<float> log_softmax(const BasicTensor<float>&);
template BasicTensor<double> log_softmax(const BasicTensor<double>&);
template BasicTensor<float> cross_entropy(const BasicTensor<float>&, const IndexTensor&, int32_t);
template BasicTensor<double> cross_entropy(const BasicTensor<double>&, const IndexTensor&, int32_t);
template BasicTensor<float> cross_entropy_with_probs(const BasicTensor<float>&, const BasicTensor<float>&);
template BasicTensor<double> cross_entropy_with_probs(const BasicTensor<double>&, const BasicTensor<double>&);

}  // namespace mf
