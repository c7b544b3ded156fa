// Reductions: sum / mean (one axis or all) and cumsum, each with its backward beside its forward.
// An axis reduction views x as [outer, len, inner] (len = the reduced axis); the float sums run
// through the SIMD kernels of core/kernels/elementwise.h, the broadcast-back and the cumulative
// sums are plain loops here (exact additions or one division per element).
#include "core/ops/reduce.h"

#include <algorithm>
#include <string>

#include "core/autograd.h"
#include "core/kernels/elementwise.h"
#include "core/parallel.h"

namespace mf {

namespace {

constexpr int64_t kCumsumColumns = 256;  // columns per work item of the cumulative sums

struct AxisView {
  int64_t outer = 1, len = 1, inner = 1;
};

AxisView axis_view(const Shape& s, int axis) {
  AxisView v;
  for (int i = 0; i < axis; ++i) v.outer *= s[i];
  v.len = s[axis];
  for (int i = axis + 1; i < s.ndim; ++i) v.inner *= s[i];
  return v;
}

// The shape after reducing `axis` (kept as 1 or dropped).
Shape reduced_shape(const Shape& s, int axis, bool keepdim) {
  Shape out;
  for (int i = 0; i < s.ndim; ++i) {
    if (i != axis) out.push_back(s[i]);
    else if (keepdim) out.push_back(1);
  }
  return out;
}

// dx[outer, len, inner] += dy[outer, inner] / divisor   (divisor 1 for sum: an exact copy-add)
template <class T>
void sum_axis_backward(T* dx, const T* dy, T divisor, int64_t outer, int64_t len, int64_t inner) {
  const int64_t rows = outer * len;
  parallel_for(rows, worth_parallel(rows * inner), [&](int64_t r) {
    const T* g = dy + (r / len) * inner;
    T* d = dx + r * inner;
    if (divisor == T(1)) {
      for (int64_t i = 0; i < inner; ++i) d[i] += g[i];
    } else {
      for (int64_t i = 0; i < inner; ++i) d[i] += g[i] / divisor;
    }
  });
}

// The work items of both cumulative sums over [outer, len, inner]: for each outer slice o and
// block of up to kCumsumColumns columns from c0, f(offset, width) with offset = (o len + 0) inner
// + c0 of the block's first element at k = 0; in parallel, each column summed by one item.
template <class F>
void for_each_cumsum_block(int64_t outer, int64_t len, int64_t inner, F f) {
  if (outer * len * inner == 0) return;
  const int64_t chunks = (inner + kCumsumColumns - 1) / kCumsumColumns;
  parallel_for(outer * chunks, worth_parallel(outer * len * inner), [&](int64_t it) {
    const int64_t o = it / chunks, c0 = (it % chunks) * kCumsumColumns;
    f(o * len * inner + c0, std::min(kCumsumColumns, inner - c0));
  });
}

// y[o, k, i] = sum_{j <= k} x[o, j, i], k ascending
template <class T>
void cumsum_forward(T* y, const T* x, int64_t outer, int64_t len, int64_t inner) {
  for_each_cumsum_block(outer, len, inner, [&](int64_t offset, int64_t width) {
    const T* src = x + offset;
    T* dst = y + offset;
    for (int64_t i = 0; i < width; ++i) dst[i] = src[i];
    for (int64_t k = 1; k < len; ++k)
      for (int64_t i = 0; i < width; ++i) dst[k * inner + i] = dst[(k - 1) * inner + i] + src[k * inner + i];
  });
}

// dx[o, k, i] += sum_{j >= k} dy[o, j, i], k descending (running sums in a stack buffer)
template <class T>
void cumsum_backward(T* dx, const T* dy, int64_t outer, int64_t len, int64_t inner) {
  for_each_cumsum_block(outer, len, inner, [&](int64_t offset, int64_t width) {
    const T* g = dy + offset;
    T* d = dx + offset;
    T running[kCumsumColumns];
    for (int64_t i = 0; i < width; ++i) running[i] = T(0);
    for (int64_t k = len - 1; k >= 0; --k)
      for (int64_t i = 0; i < width; ++i) {
        running[i] += g[k * inner + i];
        d[k * inner + i] += running[i];
      }
  });
}

// sum or mean (sum / len) along one axis.
template <class T>
BasicTensor<T> reduce_axis(const char* op, const BasicTensor<T>& x_in, int axis_in, bool keepdim, bool mean) {
  const BasicTensor<T> x = x_in.contiguous();
  const int axis = normalize_axis(op, axis_in, x.shape());
  const AxisView v = axis_view(x.shape(), axis);
  BasicTensor<T> y = BasicTensor<T>::empty(reduced_shape(x.shape(), axis, keepdim));
  sum_axis_forward(y.data(), x.data(), v.outer, v.len, v.inner);
  const T divisor = mean ? static_cast<T>(v.len) : T(1);
  if (mean) {
    T* p = y.data();
    const int64_t m = y.numel();
    parallel_for(m, worth_parallel(m), [&](int64_t i) { p[i] /= divisor; });
  }
  if (needs_grad(x)) {
    attach_grad_fn(y, op, {x}, [x, v, divisor](const BasicTensor<T>& dy) {
      if (T* dx = grad_buffer(x)) sum_axis_backward(dx, dy.data(), divisor, v.outer, v.len, v.inner);
    });
  }
  return y;
}

// sum or mean of every element, 0-dim.
template <class T>
BasicTensor<T> reduce_all(const char* op, const BasicTensor<T>& x_in, bool mean) {
  const BasicTensor<T> x = x_in.contiguous();
  const int64_t n = x.numel();
  const T divisor = mean ? static_cast<T>(n) : T(1);
  T total = sum_contiguous(x.data(), n);
  if (mean) total /= divisor;
  BasicTensor<T> y = BasicTensor<T>::scalar(total);
  if (needs_grad(x)) {
    attach_grad_fn(y, op, {x}, [x, n, divisor](const BasicTensor<T>& dy) {
      if (T* dx = grad_buffer(x)) sum_axis_backward(dx, dy.data(), divisor, int64_t{1}, n, int64_t{1});
    });
  }
  return y;
}

}  // namespace

int normalize_axis(const char* op, int axis, const Shape& shape) {
  if (shape.ndim == 0) throw_shape_error(op, "needs a tensor with at least 1 dim", shape);
  if (axis < -shape.ndim || axis >= shape.ndim)
    throw_shape_error(op, "axis " + std::to_string(axis) + " out of range [" + std::to_string(-shape.ndim) + ", " +
                              std::to_string(shape.ndim) + ")", shape);
  return axis < 0 ? axis + shape.ndim : axis;
}

template <class T>
BasicTensor<T> sum(const BasicTensor<T>& x, int axis, bool keepdim) {
  return reduce_axis("sum", x, axis, keepdim, false);
}
template <class T>
BasicTensor<T> mean(const BasicTensor<T>& x, int axis, bool keepdim) {
  return reduce_axis("mean", x, axis, keepdim, true);
}
template <class T>
BasicTensor<T> sum_all(const BasicTensor<T>& x) {
  return reduce_all("sum_all", x, false);
}
template <class T>
BasicTensor<T> mean_all(const BasicTensor<T>& x) {
  return reduce_all("mean_all", x, true);
}

template <class T>
BasicTensor<T> cumsum(const BasicTensor<T>& x_in, int axis_in) {
  const BasicTensor<T> x = x_in.contiguous();
  const int axis = normalize_axis("cumsum", axis_in, x.shape());
  const AxisView v = axis_view(x.shape(), axis);
  BasicTensor<T> y = BasicTensor<T>::empty(x.shape());
  cumsum_forward(y.data(), x.data(), v.outer, v.len, v.inner);
  if (needs_grad(x)) {
    attach_grad_fn(y, "cumsum", {x}, [x, v](const BasicTensor<T>& dy) {
      if (T* dx = grad_buffer(x)) cumsum_backward(dx, dy.data(), v.outer, v.len, v.inner);
    });
  }
  return y;
}

#define MF_INSTANTIATE_REDUCE_OPS(T)                                     \
  template BasicTensor<T> sum<T>(const BasicTensor<T>&, int, bool);      \
  template BasicTensor<T> mean<T>(const BasicTensor<T>&, int, bool);     \
  template BasicTensor<T> sum_all<T>(const BasicTensor<T>&);             \
  template BasicTensor<T> mean_all<T>(const BasicTensor<T>&);            \
  template BasicTensor<T> cumsum<T>(const BasicTensor<T>&, int);

MF_INSTANTIATE_REDUCE_OPS(float)
MF_INSTANTIATE_REDUCE_OPS(double)
#undef MF_INSTANTIATE_REDUCE_OPS

}  // namespace mf
