// The tensor: a handle to row-major storage with a shape, strides (in elements) and an offset,
// plus the autograd links. BasicTensor<float> (`Tensor`) is what models use; BasicTensor<double>
// (`TensorD`) runs the same ops in double precision for gradient checks; BasicTensor<int32_t>
// (`IndexTensor`) carries token ids and class targets (never requires grad).
//
// Views share storage: reshape (contiguous input only), transpose of the last two dims, and
// narrow/slice along the first axis. `contiguous()` copies only when needed. Ops accept views
// and call contiguous() on inputs they read linearly.
//
// Autograd (define-by-run): an op whose inputs require grad attaches a Node to its output
// (grad_fn). The node holds the inputs that need gradients and a backward closure; see
// core/autograd.h for how to write one. Leaves that require grad accumulate `grad()`.
#pragma once
#include <cstdint>
#include <cstring>
#include <memory>
#include <string>

#include "core/error.h"
#include "core/pool.h"
#include "core/shape.h"

namespace mf {

template <class T>
class BasicTensor;
template <class T>
struct Node;

// A block of memory from the BufferPool; returned to it when the last view goes away.
struct Storage {
  void* data = nullptr;
  size_t bytes = 0;
  Storage(size_t nbytes) : data(BufferPool::instance().acquire(nbytes)), bytes(nbytes) {}
  ~Storage() { BufferPool::instance().release(data, bytes); }
  Storage(const Storage&) = delete;
  Storage& operator=(const Storage&) = delete;
};

template <class T>
struct TensorImpl {
  std::shared_ptr<Storage> storage;
  int64_t offset = 0;  // in elements
  Shape shape;
  Shape strides;
  bool requires_grad = false;
  std::shared_ptr<Node<T>> grad_fn;          // null for leaves and for tensors without grad
  std::shared_ptr<TensorImpl<T>> grad;       // accumulated gradient of a leaf (contiguous)
  const char* name = nullptr;                // optional, for error messages (parameters)
};

template <class T>
class BasicTensor {
 public:
  using Scalar = T;
  BasicTensor() = default;
  explicit BasicTensor(std::shared_ptr<TensorImpl<T>> impl) : impl_(std::move(impl)) {}

  // --- creation (buffers from the pool) ---
  static BasicTensor empty(const Shape& shape);
  static BasicTensor zeros(const Shape& shape);
  static BasicTensor full(const Shape& shape, T value);
  static BasicTensor from(const Shape& shape, const T* values);  // copies numel values
  static BasicTensor scalar(T value) { return full(Shape{}, value); }

  bool defined() const { return impl_ != nullptr; }
  const Shape& shape() const { return impl_->shape; }
  const Shape& strides() const { return impl_->strides; }
  int ndim() const { return impl_->shape.ndim; }
  int64_t size(int i) const { return impl_->shape.size(i); }
  int64_t numel() const { return impl_->shape.numel(); }
  bool is_contiguous() const;

  // Pointer to element 0 of this view. Linear indexing is valid only if is_contiguous().
  T* data() const { return static_cast<T*>(impl_->storage->data) + impl_->offset; }
  // Element by flat row-major index of the logical shape (slow; tests and small code only).
  T at(int64_t flat_index) const;
  T item() const;  // the value of a one-element tensor

  // --- views (each records a node when this requires grad) ---
  BasicTensor reshape(const Shape& shape) const;   // contiguous input only; -1 infers one dim
  BasicTensor transpose_last2() const;             // swaps the last two dims (strided view)
  BasicTensor narrow0(int64_t start, int64_t length) const;  // rows [start, start+length) of dim 0
  BasicTensor select0(int64_t index) const;        // row `index` of dim 0, dim 0 dropped
  BasicTensor contiguous() const;                  // this, or a contiguous copy
  BasicTensor clone() const;                       // always a contiguous copy (keeps grad path)

  // --- autograd ---
  bool requires_grad() const { return impl_ && impl_->requires_grad; }
  // Marks a leaf as trainable (throws on a non-leaf).
  BasicTensor& set_requires_grad(bool value);
  // Shares storage, no grad_fn, requires_grad false: the stop-gradient sg[.].
  BasicTensor detach() const;
  // Accumulated gradient of a leaf (undefined tensor until backward reaches it).
  BasicTensor grad() const;
  void zero_grad();  // drops the leaf's gradient buffer contents (sets to zero if present)
  const std::shared_ptr<Node<T>>& grad_fn() const { return impl_->grad_fn; }
  TensorImpl<T>* impl() const { return impl_.get(); }
  const std::shared_ptr<TensorImpl<T>>& impl_ptr() const { return impl_; }
  void set_name(const char* name) { impl_->name = name; }
  const char* name() const { return impl_->name; }

  // Fills a contiguous tensor (no grad tracking; for initialisation).
  void fill_(T value);
  void copy_from_(const BasicTensor& src);  // same shape, values copied, no grad tracking

 private:
  std::shared_ptr<TensorImpl<T>> impl_;
};

using Tensor = BasicTensor<float>;
using TensorD = BasicTensor<double>;
using IndexTensor = BasicTensor<int32_t>;

}  // namespace mf
