// The kernels of core/kernels/elementwise.h: float runs the SIMD table of active_isa() over work
// items of a fixed size (chosen here, never from the thread count) on the OpenMP pool; double
// runs the plain scalar loops below (the gradient-check path and the accuracy reference).
#include "core/kernels/elementwise.h"

#include <algorithm>
#include <cmath>
#include <type_traits>

#include "core/kernels/isa.h"
#include "core/parallel.h"

namespace mf {

const ElementwiseIsaKernels& elementwise_isa_kernels() {
  return per_isa(active_isa(), isa_scalar::kElementwiseKernels, isa_avx2::kElementwiseKernels, isa_avx512::kElementwiseKernels);
}

namespace {

constexpr int64_t kChunk = 8192;           // elements per work item of a flat loop (multiple of 16)
constexpr int64_t kSumBlock = 4096;        // elements per partial sum in sum_contiguous<float>
constexpr int64_t kPartialsPerGroup = 64;  // block partials computed in parallel, then folded
constexpr int64_t kColumnChunk = 1024;     // columns per work item of sum_axis_forward, inner > 1

// body(item) for item in [0, items): on the pool when `work` elements are worth it.
template <class F>
void for_each_item(int64_t items, int64_t work, const F& body) {
  if (items > 1 && worth_parallel(work)) {
    parallel_for(items, true, [&](int64_t it) { body(it); });
  } else {
    for (int64_t it = 0; it < items; ++it) body(it);
  }
}

// body(begin, len) over [0, n) in chunks of kChunk.
template <class F>
void for_each_chunk(int64_t n, const F& body) {
  const int64_t items = (n + kChunk - 1) / kChunk;
  for_each_item(items, n, [&](int64_t it) {
    const int64_t begin = it * kChunk;
    body(begin, std::min(kChunk, n - begin));
  });
}

// body(out_offset, a_offset, a_step, b_offset, b_step, len) over every run of the layout's last
// dim, split into chunks of kChunk.
template <class F>
void for_each_broadcast_run(const BroadcastLayout& layout, const F& body) {
  const int nd = layout.ndim;
  const int64_t inner = layout.dims[nd - 1];
  int64_t rows = 1;
  for (int d = 0; d < nd - 1; ++d) rows *= layout.dims[d];
  if (rows == 0 || inner == 0) return;
  const int64_t a_step = layout.a_strides[nd - 1], b_step = layout.b_strides[nd - 1];
  const int64_t chunks_per_row = (inner + kChunk - 1) / kChunk;
  for_each_item(rows * chunks_per_row, rows * inner, [&](int64_t it) {
    const int64_t row = it / chunks_per_row;
    const int64_t begin = (it % chunks_per_row) * kChunk;
    int64_t a_off = begin * a_step, b_off = begin * b_step, rest = row;
    for (int d = nd - 2; d >= 0; --d) {
      const int64_t idx = rest % layout.dims[d];
      rest /= layout.dims[d];
      a_off += idx * layout.a_strides[d];
      b_off += idx * layout.b_strides[d];
    }
    body(row * inner + begin, a_off, a_step, b_off, b_step, std::min(kChunk, inner - begin));
  });
}

template <class T>
const T* offset_or_null(const T* p, int64_t off) {
  return p ? p + off : nullptr;
}

// --- double (reference) bodies over one run; steps 0 or 1 ---

template <class T>
void binary_forward_run(BinaryOp op, T* out, const T* a, int64_t as, const T* b, int64_t bs, int64_t n) {
  switch (op) {
    case BinaryOp::Add: for (int64_t i = 0; i < n; ++i) out[i] = a[i * as] + b[i * bs]; return;
    case BinaryOp::Sub: for (int64_t i = 0; i < n; ++i) out[i] = a[i * as] - b[i * bs]; return;
    case BinaryOp::Mul: for (int64_t i = 0; i < n; ++i) out[i] = a[i * as] * b[i * bs]; return;
    case BinaryOp::Div: for (int64_t i = 0; i < n; ++i) out[i] = a[i * as] / b[i * bs]; return;
  }
}
template <class T>
void binary_backward_a_run(BinaryOp op, T* da, const T* g, const T* b, int64_t bs, int64_t n) {
  switch (op) {
    case BinaryOp::Add:
    case BinaryOp::Sub: for (int64_t i = 0; i < n; ++i) da[i] += g[i]; return;
    case BinaryOp::Mul: for (int64_t i = 0; i < n; ++i) da[i] += g[i] * b[i * bs]; return;
    case BinaryOp::Div: for (int64_t i = 0; i < n; ++i) da[i] += g[i] / b[i * bs]; return;
  }
}
template <class T>
void binary_backward_b_run(BinaryOp op, T* db, const T* g, const T* a, int64_t as, const T* b, int64_t bs,
                           int64_t n) {
  switch (op) {
    case BinaryOp::Add: for (int64_t i = 0; i < n; ++i) db[i] += g[i]; return;
    case BinaryOp::Sub: for (int64_t i = 0; i < n; ++i) db[i] -= g[i]; return;
    case BinaryOp::Mul: for (int64_t i = 0; i < n; ++i) db[i] += g[i] * a[i * as]; return;
    case BinaryOp::Div:
      for (int64_t i = 0; i < n; ++i) db[i] -= g[i] * a[i * as] / (b[i * bs] * b[i * bs]);
      return;
  }
}

using IsaUnary = void (*)(float*, const float*, int64_t);
using IsaUnaryBackward = void (*)(float*, const float*, const float*, int64_t);

// y = f(x) through one table entry, chunked.
void run_isa_unary(IsaUnary ElementwiseIsaKernels::*entry, float* y, const float* x, int64_t n) {
  const IsaUnary fn = elementwise_isa_kernels().*entry;
  for_each_chunk(n, [&](int64_t begin, int64_t len) { fn(y + begin, x + begin, len); });
}
// dx += dy * f'(saved) through one table entry, chunked.
void run_isa_unary_backward(IsaUnaryBackward ElementwiseIsaKernels::*entry, float* dx, const float* dy,
                            const float* saved, int64_t n) {
  const IsaUnaryBackward fn = elementwise_isa_kernels().*entry;
  for_each_chunk(n, [&](int64_t begin, int64_t len) { fn(dx + begin, dy + begin, saved + begin, len); });
}

// y[i] = f(x[i]) for the double path.
template <class T, class F>
void map_scalar(T* y, const T* x, int64_t n, F f) {
  for_each_chunk(n, [&](int64_t begin, int64_t len) {
    for (int64_t i = begin; i < begin + len; ++i) y[i] = f(x[i]);
  });
}
// dx[i] += dy[i] * f(saved[i]) for the double path.
template <class T, class F>
void map_scalar_backward(T* dx, const T* dy, const T* saved, int64_t n, F f) {
  for_each_chunk(n, [&](int64_t begin, int64_t len) {
    for (int64_t i = begin; i < begin + len; ++i) dx[i] += dy[i] * f(saved[i]);
  });
}

template <class T>
constexpr bool kIsFloat = std::is_same_v<T, float>;

constexpr double kInvSqrt2 = 0.70710678118654752440;
constexpr double kInvSqrt2Pi = 0.39894228040143267794;

}  // namespace

BroadcastLayout flat_layout(int64_t n, int64_t a_step, int64_t b_step) {
  BroadcastLayout layout{};
  layout.ndim = 1;
  layout.dims[0] = n;
  layout.a_strides[0] = a_step;
  layout.b_strides[0] = b_step;
  return layout;
}

// ---------------------------------------------------------------------------------------------
// Binary ops.

template <class T>
void binary_forward(BinaryOp op, T* out, const T* a, const T* b, const BroadcastLayout& layout) {
  if constexpr (kIsFloat<T>) {
    const auto fn = elementwise_isa_kernels().binary_forward;
    for_each_broadcast_run(layout, [&](int64_t o, int64_t ao, int64_t as, int64_t bo, int64_t bs, int64_t len) {
      fn(op, out + o, a + ao, as, b + bo, bs, len);
    });
  } else {
    for_each_broadcast_run(layout, [&](int64_t o, int64_t ao, int64_t as, int64_t bo, int64_t bs, int64_t len) {
      binary_forward_run(op, out + o, a + ao, as, b + bo, bs, len);
    });
  }
}

template <class T>
void binary_backward_a(BinaryOp op, T* da, const T* dout, const T* b, const BroadcastLayout& layout) {
  if constexpr (kIsFloat<T>) {
    const auto fn = elementwise_isa_kernels().binary_backward_a;
    for_each_broadcast_run(layout, [&](int64_t o, int64_t, int64_t, int64_t bo, int64_t bs, int64_t len) {
      fn(op, da + o, dout + o, offset_or_null(b, bo), bs, len);
    });
  } else {
    for_each_broadcast_run(layout, [&](int64_t o, int64_t, int64_t, int64_t bo, int64_t bs, int64_t len) {
      binary_backward_a_run(op, da + o, dout + o, offset_or_null(b, bo), bs, len);
    });
  }
}

template <class T>
void binary_backward_b(BinaryOp op, T* db, const T* dout, const T* a, const T* b, const BroadcastLayout& layout) {
  if constexpr (kIsFloat<T>) {
    const auto fn = elementwise_isa_kernels().binary_backward_b;
    for_each_broadcast_run(layout, [&](int64_t o, int64_t ao, int64_t as, int64_t bo, int64_t bs, int64_t len) {
      fn(op, db + o, dout + o, offset_or_null(a, ao), as, offset_or_null(b, bo), bs, len);
    });
  } else {
    for_each_broadcast_run(layout, [&](int64_t o, int64_t ao, int64_t as, int64_t bo, int64_t bs, int64_t len) {
      binary_backward_b_run(op, db + o, dout + o, offset_or_null(a, ao), as, offset_or_null(b, bo), bs, len);
    });
  }
}

template <class T>
void accumulate(T* dx, const T* g, int64_t n) {
  binary_backward_a(BinaryOp::Add, dx, g, static_cast<const T*>(nullptr), flat_layout(n, 1, 0));
}

template <class T>
void accumulate_scaled(T* dx, const T* g, T scale, int64_t n) {
  binary_backward_a(BinaryOp::Mul, dx, g, &scale, flat_layout(n, 1, 0));
}

// ---------------------------------------------------------------------------------------------
// Activations. Double: the exact formulas over <cmath>.

template <class T>
void relu_forward(T* y, const T* x, int64_t n) {
  if constexpr (kIsFloat<T>) run_isa_unary(&ElementwiseIsaKernels::relu_forward, y, x, n);
  else map_scalar(y, x, n, [](T v) { return v < T(0) ? T(0) : v; });
}
template <class T>
void relu_backward(T* dx, const T* dy, const T* x, int64_t n) {
  if constexpr (kIsFloat<T>) run_isa_unary_backward(&ElementwiseIsaKernels::relu_backward, dx, dy, x, n);
  else map_scalar_backward(dx, dy, x, n, [](T v) { return v > T(0) ? T(1) : T(0); });
}

template <class T>
void gelu_forward(T* y, const T* x, int64_t n) {
  if constexpr (kIsFloat<T>) run_isa_unary(&ElementwiseIsaKernels::gelu_forward, y, x, n);
  else map_scalar(y, x, n, [](T v) { return T(0.5) * v * std::erfc(-v * T(kInvSqrt2)); });
}
template <class T>
void gelu_backward(T* dx, const T* dy, const T* x, int64_t n) {
  if constexpr (kIsFloat<T>) {
    run_isa_unary_backward(&ElementwiseIsaKernels::gelu_backward, dx, dy, x, n);
  } else {
    map_scalar_backward(dx, dy, x, n, [](T v) {
      const T cdf = T(0.5) * std::erfc(-v * T(kInvSqrt2));
      const T pdf = std::exp(T(-0.5) * v * v) * T(kInvSqrt2Pi);
      return cdf + v * pdf;
    });
  }
}

template <class T>
void silu_forward(T* y, const T* x, int64_t n) {
  if constexpr (kIsFloat<T>) run_isa_unary(&ElementwiseIsaKernels::silu_forward, y, x, n);
  else map_scalar(y, x, n, [](T v) { return v / (T(1) + std::exp(-v)); });
}
template <class T>
void silu_backward(T* dx, const T* dy, const T* x, int64_t n) {
  if constexpr (kIsFloat<T>) {
    run_isa_unary_backward(&ElementwiseIsaKernels::silu_backward, dx, dy, x, n);
  } else {
    map_scalar_backward(dx, dy, x, n, [](T v) {
      const T s = T(1) / (T(1) + std::exp(-v));
      return s * (T(1) + v * (T(1) - s));
    });
  }
}

template <class T>
void tanh_forward(T* y, const T* x, int64_t n) {
  if constexpr (kIsFloat<T>) run_isa_unary(&ElementwiseIsaKernels::tanh_forward, y, x, n);
  else map_scalar(y, x, n, [](T v) { return std::tanh(v); });
}
template <class T>
void tanh_backward(T* dx, const T* dy, const T* y, int64_t n) {
  if constexpr (kIsFloat<T>) run_isa_unary_backward(&ElementwiseIsaKernels::tanh_backward, dx, dy, y, n);
  else map_scalar_backward(dx, dy, y, n, [](T t) { return T(1) - t * t; });
}

template <class T>
void sigmoid_forward(T* y, const T* x, int64_t n) {
  if constexpr (kIsFloat<T>) run_isa_unary(&ElementwiseIsaKernels::sigmoid_forward, y, x, n);
  else map_scalar(y, x, n, [](T v) { return T(1) / (T(1) + std::exp(-v)); });
}
template <class T>
void sigmoid_backward(T* dx, const T* dy, const T* y, int64_t n) {
  if constexpr (kIsFloat<T>) run_isa_unary_backward(&ElementwiseIsaKernels::sigmoid_backward, dx, dy, y, n);
  else map_scalar_backward(dx, dy, y, n, [](T s) { return s * (T(1) - s); });
}

template <class T>
void exp_forward(T* y, const T* x, int64_t n) {
  if constexpr (kIsFloat<T>) run_isa_unary(&ElementwiseIsaKernels::exp_forward, y, x, n);
  else map_scalar(y, x, n, [](T v) { return std::exp(v); });
}
template <class T>
void exp_backward(T* dx, const T* dy, const T* y, int64_t n) {
  // dx += dy * y is mul's backward with b = y.
  binary_backward_a(BinaryOp::Mul, dx, dy, y, flat_layout(n, 1, 1));
}

template <class T>
void erf_forward(T* y, const T* x, int64_t n) {
  if constexpr (kIsFloat<T>) run_isa_unary(&ElementwiseIsaKernels::erf_forward, y, x, n);
  else map_scalar(y, x, n, [](T v) { return std::erf(v); });
}

// ---------------------------------------------------------------------------------------------
// Sums.

template <class T>
T sum_contiguous(const T* x, int64_t n) {
  if constexpr (kIsFloat<T>) {
    const auto fn = elementwise_isa_kernels().sum;
    const int64_t blocks = (n + kSumBlock - 1) / kSumBlock;
    if (blocks <= 1) return fn(x, n);
    // Partials of blocks [group, group + count) in parallel, folded left to right in order.
    float acc = 0.0f;
    float partial[kPartialsPerGroup];
    for (int64_t group = 0; group < blocks; group += kPartialsPerGroup) {
      const int64_t count = std::min(kPartialsPerGroup, blocks - group);
      const int64_t first = group * kSumBlock;
      const int64_t work = std::min(n - first, count * kSumBlock);
      for_each_item(count, work, [&](int64_t j) {
        const int64_t begin = first + j * kSumBlock;
        partial[j] = fn(x + begin, std::min(kSumBlock, n - begin));
      });
      for (int64_t j = 0; j < count; ++j) acc += partial[j];
    }
    return acc;
  } else {
    T acc = 0;
    for (int64_t i = 0; i < n; ++i) acc += x[i];
    return acc;
  }
}

template <class T>
void sum_axis_forward(T* out, const T* x, int64_t outer, int64_t len, int64_t inner) {
  if (outer == 0 || inner == 0) return;
  if (len == 0) {
    std::fill_n(out, outer * inner, T(0));
    return;
  }
  if constexpr (kIsFloat<T>) {
    const ElementwiseIsaKernels& k = elementwise_isa_kernels();
    if (inner == 1) {
      if (len <= kSumBlock) {
        // One block per row: rows in parallel (each row is what sum_contiguous would give).
        for_each_item(outer, outer * len, [&](int64_t o) { out[o] = k.sum(x + o * len, len); });
      } else {
        for (int64_t o = 0; o < outer; ++o) out[o] = sum_contiguous(x + o * len, len);
      }
    } else {
      const int64_t chunks = (inner + kColumnChunk - 1) / kColumnChunk;
      for_each_item(outer * chunks, outer * len * inner, [&](int64_t it) {
        const int64_t o = it / chunks, c0 = (it % chunks) * kColumnChunk;
        k.sum_columns(out + o * inner + c0, x + o * len * inner + c0, len, std::min(kColumnChunk, inner - c0), inner);
      });
    }
  } else {
    for (int64_t o = 0; o < outer; ++o) {
      T* dst = out + o * inner;
      const T* src = x + o * len * inner;
      for (int64_t i = 0; i < inner; ++i) dst[i] = src[i];
      for (int64_t k = 1; k < len; ++k)
        for (int64_t i = 0; i < inner; ++i) dst[i] += src[k * inner + i];
    }
  }
}

// ---------------------------------------------------------------------------------------------

#define MF_INSTANTIATE_ELEMENTWISE_KERNELS(T)                                                         \
  template void binary_forward<T>(BinaryOp, T*, const T*, const T*, const BroadcastLayout&);           \
  template void binary_backward_a<T>(BinaryOp, T*, const T*, const T*, const BroadcastLayout&);        \
  template void binary_backward_b<T>(BinaryOp, T*, const T*, const T*, const T*, const BroadcastLayout&); \
  template void accumulate<T>(T*, const T*, int64_t);                                                  \
  template void accumulate_scaled<T>(T*, const T*, T, int64_t);                                        \
  template void relu_forward<T>(T*, const T*, int64_t);                                                \
  template void relu_backward<T>(T*, const T*, const T*, int64_t);                                     \
  template void gelu_forward<T>(T*, const T*, int64_t);                                                \
  template void gelu_backward<T>(T*, const T*, const T*, int64_t);                                     \
  template void silu_forward<T>(T*, const T*, int64_t);                                                \
  template void silu_backward<T>(T*, const T*, const T*, int64_t);                                     \
  template void tanh_forward<T>(T*, const T*, int64_t);                                                \
  template void tanh_backward<T>(T*, const T*, const T*, int64_t);                                     \
  template void sigmoid_forward<T>(T*, const T*, int64_t);                                             \
  template void sigmoid_backward<T>(T*, const T*, const T*, int64_t);                                  \
  template void exp_forward<T>(T*, const T*, int64_t);                                                 \
  template void exp_backward<T>(T*, const T*, const T*, int64_t);                                      \
  template void erf_forward<T>(T*, const T*, int64_t);                                                 \
  template T sum_contiguous<T>(const T*, int64_t);                                                     \
  template void sum_axis_forward<T>(T*, const T*, int64_t, int64_t, int64_t);

MF_INSTANTIATE_ELEMENTWISE_KERNELS(float)
MF_INSTANTIATE_ELEMENTWISE_KERNELS(double)
#undef MF_INSTANTIATE_ELEMENTWISE_KERNELS

}  // namespace mf
