// Elementwise ops with autograd: binary ops with NumPy/PyTorch broadcasting (add, sub, mul, div and
// the operators + - * /), scalar ops, unary math and the activations. Forward, backward and the
// autograd glue of each op sit together in core/ops/elementwise.cpp; the float SIMD kernels they
// call are in core/kernels/elementwise.h.
//
// Broadcasting (NumPy rules): shapes are aligned at their last dims, a missing leading dim counts as
// 1, each pair of dims must be equal or one of them 1, and the output takes the larger. A 0-dim
// tensor broadcasts against anything. Backward sums each input's gradient over its broadcast dims
// (innermost reduced group first, each sum in a fixed order), so it is deterministic.
//
// All ops are templates over T = float (SIMD kernels) and double (scalar loops, for gradient
// checks), explicitly instantiated for both. Inputs may be views (they are made contiguous).
// Not here: reductions (core/ops/reduce.h), losses (core/ops/loss.h), matmul.
#pragma once
#include <type_traits>

#include "core/shape.h"
#include "core/tensor.h"

namespace mf {

// The broadcast shape of a and b; throws ShapeError naming `op` and both shapes if they do not
// broadcast.
Shape broadcast_shapes(const char* op, const Shape& a, const Shape& b);

// --- binary ops with broadcasting ---
template <class T> BasicTensor<T> add(const BasicTensor<T>& a, const BasicTensor<T>& b);  // a + b
template <class T> BasicTensor<T> sub(const BasicTensor<T>& a, const BasicTensor<T>& b);  // a - b
template <class T> BasicTensor<T> mul(const BasicTensor<T>& a, const BasicTensor<T>& b);  // a * b
template <class T> BasicTensor<T> div(const BasicTensor<T>& a, const BasicTensor<T>& b);  // a / b

// --- a tensor and a scalar (the scalar gets no gradient) ---
template <class T> BasicTensor<T> add_scalar(const BasicTensor<T>& x, std::type_identity_t<T> s);   // x + s
template <class T> BasicTensor<T> sub_scalar(const BasicTensor<T>& x, std::type_identity_t<T> s);   // x - s
template <class T> BasicTensor<T> rsub_scalar(std::type_identity_t<T> s, const BasicTensor<T>& x);  // s - x
template <class T> BasicTensor<T> mul_scalar(const BasicTensor<T>& x, std::type_identity_t<T> s);   // x * s
template <class T> BasicTensor<T> div_scalar(const BasicTensor<T>& x, std::type_identity_t<T> s);   // x / s
template <class T> BasicTensor<T> rdiv_scalar(std::type_identity_t<T> s, const BasicTensor<T>& x);  // s / x
// x^p; d/dx = p x^(p-1) (0 for p == 0). Negative x with non-integer p gives NaN, as in PyTorch.
template <class T> BasicTensor<T> pow_scalar(const BasicTensor<T>& x, std::type_identity_t<T> p);
template <class T> BasicTensor<T> neg(const BasicTensor<T>& x);  // -x

// --- unary math ---
template <class T> BasicTensor<T> square(const BasicTensor<T>& x);  // x^2
template <class T> BasicTensor<T> sqrt(const BasicTensor<T>& x);    // sqrt(x); d/dx = 1 / (2 sqrt x)
template <class T> BasicTensor<T> exp(const BasicTensor<T>& x);     // e^x
template <class T> BasicTensor<T> log(const BasicTensor<T>& x);     // ln x; d/dx = 1/x
template <class T> BasicTensor<T> abs(const BasicTensor<T>& x);     // |x|; d/dx = sign(x), 0 at 0
// min(max(x, lo), hi) (hi wins when lo > hi, as in PyTorch); d/dx = 1 where lo <= x <= hi, else 0.
template <class T>
BasicTensor<T> clamp(const BasicTensor<T>& x, std::type_identity_t<T> lo, std::type_identity_t<T> hi);
template <class T> BasicTensor<T> sin(const BasicTensor<T>& x);
template <class T> BasicTensor<T> cos(const BasicTensor<T>& x);

// --- activations ---
template <class T> BasicTensor<T> relu(const BasicTensor<T>& x);     // max(x, 0); d/dx = [x > 0]
template <class T> BasicTensor<T> gelu(const BasicTensor<T>& x);     // x (1 + erf(x/sqrt2)) / 2 (nn.GELU())
template <class T> BasicTensor<T> silu(const BasicTensor<T>& x);     // x sigmoid(x)
template <class T> BasicTensor<T> tanh(const BasicTensor<T>& x);
template <class T> BasicTensor<T> sigmoid(const BasicTensor<T>& x);  // 1 / (1 + e^-x)

// --- operators (floating-point tensors only) ---
template <class T> requires std::is_floating_point_v<T>
BasicTensor<T> operator+(const BasicTensor<T>& a, const BasicTensor<T>& b) { return add(a, b); }
template <class T> requires std::is_floating_point_v<T>
BasicTensor<T> operator-(const BasicTensor<T>& a, const BasicTensor<T>& b) { return sub(a, b); }
template <class T> requires std::is_floating_point_v<T>
BasicTensor<T> operator*(const BasicTensor<T>& a, const BasicTensor<T>& b) { return mul(a, b); }
template <class T> requires std::is_floating_point_v<T>
BasicTensor<T> operator/(const BasicTensor<T>& a, const BasicTensor<T>& b) { return div(a, b); }
template <class T> requires std::is_floating_point_v<T>
BasicTensor<T> operator-(const BasicTensor<T>& x) { return neg(x); }

template <class T> requires std::is_floating_point_v<T>
BasicTensor<T> operator+(const BasicTensor<T>& x, std::type_identity_t<T> s) { return add_scalar(x, s); }
template <class T> requires std::is_floating_point_v<T>
BasicTensor<T> operator+(std::type_identity_t<T> s, const BasicTensor<T>& x) { return add_scalar(x, s); }
template <class T> requires std::is_floating_point_v<T>
BasicTensor<T> operator-(const BasicTensor<T>& x, std::type_identity_t<T> s) { return sub_scalar(x, s); }
template <class T> requires std::is_floating_point_v<T>
BasicTensor<T> operator-(std::type_identity_t<T> s, const BasicTensor<T>& x) { return rsub_scalar(s, x); }
template <class T> requires std::is_floating_point_v<T>
BasicTensor<T> operator*(const BasicTensor<T>& x, std::type_identity_t<T> s) { return mul_scalar(x, s); }
template <class T> requires std::is_floating_point_v<T>
BasicTensor<T> operator*(std::type_identity_t<T> s, const BasicTensor<T>& x) { return mul_scalar(x, s); }
template <class T> requires std::is_floating_point_v<T>
BasicTensor<T> operator/(const BasicTensor<T>& x, std::type_identity_t<T> s) { return div_scalar(x, s); }
template <class T> requires std::is_floating_point_v<T>
BasicTensor<T> operator/(std::type_identity_t<T> s, const BasicTensor<T>& x) { return rdiv_scalar(s, x); }

}  // namespace mf
