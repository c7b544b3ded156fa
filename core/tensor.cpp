// BasicTensor: creation, element access and the view ops with their backward.
#include "core/tensor.h"

#include <algorithm>

#include "core/autograd.h"

namespace mf {

namespace {

template <class T>
std::shared_ptr<TensorImpl<T>> new_impl(const Shape& shape) {
  for (int i = 0; i < shape.ndim; ++i)
    if (shape[i] < 0) throw_shape_error("Tensor::empty", "negative dimension", shape);
  auto impl = make_pooled<TensorImpl<T>>();
  impl->storage = make_pooled<Storage>(static_cast<size_t>(std::max<int64_t>(shape.numel(), 1)) * sizeof(T));
  impl->shape = shape;
  impl->strides = contiguous_strides(shape);
  return impl;
}

// Copies a strided view into contiguous memory (row-major order of the logical shape).
template <class T>
void strided_copy(T* dst, const T* src, const Shape& shape, const Shape& strides) {
  const int nd = shape.ndim;
  if (nd == 0) {
    dst[0] = src[0];
    return;
  }
  const int64_t n = shape.numel();
  if (n == 0) return;
  int64_t idx[kMaxDims] = {0};
  const int64_t inner = shape[nd - 1];
  const int64_t inner_stride = strides[nd - 1];
  for (int64_t done = 0; done < n; done += inner) {
    int64_t off = 0;
    for (int d = 0; d < nd - 1; ++d) off += idx[d] * strides[d];
    const T* s = src + off;
    if (inner_stride == 1) {
      std::memcpy(dst + done, s, sizeof(T) * inner);
    } else {
      for (int64_t j = 0; j < inner; ++j) dst[done + j] = s[j * inner_stride];
    }
    for (int d = nd - 2; d >= 0; --d) {
      if (++idx[d] < shape[d]) break;
      idx[d] = 0;
    }
  }
}

template <class T>
void add_into(T* dst, const T* src, int64_t n) {
  for (int64_t i = 0; i < n; ++i) dst[i] += src[i];
}

// `out` holds x's elements in x's logical order (a copy or a view), so its gradient flows back to x
// as it is: the node `name` adds g to x's gradient. Nothing when x needs none.
template <class T>
void attach_identity_grad(BasicTensor<T>& out, const char* name, const BasicTensor<T>& x) {
  if (!needs_grad(x)) return;
  attach_grad_fn(out, name, {x}, [x](const BasicTensor<T>& g) {
    if (T* d = grad_buffer(x)) add_into(d, g.data(), g.numel());
  });
}

}  // namespace

template <class T>
BasicTensor<T> BasicTensor<T>::empty(const Shape& shape) {
  return BasicTensor(new_impl<T>(shape));
}

template <class T>
BasicTensor<T> BasicTensor<T>::zeros(const Shape& shape) {
  BasicTensor t = empty(shape);
  std::memset(t.data(), 0, sizeof(T) * t.numel());
  return t;
}

template <class T>
BasicTensor<T> BasicTensor<T>::full(const Shape& shape, T value) {
  BasicTensor t = empty(shape);
  std::fill_n(t.data(), t.numel(), value);
  return t;
}

template <class T>
BasicTensor<T> BasicTensor<T>::from(const Shape& shape, const T* values) {
  BasicTensor t = empty(shape);
  std::memcpy(t.data(), values, sizeof(T) * t.numel());
  return t;
}

template <class T>
bool BasicTensor<T>::is_contiguous() const {
  int64_t expected = 1;
  for (int i = ndim() - 1; i >= 0; --i) {
    if (impl_->shape[i] != 1 && impl_->strides[i] != expected) return false;
    expected *= impl_->shape[i];
  }
  return true;
}

template <class T>
T BasicTensor<T>::at(int64_t flat) const {
  if (flat < 0 || flat >= numel()) throw std::out_of_range("Tensor::at: index " + std::to_string(flat) +
                                                           " outside " + shape().str());
  int64_t off = 0;
  for (int d = ndim() - 1; d >= 0; --d) {
    off += (flat % impl_->shape[d]) * impl_->strides[d];
    flat /= impl_->shape[d];
  }
  return data()[off];
}

template <class T>
T BasicTensor<T>::item() const {
  if (numel() != 1) throw_shape_error("Tensor::item", "expected one element", shape());
  return at(0);
}

template <class T>
BasicTensor<T> BasicTensor<T>::contiguous() const {
  if (is_contiguous()) return *this;
  BasicTensor out = empty(shape());
  strided_copy(out.data(), data(), shape(), strides());
  attach_identity_grad(out, "contiguous", *this);
  return out;
}

template <class T>
BasicTensor<T> BasicTensor<T>::clone() const {
  BasicTensor out = empty(shape());
  strided_copy(out.data(), data(), shape(), strides());
  attach_identity_grad(out, "clone", *this);
  return out;
}

template <class T>
BasicTensor<T> BasicTensor<T>::reshape(const Shape& new_shape_in) const {
  Shape ns = new_shape_in;
  int infer = -1;
  int64_t known = 1;
  for (int i = 0; i < ns.ndim; ++i) {
    if (ns[i] == -1) {
      if (infer >= 0) throw_shape_error("reshape", "more than one -1", shape(), new_shape_in);
      infer = i;
    } else {
      known *= ns[i];
    }
  }
  if (infer >= 0) {
    if (known == 0 || numel() % known != 0) throw_shape_error("reshape", "cannot infer -1", shape(), new_shape_in);
    ns[infer] = numel() / known;
  }
  if (ns.numel() != numel()) throw_shape_error("reshape", "element counts differ", shape(), new_shape_in);
  if (!is_contiguous()) throw_shape_error("reshape", "input is not contiguous (call contiguous() first)", shape(), new_shape_in);
  auto impl = make_pooled<TensorImpl<T>>();
  impl->storage = impl_->storage;
  impl->offset = impl_->offset;
  impl->shape = ns;
  impl->strides = contiguous_strides(ns);
  BasicTensor out(impl);
  attach_identity_grad(out, "reshape", *this);
  return out;
}

template <class T>
BasicTensor<T> BasicTensor<T>::transpose_last2() const {
  if (ndim() < 2) throw_shape_error("transpose_last2", "needs at least 2 dims", shape());
  auto impl = make_pooled<TensorImpl<T>>();
  impl->storage = impl_->storage;
  impl->offset = impl_->offset;
  impl->shape = impl_->shape;
  impl->strides = impl_->strides;
  const int a = ndim() - 2, b = ndim() - 1;
  std::swap(impl->shape.dims[a], impl->shape.dims[b]);
  std::swap(impl->strides.dims[a], impl->strides.dims[b]);
  BasicTensor out(impl);
  if (needs_grad(*this)) {
    BasicTensor self = *this;
    attach_grad_fn(out, "transpose_last2", {self}, [self](const BasicTensor& g) {
      T* d = grad_buffer(self);
      if (!d) return;
      // d[..., i, j] += g[..., j, i]; self has shape [..., R, C], g has [..., C, R].
      const int64_t R = self.size(-2), C = self.size(-1), batch = self.numel() / std::max<int64_t>(R * C, 1);
      const T* gp = g.data();
      for (int64_t bi = 0; bi < batch; ++bi)
        for (int64_t i = 0; i < R; ++i)
          for (int64_t j = 0; j < C; ++j) d[bi * R * C + i * C + j] += gp[bi * R * C + j * R + i];
    });
  }
  return out;
}

template <class T>
BasicTensor<T> BasicTensor<T>::narrow0(int64_t start, int64_t length) const {
  if (ndim() < 1) throw_shape_error("narrow0", "needs at least 1 dim", shape());
  if (start < 0 || length < 0 || start + length > size(0))
    throw ShapeError("narrow0: rows [" + std::to_string(start) + ", " + std::to_string(start + length) +
                     ") outside " + shape().str());
  auto impl = make_pooled<TensorImpl<T>>();
  impl->storage = impl_->storage;
  impl->offset = impl_->offset + start * impl_->strides[0];
  impl->shape = impl_->shape;
  impl->shape.dims[0] = length;
  impl->strides = impl_->strides;
  BasicTensor out(impl);
  if (needs_grad(*this)) {
    BasicTensor self = *this;
    attach_grad_fn(out, "narrow0", {self}, [self, start](const BasicTensor& g) {
      T* d = grad_buffer(self);
      if (!d) return;
      const int64_t row = self.size(0) ? self.numel() / self.size(0) : 0;
      add_into(d + start * row, g.data(), g.numel());
    });
  }
  return out;
}

template <class T>
BasicTensor<T> BasicTensor<T>::select0(int64_t index) const {
  BasicTensor rows = narrow0(index, 1);
  Shape s;
  for (int i = 1; i < ndim(); ++i) s.push_back(size(i));
  if (rows.is_contiguous()) return rows.reshape(s);
  return rows.contiguous().reshape(s);
}

template <class T>
BasicTensor<T>& BasicTensor<T>::set_requires_grad(bool value) {
  if (impl_->grad_fn) throw std::logic_error("set_requires_grad: only leaves can be marked trainable");
  impl_->requires_grad = value;
  return *this;
}

template <class T>
BasicTensor<T> BasicTensor<T>::detach() const {
  auto impl = make_pooled<TensorImpl<T>>();
  impl->storage = impl_->storage;
  impl->offset = impl_->offset;
  impl->shape = impl_->shape;
  impl->strides = impl_->strides;
  return BasicTensor(impl);
}

template <class T>
BasicTensor<T> BasicTensor<T>::grad() const {
  if (!impl_->grad) return BasicTensor();
  return BasicTensor(impl_->grad);
}

template <class T>
void BasicTensor<T>::zero_grad() {
  if (impl_->grad) std::memset(impl_->grad->storage->data, 0, sizeof(T) * impl_->grad->shape.numel());
}

template <class T>
void BasicTensor<T>::fill_(T value) {
  if (!is_contiguous()) throw_shape_error("fill_", "needs a contiguous tensor", shape());
  std::fill_n(data(), numel(), value);
}

template <class T>
void BasicTensor<T>::copy_from_(const BasicTensor& src) {
  if (src.shape() != shape()) throw_shape_error("copy_from_", "shapes differ", shape(), src.shape());
  if (!is_contiguous()) throw_shape_error("copy_from_", "destination must be contiguous", shape());
  strided_copy(data(), src.data(), src.shape(), src.strides());
}

template class BasicTensor<float>;
template class BasicTensor<double>;
template class BasicTensor<int32_t>;

}  // namespace mf
