// Head split / merge permutations with their backward (see heads_op.h).
#include "flow/heads_op.h"

#include <cstring>

#include "core/autograd.h"
#include "core/error.h"

namespace mf::flow {

// y[b*H + h, l, e] = x[b, l, h*E + e]
template <class T>
void split_heads_kernel(T* y, const T* x, int64_t B, int64_t L, int64_t H, int64_t E) {
  for (int64_t b = 0; b < B; ++b)
    for (int64_t h = 0; h < H; ++h)
      for (int64_t l = 0; l < L; ++l)
        std::memcpy(y + ((b * H + h) * L + l) * E, x + (b * L + l) * H * E + h * E, sizeof(T) * E);
}

// x[b, l, h*E + e] += y[b*H + h, l, e]
template <class T>
void merge_heads_accumulate(T* x, const T* y, int64_t B, int64_t L, int64_t H, int64_t E) {
  for (int64_t b = 0; b < B; ++b)
    for (int64_t h = 0; h < H; ++h)
      for (int64_t l = 0; l < L; ++l) {
        const T* src = y + ((b * H + h) * L + l) * E;
        T* dst = x + (b * L + l) * H * E + h * E;
        for (int64_t e = 0; e < E; ++e) dst[e] += src[e];
      }
}

// y[b*H + h, l, e] += x[b, l, h*E + e]  (split_heads' permutation, accumulated: merge's backward)
template <class T>
static void split_heads_accumulate(T* y, const T* x, int64_t B, int64_t L, int64_t H, int64_t E) {
  for (int64_t b = 0; b < B; ++b)
    for (int64_t h = 0; h < H; ++h)
      for (int64_t l = 0; l < L; ++l) {
        const T* src = x + (b * L + l) * H * E + h * E;
        T* dst = y + ((b * H + h) * L + l) * E;
        for (int64_t e = 0; e < E; ++e) dst[e] += src[e];
      }
}

template <class T>
BasicTensor<T> split_heads(const BasicTensor<T>& x_in, int64_t heads) {
  if (x_in.ndim() != 3 || heads < 1 || x_in.size(2) % heads != 0)
    throw_shape_error("split_heads", "expected [B, L, H*E] with the last dim a multiple of heads = " +
                                         std::to_string(heads), x_in.shape());
  BasicTensor<T> x = x_in.contiguous();
  const int64_t B = x.size(0), L = x.size(1), H = heads, E = x.size(2) / heads;
  BasicTensor<T> y = BasicTensor<T>::empty({B * H, L, E});
  split_heads_kernel(y.data(), x.data(), B, L, H, E);
  if (needs_grad(x)) {
    attach_grad_fn(y, "split_heads", {x}, [x, B, L, H, E](const BasicTensor<T>& dy) {
      // forward: y = permute(x)  =>  dx += permute^-1(dy)
      if (T* dx = grad_buffer(x)) merge_heads_accumulate(dx, dy.data(), B, L, H, E);
    });
  }
  return y;
}

template <class T>
BasicTensor<T> merge_heads(const BasicTensor<T>& y_in, int64_t heads) {
  if (y_in.ndim() != 3 || heads < 1 || y_in.size(0) % heads != 0)
    throw_shape_error("merge_heads", "expected [B*H, L, E] with dim 0 a multiple of heads = " + std::to_string(heads),
                      y_in.shape());
  BasicTensor<T> y = y_in.contiguous();
  const int64_t H = heads, B = y.size(0) / heads, L = y.size(1), E = y.size(2);
  BasicTensor<T> x = BasicTensor<T>::zeros({B, L, H * E});
  merge_heads_accumulate(x.data(), y.data(), B, L, H, E);
  if (needs_grad(y)) {
    attach_grad_fn(x, "merge_heads", {y}, [y, B, L, H, E](const BasicTensor<T>& dx) {
      // forward: x = permute^-1(y)  =>  dy += permute(dx)
      if (T* dy = grad_buffer(y)) split_heads_accumulate(dy, dx.data(), B, L, H, E);
    });
  }
  return x;
}

#define MF_INSTANTIATE(T)                                                                      \
  template void split_heads_kernel<T>(T*, const T*, int64_t, int64_t, int64_t, int64_t);       \
  template void merge_heads_accumulate<T>(T*, const T*, int64_t, int64_t, int64_t, int64_t);   \
  template BasicTensor<T> split_heads<T>(const BasicTensor<T>&, int64_t);                      \
  template BasicTensor<T> merge_heads<T>(const BasicTensor<T>&, int64_t);
MF_INSTANTIATE(float)
MF_INSTANTIATE(double)
#undef MF_INSTANTIATE

}  // namespace mf::flow
