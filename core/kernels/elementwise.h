// Elementwise, activation and reduction kernels: pure functions over raw row-major buffers and
// explicit sizes/strides. They know nothing of tensors or the tape; the ops in
// core/ops/{elementwise,reduce,loss}.cpp call them, and so do tests and benchmarks.
//
// Every kernel is a template over T, explicitly instantiated for float and double in
// core/kernels/elementwise_dispatch.cpp:
//   float   runs the SIMD bodies in core/kernels/isa_elementwise.cpp for active_isa() (scalar,
//           AVX2 or AVX-512), on the OpenMP pool above worth_parallel(n), in work items of a fixed
//           size. Every element goes through the same vector code wherever it sits in a range (the
//           last partial vector is computed in a padded copy), and sums use a fixed blocking, so
//           results are bit-identical for any thread count. Different ISA levels agree to a few
//           ulp (FMA, lane width), exactly for single-rounding ops (add/sub/mul/div forward).
//   double  runs plain scalar loops over <cmath> (std::erf, std::tanh, ...): the path gradient
//           checks use, and the accuracy reference for the float kernels.
// Backward kernels accumulate (dx += ...); zeroing is the caller's job. An output may alias an
// input of the same layout (y == x).
//
// Not here: shapes and broadcasting rules (core/ops/elementwise.cpp builds the BroadcastLayout),
// ops without a SIMD body (sqrt, log, sin, cumsum, losses: plain loops beside their op).
//
// This header only declares (no inline code, no template bodies), so isa_elementwise.cpp may
// include it for the kernel-table type without breaking cmake/MultiIsa.cmake's rule.
#pragma once
#include <cstdint>

namespace mf {

enum class BinaryOp : int { Add = 0, Sub = 1, Mul = 2, Div = 3 };

constexpr int kBroadcastMaxDims = 6;

// Iteration space of a broadcast binary op, after dropping size-1 output dims and merging
// adjacent dims that are contiguous for both operands (done by plan_broadcast in the ops).
// out is contiguous [dims[0], ..., dims[ndim-1]] (row-major); element (i_0, ..., i_{ndim-1})
// reads a[sum_d i_d * a_strides[d]] and b[sum_d i_d * b_strides[d]]. Strides are in elements,
// 0 on broadcast dims; the last dim's strides are 0 or 1.
// Plain aggregate (no member initialisers: no inline code in this header); value-initialise it.
struct BroadcastLayout {
  int ndim;                              // 1..kBroadcastMaxDims
  int64_t dims[kBroadcastMaxDims];       // output dims
  int64_t a_strides[kBroadcastMaxDims];
  int64_t b_strides[kBroadcastMaxDims];
};

// The layout of a flat loop over n elements: a read with step a_step (0 or 1), b with b_step.
BroadcastLayout flat_layout(int64_t n, int64_t a_step, int64_t b_step);

// --- binary ops with broadcasting ---
// out = a op b over the layout.
template <class T>
void binary_forward(BinaryOp op, T* out, const T* a, const T* b, const BroadcastLayout& layout);
// da += dout * d(a op b)/da, where da is laid out like out (numel(out) elements):
//   add, sub: dout;   mul: dout * b;   div: dout / b.
template <class T>
void binary_backward_a(BinaryOp op, T* da, const T* dout, const T* b, const BroadcastLayout& layout);
// db += dout * d(a op b)/db, db laid out like out:
//   add: dout;   sub: -dout;   mul: dout * a;   div: -dout * a / b^2.
template <class T>
void binary_backward_b(BinaryOp op, T* db, const T* dout, const T* a, const T* b,
                       const BroadcastLayout& layout);

// dx[n] += g[n]
template <class T>
void accumulate(T* dx, const T* g, int64_t n);
// dx[n] += g[n] * scale
template <class T>
void accumulate_scaled(T* dx, const T* g, T scale, int64_t n);

// --- activations; all [n] ---
// y = max(x, 0)   |   dx += dy * [x > 0]
template <class T> void relu_forward(T* y, const T* x, int64_t n);
template <class T> void relu_backward(T* dx, const T* dy, const T* x, int64_t n);
// y = x Phi(x), Phi(x) = (1 + erf(x / sqrt2)) / 2 (PyTorch nn.GELU(), erf form)
// dx += dy * (Phi(x) + x phi(x)), phi(x) = exp(-x^2/2) / sqrt(2 pi)
template <class T> void gelu_forward(T* y, const T* x, int64_t n);
template <class T> void gelu_backward(T* dx, const T* dy, const T* x, int64_t n);
// y = x sigmoid(x)   |   dx += dy * s (1 + x (1 - s)), s = sigmoid(x)
template <class T> void silu_forward(T* y, const T* x, int64_t n);
template <class T> void silu_backward(T* dx, const T* dy, const T* x, int64_t n);
// y = tanh(x)   |   dx += dy * (1 - y^2)   (backward reads the saved output y)
template <class T> void tanh_forward(T* y, const T* x, int64_t n);
template <class T> void tanh_backward(T* dx, const T* dy, const T* y, int64_t n);
// y = 1 / (1 + exp(-x))   |   dx += dy * y (1 - y)   (reads the saved output y)
template <class T> void sigmoid_forward(T* y, const T* x, int64_t n);
template <class T> void sigmoid_backward(T* dx, const T* dy, const T* y, int64_t n);
// y = exp(x)   |   dx += dy * y   (reads the saved output y)
template <class T> void exp_forward(T* y, const T* x, int64_t n);
template <class T> void exp_backward(T* dx, const T* dy, const T* y, int64_t n);
// y = erf(x) (the erf inside gelu; float max abs error is stated and tested)
template <class T> void erf_forward(T* y, const T* x, int64_t n);

// --- reductions ---
// Sum of x[n]. float: blocks of kSumBlock elements, each summed by the ISA's fixed tree, the
// block partials added left to right (so the value depends on n and the ISA level only).
// double: one left-to-right loop.
template <class T>
T sum_contiguous(const T* x, int64_t n);
// out[outer, inner] = sum_k x[outer, len, inner] (k ascending; for inner == 1 each row is summed
// as in sum_contiguous).
template <class T>
void sum_axis_forward(T* out, const T* x, int64_t outer, int64_t len, int64_t inner);

// --- one ISA level's SIMD bodies (isa_elementwise.cpp); float only, single-threaded ---
// Steps are 0 (broadcast one value) or 1 (contiguous).
struct ElementwiseIsaKernels {
  void (*binary_forward)(BinaryOp op, float* out, const float* a, int64_t a_step, const float* b,
                         int64_t b_step, int64_t n);
  void (*binary_backward_a)(BinaryOp op, float* da, const float* dout, const float* b, int64_t b_step,
                            int64_t n);
  void (*binary_backward_b)(BinaryOp op, float* db, const float* dout, const float* a, int64_t a_step,
                            const float* b, int64_t b_step, int64_t n);
  void (*relu_forward)(float* y, const float* x, int64_t n);
  void (*relu_backward)(float* dx, const float* dy, const float* x, int64_t n);
  void (*gelu_forward)(float* y, const float* x, int64_t n);
  void (*gelu_backward)(float* dx, const float* dy, const float* x, int64_t n);
  void (*silu_forward)(float* y, const float* x, int64_t n);
  void (*silu_backward)(float* dx, const float* dy, const float* x, int64_t n);
  void (*tanh_forward)(float* y, const float* x, int64_t n);
  void (*tanh_backward)(float* dx, const float* dy, const float* y, int64_t n);
  void (*sigmoid_forward)(float* y, const float* x, int64_t n);
  void (*sigmoid_backward)(float* dx, const float* dy, const float* y, int64_t n);
  void (*exp_forward)(float* y, const float* x, int64_t n);
  void (*erf_forward)(float* y, const float* x, int64_t n);
  // sum of x[n] by a fixed tree (4 vector accumulators, then lanes, then the scalar tail)
  float (*sum)(const float* x, int64_t n);
  // out[c] = sum_r x[r * ld + c] for c < cols, r ascending from 0 to rows-1
  void (*sum_columns)(float* out, const float* x, int64_t rows, int64_t cols, int64_t ld);
};

namespace isa_scalar { extern const ElementwiseIsaKernels kElementwiseKernels; }
namespace isa_avx2 { extern const ElementwiseIsaKernels kElementwiseKernels; }
namespace isa_avx512 { extern const ElementwiseIsaKernels kElementwiseKernels; }
// The table of active_isa(), looked up on every call (single-threaded bodies, no OpenMP region).
const ElementwiseIsaKernels& elementwise_isa_kernels();

}  // namespace mf
