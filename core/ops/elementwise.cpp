// Elementwise ops: broadcasting binary ops, scalar ops, unary math and activations, each with its
// backward beside its forward (see core/autograd.h for the pattern). SIMD kernels come from
// core/kernels/elementwise.h; the ops without a SIMD body (square, sqrt, log, abs, clamp, pow, sin,
// cos) have their plain-loop kernels here, next to the op.
#include "core/ops/elementwise.h"

#include <algorithm>
#include <cmath>

#include "core/autograd.h"
#include "core/kernels/elementwise.h"
#include "core/parallel.h"

namespace mf {

namespace {

// f(i) for i < n, on the pool above worth_parallel (elements are independent).
template <class F>
void for_each_element(int64_t n, const F& f) {
  mf::parallel_for(n, worth_parallel(n), [&](int64_t i) { f(i); });
}

// ---------------------------------------------------------------------------------------------
// Broadcasting.

struct BroadcastPlan {
  Shape out;              // broadcast output shape
  Shape a_padded;         // a's shape with leading 1s up to out's rank
  Shape b_padded;
  BroadcastLayout layout; // the kernels' iteration space (size-1 dims dropped, contiguous dims merged)
};

BroadcastPlan plan_broadcast(const char* op, const Shape& a, const Shape& b) {
  BroadcastPlan plan;
  const int nd = std::max(a.ndim, b.ndim);
  plan.out.ndim = plan.a_padded.ndim = plan.b_padded.ndim = nd;
  for (int i = 0; i < nd; ++i) {
    const int ia = i - (nd - a.ndim), ib = i - (nd - b.ndim);
    const int64_t da = ia >= 0 ? a[ia] : 1, db = ib >= 0 ? b[ib] : 1;
    if (da != db && da != 1 && db != 1)
      throw_shape_error(op, "shapes do not broadcast (aligned from the last dim, each pair of dims must be equal "
                            "or one of them 1)", a, b);
    plan.a_padded[i] = da;
    plan.b_padded[i] = db;
    plan.out[i] = da == 1 ? db : da;
  }
  Shape a_strides = contiguous_strides(plan.a_padded), b_strides = contiguous_strides(plan.b_padded);
  for (int i = 0; i < nd; ++i) {
    if (plan.a_padded[i] == 1) a_strides[i] = 0;
    if (plan.b_padded[i] == 1) b_strides[i] = 0;
  }
  // Walk from the last dim outwards, dropping size-1 output dims and merging a dim into the run
  // inside it when both operands step through the two dims as through one.
  int64_t dims[kMaxDims], as[kMaxDims], bs[kMaxDims];
  int m = 0;  // entries, innermost first
  for (int i = nd - 1; i >= 0; --i) {
    if (plan.out[i] == 1) continue;
    if (m > 0 && a_strides[i] == as[m - 1] * dims[m - 1] && b_strides[i] == bs[m - 1] * dims[m - 1]) {
      dims[m - 1] *= plan.out[i];
    } else {
      dims[m] = plan.out[i];
      as[m] = a_strides[i];
      bs[m] = b_strides[i];
      ++m;
    }
  }
  BroadcastLayout& layout = plan.layout;
  layout = BroadcastLayout{};
  if (m == 0) {  // every dim is 1: one element
    layout.ndim = 1;
    layout.dims[0] = 1;
  } else {
    layout.ndim = m;
    for (int d = 0; d < m; ++d) {
      layout.dims[d] = dims[m - 1 - d];
      layout.a_strides[d] = as[m - 1 - d];
      layout.b_strides[d] = bs[m - 1 - d];
    }
  }
  return plan;
}

// dx[x_padded] += scale * (full[out] summed over the dims where x_padded is 1 and out is not).
// Adjacent dims of the same kind are grouped; the reduced groups are summed one at a time,
// innermost first, each by sum_axis_forward in its fixed order.
template <class T>
void accumulate_sum_to_shape(T* dx, const T* full, const Shape& out, const Shape& x_padded, T scale) {
  int64_t size[kMaxDims];
  bool reduced[kMaxDims];
  int groups = 0;
  for (int i = 0; i < out.ndim; ++i) {
    if (out[i] == 1) continue;
    const bool r = x_padded[i] == 1;
    if (groups > 0 && reduced[groups - 1] == r) {
      size[groups - 1] *= out[i];
    } else {
      size[groups] = out[i];
      reduced[groups] = r;
      ++groups;
    }
  }
  BasicTensor<T> current;  // holds the partially reduced gradient
  const T* src = full;
  for (;;) {
    int g = -1;
    for (int i = groups - 1; i >= 0; --i)
      if (reduced[i]) {
        g = i;
        break;
      }
    if (g < 0) break;
    int64_t outer = 1, inner = 1;
    for (int i = 0; i < g; ++i) outer *= size[i];
    for (int i = g + 1; i < groups; ++i) inner *= size[i];
    BasicTensor<T> next = BasicTensor<T>::empty(Shape{outer * inner});
    sum_axis_forward(next.data(), src, outer, size[g], inner);
    current = next;
    src = current.data();
    // Remove group g; its neighbours (both kept) merge.
    if (g > 0 && g + 1 < groups) {
      size[g - 1] *= size[g + 1];
      for (int i = g; i + 2 < groups; ++i) {
        size[i] = size[i + 2];
        reduced[i] = reduced[i + 2];
      }
      groups -= 2;
    } else {
      for (int i = g; i + 1 < groups; ++i) {
        size[i] = size[i + 1];
        reduced[i] = reduced[i + 1];
      }
      groups -= 1;
    }
  }
  const int64_t n = x_padded.numel();
  if (scale == T(1)) accumulate(dx, src, n);
  else accumulate_scaled(dx, src, scale, n);
}

// Gradient of one operand: the kernel `write(full)` accumulates d(out)/d(operand) * dout in the
// output's layout; when the operand was broadcast it goes to a zeroed scratch and is then summed
// down to the operand's shape.
template <class T, class WriteFull>
void operand_grad(T* dx, const Shape& out, const Shape& x_padded, const WriteFull& write) {
  if (x_padded.numel() == out.numel()) {
    write(dx);
    return;
  }
  BasicTensor<T> full = BasicTensor<T>::zeros(out);
  write(full.data());
  accumulate_sum_to_shape(dx, full.data(), out, x_padded, T(1));
}

// out = a op b with broadcasting.
// backward: da += sum_broadcast(dout * d(a op b)/da), db likewise (binary_backward_a/b give the
// per-element factors; add/sub gradients are dout itself, summed without a scratch copy).
template <class T>
BasicTensor<T> binary_op(BinaryOp op, const char* name, const BasicTensor<T>& a_in, const BasicTensor<T>& b_in) {
  const BasicTensor<T> a = a_in.contiguous(), b = b_in.contiguous();
  const BroadcastPlan plan = plan_broadcast(name, a.shape(), b.shape());
  BasicTensor<T> out = BasicTensor<T>::empty(plan.out);
  if (out.numel() > 0) binary_forward(op, out.data(), a.data(), b.data(), plan.layout);
  if (needs_grad(a, b)) {
    attach_grad_fn(out, name, {a, b}, [a, b, op, plan](const BasicTensor<T>& dout) {
      const int64_t n = dout.numel();
      if (n == 0) return;
      const T* g = dout.data();
      const bool additive = op == BinaryOp::Add || op == BinaryOp::Sub;
      if (T* da = grad_buffer(a)) {
        if (additive && plan.a_padded.numel() != n) {
          accumulate_sum_to_shape(da, g, plan.out, plan.a_padded, T(1));
        } else {
          operand_grad(da, plan.out, plan.a_padded,
                       [&](T* full) { binary_backward_a(op, full, g, b.data(), plan.layout); });
        }
      }
      if (T* db = grad_buffer(b)) {
        if (additive && plan.b_padded.numel() != n) {
          accumulate_sum_to_shape(db, g, plan.out, plan.b_padded, op == BinaryOp::Sub ? T(-1) : T(1));
        } else {
          operand_grad(db, plan.out, plan.b_padded,
                       [&](T* full) { binary_backward_b(op, full, g, a.data(), b.data(), plan.layout); });
        }
      }
    });
  }
  return out;
}

// y = x op s (scalar_first: y = s op x); the scalar is read as a broadcast operand.
// backward: dx += dout * d(y)/dx through binary_backward_a (x is a) or binary_backward_b (x is b).
template <class T>
BasicTensor<T> scalar_op(BinaryOp op, const char* name, const BasicTensor<T>& x_in, T s, bool scalar_first) {
  const BasicTensor<T> x = x_in.contiguous();
  BasicTensor<T> y = BasicTensor<T>::empty(x.shape());
  const int64_t n = x.numel();
  const BroadcastLayout layout = scalar_first ? flat_layout(n, 0, 1) : flat_layout(n, 1, 0);
  if (scalar_first) binary_forward(op, y.data(), &s, x.data(), layout);
  else binary_forward(op, y.data(), x.data(), &s, layout);
  if (needs_grad(x)) {
    attach_grad_fn(y, name, {x}, [x, s, op, scalar_first, layout](const BasicTensor<T>& dout) {
      T* dx = grad_buffer(x);
      if (!dx) return;
      const T value = s;
      if (scalar_first) binary_backward_b(op, dx, dout.data(), &value, x.data(), layout);
      else binary_backward_a(op, dx, dout.data(), &value, layout);
    });
  }
  return y;
}

// ---------------------------------------------------------------------------------------------
// Unary ops: y = f(x), backward dx += dy * f'(saved). `forward(y, x, n)`, `backward(dx, dy, s, n)`.

// What backward reads: the input x, or the output y (detached: a node must not own its output).
enum class Saved { Input, Output };

template <Saved kSaved, class T, class Forward, class Backward>
BasicTensor<T> unary_op(const char* name, const BasicTensor<T>& x_in, Forward forward, Backward backward) {
  const BasicTensor<T> x = x_in.contiguous();
  BasicTensor<T> y = BasicTensor<T>::empty(x.shape());
  forward(y.data(), x.data(), x.numel());
  if (needs_grad(x)) {
    const BasicTensor<T> saved = kSaved == Saved::Input ? x : y.detach();
    attach_grad_fn(y, name, {x}, [x, saved, backward](const BasicTensor<T>& dy) {
      if (T* dx = grad_buffer(x)) backward(dx, dy.data(), saved.data(), x.numel());
    });
  }
  return y;
}

// --- plain-loop kernels, all [n] ---

// y = x^2   |   dx += 2 x dy
template <class T>
void square_forward(T* y, const T* x, int64_t n) {
  binary_forward(BinaryOp::Mul, y, x, x, flat_layout(n, 1, 1));
}
template <class T>
void square_backward(T* dx, const T* dy, const T* x, int64_t n) {
  for_each_element(n, [=](int64_t i) { dx[i] += T(2) * x[i] * dy[i]; });
}

// y = sqrt(x)   |   dx += dy / (2 y)
template <class T>
void sqrt_forward(T* y, const T* x, int64_t n) {
  for_each_element(n, [=](int64_t i) { y[i] = std::sqrt(x[i]); });
}
template <class T>
void sqrt_backward(T* dx, const T* dy, const T* y, int64_t n) {
  for_each_element(n, [=](int64_t i) { dx[i] += dy[i] / (T(2) * y[i]); });
}

// y = ln x   |   dx += dy / x
template <class T>
void log_forward(T* y, const T* x, int64_t n) {
  for_each_element(n, [=](int64_t i) { y[i] = std::log(x[i]); });
}
template <class T>
void log_backward(T* dx, const T* dy, const T* x, int64_t n) {
  for_each_element(n, [=](int64_t i) { dx[i] += dy[i] / x[i]; });
}

// y = |x|   |   dx += dy * sign(x), sign(0) = 0
template <class T>
void abs_forward(T* y, const T* x, int64_t n) {
  for_each_element(n, [=](int64_t i) { y[i] = std::fabs(x[i]); });
}
template <class T>
void abs_backward(T* dx, const T* dy, const T* x, int64_t n) {
  for_each_element(n, [=](int64_t i) { dx[i] += dy[i] * (T(x[i] > T(0)) - T(x[i] < T(0))); });
}

// y = min(max(x, lo), hi) (NaN passes through)   |   dx += dy * [lo <= x <= hi]
template <class T>
void clamp_forward(T* y, const T* x, T lo, T hi, int64_t n) {
  for_each_element(n, [=](int64_t i) {
    const T v = x[i] < lo ? lo : x[i];
    y[i] = v > hi ? hi : v;
  });
}
template <class T>
void clamp_backward(T* dx, const T* dy, const T* x, T lo, T hi, int64_t n) {
  for_each_element(n, [=](int64_t i) {
    if (x[i] >= lo && x[i] <= hi) dx[i] += dy[i];
  });
}

// y = x^p   |   dx += dy * p x^(p-1)  (nothing for p == 0)
template <class T>
void pow_forward(T* y, const T* x, T p, int64_t n) {
  if (p == T(2)) {
    square_forward(y, x, n);
    return;
  }
  for_each_element(n, [=](int64_t i) { y[i] = std::pow(x[i], p); });
}
template <class T>
void pow_backward(T* dx, const T* dy, const T* x, T p, int64_t n) {
  if (p == T(0)) return;
  if (p == T(2)) {
    square_backward(dx, dy, x, n);
    return;
  }
  for_each_element(n, [=](int64_t i) { dx[i] += dy[i] * p * std::pow(x[i], p - T(1)); });
}

// y = sin x   |   dx += dy cos x
template <class T>
void sin_forward(T* y, const T* x, int64_t n) {
  for_each_element(n, [=](int64_t i) { y[i] = std::sin(x[i]); });
}
template <class T>
void sin_backward(T* dx, const T* dy, const T* x, int64_t n) {
  for_each_element(n, [=](int64_t i) { dx[i] += dy[i] * std::cos(x[i]); });
}

// y = cos x   |   dx -= dy sin x
template <class T>
void cos_forward(T* y, const T* x, int64_t n) {
  for_each_element(n, [=](int64_t i) { y[i] = std::cos(x[i]); });
}
template <class T>
void cos_backward(T* dx, const T* dy, const T* x, int64_t n) {
  for_each_element(n, [=](int64_t i) { dx[i] -= dy[i] * std::sin(x[i]); });
}

}  // namespace

Shape broadcast_shapes(const char* op, const Shape& a, const Shape& b) { return plan_broadcast(op, a, b).out; }

// --- binary ---
template <class T>
BasicTensor<T> add(const BasicTensor<T>& a, const BasicTensor<T>& b) {
  return binary_op(BinaryOp::Add, "add", a, b);
}
template <class T>
BasicTensor<T> sub(const BasicTensor<T>& a, const BasicTensor<T>& b) {
  return binary_op(BinaryOp::Sub, "sub", a, b);
}
template <class T>
BasicTensor<T> mul(const BasicTensor<T>& a, const BasicTensor<T>& b) {
  return binary_op(BinaryOp::Mul, "mul", a, b);
}
template <class T>
BasicTensor<T> div(const BasicTensor<T>& a, const BasicTensor<T>& b) {
  return binary_op(BinaryOp::Div, "div", a, b);
}

// --- scalar ---
template <class T>
BasicTensor<T> add_scalar(const BasicTensor<T>& x, std::type_identity_t<T> s) {
  return scalar_op<T>(BinaryOp::Add, "add_scalar", x, s, false);
}
template <class T>
BasicTensor<T> sub_scalar(const BasicTensor<T>& x, std::type_identity_t<T> s) {
  return scalar_op<T>(BinaryOp::Sub, "sub_scalar", x, s, false);
}
template <class T>
BasicTensor<T> rsub_scalar(std::type_identity_t<T> s, const BasicTensor<T>& x) {
  return scalar_op<T>(BinaryOp::Sub, "rsub_scalar", x, s, true);
}
template <class T>
BasicTensor<T> mul_scalar(const BasicTensor<T>& x, std::type_identity_t<T> s) {
  return scalar_op<T>(BinaryOp::Mul, "mul_scalar", x, s, false);
}
template <class T>
BasicTensor<T> div_scalar(const BasicTensor<T>& x, std::type_identity_t<T> s) {
  return scalar_op<T>(BinaryOp::Div, "div_scalar", x, s, false);
}
template <class T>
BasicTensor<T> rdiv_scalar(std::type_identity_t<T> s, const BasicTensor<T>& x) {
  return scalar_op<T>(BinaryOp::Div, "rdiv_scalar", x, s, true);
}
template <class T>
BasicTensor<T> neg(const BasicTensor<T>& x) {
  return scalar_op<T>(BinaryOp::Mul, "neg", x, T(-1), false);
}

template <class T>
BasicTensor<T> pow_scalar(const BasicTensor<T>& x_in, std::type_identity_t<T> p) {
  const BasicTensor<T> x = x_in.contiguous();
  BasicTensor<T> y = BasicTensor<T>::empty(x.shape());
  pow_forward(y.data(), x.data(), p, x.numel());
  if (needs_grad(x)) {
    attach_grad_fn(y, "pow_scalar", {x}, [x, p](const BasicTensor<T>& dy) {
      if (T* dx = grad_buffer(x)) pow_backward(dx, dy.data(), x.data(), p, x.numel());
    });
  }
  return y;
}

template <class T>
BasicTensor<T> clamp(const BasicTensor<T>& x_in, std::type_identity_t<T> lo, std::type_identity_t<T> hi) {
  const BasicTensor<T> x = x_in.contiguous();
  BasicTensor<T> y = BasicTensor<T>::empty(x.shape());
  clamp_forward(y.data(), x.data(), lo, hi, x.numel());
  if (needs_grad(x)) {
    attach_grad_fn(y, "clamp", {x}, [x, lo, hi](const BasicTensor<T>& dy) {
      if (T* dx = grad_buffer(x)) clamp_backward(dx, dy.data(), x.data(), lo, hi, x.numel());
    });
  }
  return y;
}

// --- unary math ---
template <class T>
BasicTensor<T> square(const BasicTensor<T>& x) {
  return unary_op<Saved::Input>("square", x, square_forward<T>, square_backward<T>);
}
template <class T>
BasicTensor<T> sqrt(const BasicTensor<T>& x) {
  return unary_op<Saved::Output>("sqrt", x, sqrt_forward<T>, sqrt_backward<T>);
}
template <class T>
BasicTensor<T> exp(const BasicTensor<T>& x) {
  return unary_op<Saved::Output>("exp", x, exp_forward<T>, exp_backward<T>);
}
template <class T>
BasicTensor<T> log(const BasicTensor<T>& x) {
  return unary_op<Saved::Input>("log", x, log_forward<T>, log_backward<T>);
}
template <class T>
BasicTensor<T> abs(const BasicTensor<T>& x) {
  return unary_op<Saved::Input>("abs", x, abs_forward<T>, abs_backward<T>);
}
template <class T>
BasicTensor<T> sin(const BasicTensor<T>& x) {
  return unary_op<Saved::Input>("sin", x, sin_forward<T>, sin_backward<T>);
}
template <class T>
BasicTensor<T> cos(const BasicTensor<T>& x) {
  return unary_op<Saved::Input>("cos", x, cos_forward<T>, cos_backward<T>);
}

// --- activations ---
template <class T>
BasicTensor<T> relu(const BasicTensor<T>& x) {
  return unary_op<Saved::Input>("relu", x, relu_forward<T>, relu_backward<T>);
}
template <class T>
BasicTensor<T> gelu(const BasicTensor<T>& x) {
  return unary_op<Saved::Input>("gelu", x, gelu_forward<T>, gelu_backward<T>);
}
template <class T>
BasicTensor<T> silu(const BasicTensor<T>& x) {
  return unary_op<Saved::Input>("silu", x, silu_forward<T>, silu_backward<T>);
}
template <class T>
BasicTensor<T> tanh(const BasicTensor<T>& x) {
  return unary_op<Saved::Output>("tanh", x, tanh_forward<T>, tanh_backward<T>);
}
template <class T>
BasicTensor<T> sigmoid(const BasicTensor<T>& x) {
  return unary_op<Saved::Output>("sigmoid", x, sigmoid_forward<T>, sigmoid_backward<T>);
}

#define MF_INSTANTIATE_ELEMENTWISE_OPS(T)                                                        \
  template BasicTensor<T> add<T>(const BasicTensor<T>&, const BasicTensor<T>&);                  \
  template BasicTensor<T> sub<T>(const BasicTensor<T>&, const BasicTensor<T>&);                  \
  template BasicTensor<T> mul<T>(const BasicTensor<T>&, const BasicTensor<T>&);                  \
  template BasicTensor<T> div<T>(const BasicTensor<T>&, const BasicTensor<T>&);                  \
  template BasicTensor<T> add_scalar<T>(const BasicTensor<T>&, T);                               \
  template BasicTensor<T> sub_scalar<T>(const BasicTensor<T>&, T);                               \
  template BasicTensor<T> rsub_scalar<T>(T, const BasicTensor<T>&);                              \
  template BasicTensor<T> mul_scalar<T>(const BasicTensor<T>&, T);                               \
  template BasicTensor<T> div_scalar<T>(const BasicTensor<T>&, T);                               \
  template BasicTensor<T> rdiv_scalar<T>(T, const BasicTensor<T>&);                              \
  template BasicTensor<T> pow_scalar<T>(const BasicTensor<T>&, T);                               \
  template BasicTensor<T> neg<T>(const BasicTensor<T>&);                                         \
  template BasicTensor<T> square<T>(const BasicTensor<T>&);                                      \
  template BasicTensor<T> sqrt<T>(const BasicTensor<T>&);                                        \
  template BasicTensor<T> exp<T>(const BasicTensor<T>&);                                         \
  template BasicTensor<T> log<T>(const BasicTensor<T>&);                                         \
  template BasicTensor<T> abs<T>(const BasicTensor<T>&);                                         \
  template BasicTensor<T> clamp<T>(const BasicTensor<T>&, T, T);                                 \
  template BasicTensor<T> sin<T>(const BasicTensor<T>&);                                         \
  template BasicTensor<T> cos<T>(const BasicTensor<T>&);                                         \
  template BasicTensor<T> relu<T>(const BasicTensor<T>&);                                        \
  template BasicTensor<T> gelu<T>(const BasicTensor<T>&);                                        \
  template BasicTensor<T> silu<T>(const BasicTensor<T>&);                                        \
  template BasicTensor<T> tanh<T>(const BasicTensor<T>&);                                        \
  template BasicTensor<T> sigmoid<T>(const BasicTensor<T>&);

MF_INSTANTIATE_ELEMENTWISE_OPS(float)
MF_INSTANTIATE_ELEMENTWISE_OPS(double)
#undef MF_INSTANTIATE_ELEMENTWISE_OPS

}  // namespace mf
