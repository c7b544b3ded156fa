// concat / split / stack0: copies along one axis, with backward routing gradient slices.
// A tensor is seen as [outer, size(axis) * inner] (outer = product of the dims before the axis,
// inner = product after), so every op is a set of contiguous block copies.
#include <cstring>
#include <string>

#include "core/autograd.h"
#include "core/ops/nn.h"

namespace mf {

namespace {

int normalize_concat_axis(const char* op, int axis, const Shape& s) {
  if (axis < -s.ndim || axis >= s.ndim)
    throw ShapeError(std::string(op) + ": axis " + std::to_string(axis) + " outside [" + std::to_string(-s.ndim) +
                     ", " + std::to_string(s.ndim) + ") for shape " + s.str());
  return axis < 0 ? axis + s.ndim : axis;
}

// outer = prod dims[0, axis), inner = prod dims(axis, ndim).
void outer_inner(const Shape& s, int axis, int64_t& outer, int64_t& inner) {
  outer = 1;
  inner = 1;
  for (int d = 0; d < axis; ++d) outer *= s[d];
  for (int d = axis + 1; d < s.ndim; ++d) inner *= s[d];
}

// dst[o * dst_stride + k] = src[o * src_stride + k]  for o < outer, k < len
template <class T>
void copy_blocks(T* dst, int64_t dst_stride, const T* src, int64_t src_stride, int64_t outer, int64_t len) {
  if (len <= 0) return;
  for (int64_t o = 0; o < outer; ++o) std::memcpy(dst + o * dst_stride, src + o * src_stride, sizeof(T) * len);
}
// dst[o * dst_stride + k] += src[o * src_stride + k]  for o < outer, k < len
template <class T>
void add_blocks(T* dst, int64_t dst_stride, const T* src, int64_t src_stride, int64_t outer, int64_t len) {
  for (int64_t o = 0; o < outer; ++o) {
    T* d = dst + o * dst_stride;
    const T* s = src + o * src_stride;
    for (int64_t k = 0; k < len; ++k) d[k] += s[k];
  }
}

}  // namespace

// out[.., offset_p + i, ..] = part_p[.., i, ..];  backward: dpart_p += the matching slice of dout.
template <class T>
BasicTensor<T> concat(const std::vector<BasicTensor<T>>& parts, int axis) {
  if (parts.empty()) throw ShapeError("concat: expected at least one part, got none");
  for (size_t k = 0; k < parts.size(); ++k)
    if (!parts[k].defined()) throw ShapeError("concat: part " + std::to_string(k) + " is undefined");
  const Shape& ref = parts[0].shape();
  if (ref.ndim < 1) throw_shape_error("concat", "parts must have at least 1 dim", ref);
  const int ax = normalize_concat_axis("concat", axis, ref);
  int64_t total = 0;
  for (size_t k = 0; k < parts.size(); ++k) {
    const Shape& s = parts[k].shape();
    bool same = s.ndim == ref.ndim;
    for (int d = 0; same && d < ref.ndim; ++d) same = d == ax || s[d] == ref[d];
    if (!same)
      throw_shape_error("concat", "part " + std::to_string(k) + " differs from part 0 outside axis " + std::to_string(ax),
                        ref, s);
    total += s[ax];
  }
  // Contiguous parts (their grad paths lead to the originals); pool-allocated like the node
  // that captures them, so a repeated step makes no system allocation.
  std::vector<BasicTensor<T>, PoolAllocator<BasicTensor<T>>> c;
  c.reserve(parts.size());
  for (const auto& p : parts) c.push_back(p.contiguous());
  Shape out_shape = ref;
  out_shape[ax] = total;
  int64_t outer, inner;
  outer_inner(ref, ax, outer, inner);
  BasicTensor<T> out = BasicTensor<T>::empty(out_shape);  // [outer, total * inner]
  const int64_t out_row = total * inner;
  int64_t offset = 0;
  for (const auto& p : c) {
    const int64_t len = p.size(ax) * inner;
    copy_blocks(out.data() + offset, out_row, p.data(), len, outer, len);
    offset += len;
  }
  bool any_grad = false;
  for (const auto& p : c) any_grad = any_grad || p.requires_grad();
  if (grad_enabled() && any_grad) {
    attach_grad_fn_range(out, "concat", c, [c, ax, outer, inner, out_row](const BasicTensor<T>& g) {
      int64_t off = 0;
      for (const auto& p : c) {
        const int64_t len = p.size(ax) * inner;
        if (T* dp = grad_buffer(p)) add_blocks(dp, len, g.data() + off, out_row, outer, len);
        off += len;
      }
    });
  }
  return out;
}

// piece_k = x[.., start_k : start_k + size_k, ..];  backward: dx[slice_k] += dpiece_k (one node per piece).
template <class T>
std::vector<BasicTensor<T>> split(const BasicTensor<T>& x_in, const std::vector<int64_t>& sizes, int axis) {
  if (!x_in.defined()) throw ShapeError("split: got an undefined tensor");
  if (x_in.ndim() < 1) throw_shape_error("split", "x must have at least 1 dim", x_in.shape());
  const int ax = normalize_concat_axis("split", axis, x_in.shape());
  int64_t sum = 0;
  std::string listed;
  for (int64_t s : sizes) {
    listed += (listed.empty() ? "" : ", ") + std::to_string(s);
    if (s < 0) throw ShapeError("split: negative size in [" + listed + "] for x " + x_in.shape().str());
    sum += s;
  }
  if (sum != x_in.size(ax))
    throw ShapeError("split: sizes [" + listed + "] sum to " + std::to_string(sum) + ", expected x.size(" +
                     std::to_string(ax) + ") = " + std::to_string(x_in.size(ax)) + " for x " + x_in.shape().str());
  BasicTensor<T> x = x_in.contiguous();
  int64_t outer, inner;
  outer_inner(x.shape(), ax, outer, inner);
  const int64_t row = x.size(ax) * inner;
  std::vector<BasicTensor<T>> pieces;
  pieces.reserve(sizes.size());
  int64_t offset = 0;  // in elements within a row of [outer, row]
  for (int64_t s : sizes) {
    Shape ps = x.shape();
    ps[ax] = s;
    const int64_t len = s * inner;
    BasicTensor<T> piece = BasicTensor<T>::empty(ps);  // [outer, len]
    copy_blocks(piece.data(), len, x.data() + offset, row, outer, len);
    if (needs_grad(x)) {
      attach_grad_fn(piece, "split", {x}, [x, offset, len, row, outer](const BasicTensor<T>& g) {
        if (T* dx = grad_buffer(x)) add_blocks(dx + offset, row, g.data(), len, outer, len);
      });
    }
    pieces.push_back(piece);
    offset += len;
  }
  return pieces;
}

// out[k, ...] = parts[k][...]
template <class T>
BasicTensor<T> stack0(const std::vector<BasicTensor<T>>& parts) {
  if (parts.empty()) throw ShapeError("stack0: expected at least one part, got none");
  for (size_t k = 0; k < parts.size(); ++k)
    if (!parts[k].defined()) throw ShapeError("stack0: part " + std::to_string(k) + " is undefined");
  const Shape& ref = parts[0].shape();
  if (ref.ndim >= kMaxDims) throw_shape_error("stack0", "parts have too many dims to add one", ref);
  for (size_t k = 1; k < parts.size(); ++k)
    if (parts[k].shape() != ref)
      throw_shape_error("stack0", "part " + std::to_string(k) + " has a different shape from part 0", ref,
                        parts[k].shape());
  Shape with_one;
  with_one.push_back(1);
  for (int d = 0; d < ref.ndim; ++d) with_one.push_back(ref[d]);
  std::vector<BasicTensor<T>> rows;
  rows.reserve(parts.size());
  for (const auto& p : parts) rows.push_back(p.contiguous().reshape(with_one));
  return concat<T>(rows, 0);
}

template BasicTensor<float> concat(const std::vector<BasicTensor<float>>&, int);
template BasicTensor<double> concat(const std::vector<BasicTensor<double>>&, int);
template std::vector<BasicTensor<float>> split(const BasicTensor<float>&, const std::vector<int64_t>&, int);
template std::vector<BasicTensor<double>> split(const BasicTensor<double>&, const std::vector<int64_t>&, int);
template BasicTensor<float> stack0(const std::vector<BasicTensor<float>>&);
template BasicTensor<double> stack0(const std::vector<BasicTensor<double>>&);

}  // namespace mf
