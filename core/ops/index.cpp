// Index ops: embedding / index_select0 (row gathers with a deterministic scatter-add backward)
// and argmin_rows (no grad). Forward, backward and tape glue side by side.
#include <string>

#include "core/autograd.h"
#include "core/kernels/nn_kernels.h"
#include "core/ops/nn.h"

namespace mf {

namespace {

// Throws when an id is outside [0, V): names the op, the id, its flat position and V.
void check_ids(const char* op, const int32_t* ids, int64_t n, int64_t V, const Shape& table_shape) {
  for (int64_t i = 0; i < n; ++i)
    if (ids[i] < 0 || ids[i] >= V)
      throw ShapeError(std::string(op) + ": id " + std::to_string(ids[i]) + " at position " + std::to_string(i) +
                       " outside [0, V=" + std::to_string(V) + ") (table " + table_shape.str() + ")");
}

// out[i, :] = table[ids[i], :] with table viewed as [V, D]; out gets shape out_shape.
// backward: dtable[ids[i], :] += dout[i, :].
template <class T>
BasicTensor<T> gather_rows(const char* op, const BasicTensor<T>& table_in, const IndexTensor& ids_in,
                           const Shape& out_shape) {
  BasicTensor<T> table = table_in.contiguous();
  IndexTensor ids = ids_in.contiguous();
  const int64_t V = table.size(0), n = ids.numel();
  const int64_t D = V > 0 ? table.numel() / V : 0;
  check_ids(op, ids.data(), n, V, table.shape());
  BasicTensor<T> out = BasicTensor<T>::empty(out_shape);  // [n, D] as out_shape
  gather_rows_forward(out.data(), table.data(), ids.data(), n, D);
  if (needs_grad(table)) {
    attach_grad_fn(out, op, {table}, [table, ids, n, D](const BasicTensor<T>& dout) {
      if (T* dtable = grad_buffer(table)) gather_rows_backward(dtable, dout.data(), ids.data(), n, D);
    });
  }
  return out;
}

}  // namespace

template <class T>
BasicTensor<T> embedding(const BasicTensor<T>& weight, const IndexTensor& ids) {
  if (!weight.defined() || !ids.defined()) throw ShapeError("embedding: weight and ids must be defined tensors");
  if (weight.ndim() != 2) throw_shape_error("embedding", "expected weight [V, D] and ids [...]", weight.shape(), ids.shape());
  if (ids.ndim() >= kMaxDims)
    throw_shape_error("embedding", "ids have too many dims for an [..., D] output", weight.shape(), ids.shape());
  Shape out_shape = ids.shape();
  out_shape.push_back(weight.size(1));
  return gather_rows("embedding", weight, ids, out_shape);
}

template <class T>
BasicTensor<T> index_select0(const BasicTensor<T>& x, const IndexTensor& idx) {
  if (!x.defined() || !idx.defined()) throw ShapeError("index_select0: x and idx must be defined tensors");
  if (x.ndim() < 1 || idx.ndim() != 1)
    throw_shape_error("index_select0", "expected x [R, ...] and idx [n]", x.shape(), idx.shape());
  Shape out_shape = x.shape();
  out_shape[0] = idx.size(0);
  return gather_rows("index_select0", x, idx, out_shape);
}

template <class T>
IndexTensor argmin_rows(const BasicTensor<T>& d_in) {
  if (!d_in.defined()) throw ShapeError("argmin_rows: got an undefined tensor");
  if (d_in.ndim() != 2 || d_in.size(1) < 1)
    throw_shape_error("argmin_rows", "expected d [N, M] with M >= 1", d_in.shape());
  if (d_in.size(1) > INT32_MAX) throw_shape_error("argmin_rows", "M does not fit an int32 index", d_in.shape());
  NoGradGuard no_grad;  // an index has no gradient; do not record the contiguous copy either
  BasicTensor<T> d = d_in.contiguous();
  IndexTensor index = IndexTensor::empty({d.size(0)});
  argmin_rows_forward(index.data(), d.data(), d.size(0), d.size(1));
  return index;
}

template BasicTensor<float> embedding(const BasicTensor<float>&, const IndexTensor&);
template BasicTensor<double> embedding(const BasicTensor<double>&, const IndexTensor&);
template BasicTensor<float> index_select0(const BasicTensor<float>&, const IndexTensor&);
template BasicTensor<double> index_select0(const BasicTensor<double>&, const IndexTensor&);
template IndexTensor argmin_rows(const BasicTensor<float>&);
template IndexTensor argmin_rows(const BasicTensor<double>&);

}  // namespace mf
