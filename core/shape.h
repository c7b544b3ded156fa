// Shape and strides of a tensor: up to kMaxDims dimensions, stored inline (no allocation).
// Row-major; strides are in elements; dimension order follows PyTorch ([N, C, T] for conv1d,
// [B, L, D] for sequences).
#pragma once
#include <array>
#include <cstdint>
#include <initializer_list>
#include <stdexcept>
#include <string>

namespace mf {

constexpr int kMaxDims = 6;

struct Shape {
  std::array<int64_t, kMaxDims> dims{};
  int ndim = 0;

  Shape() = default;
  Shape(std::initializer_list<int64_t> d) {
    if (d.size() > static_cast<size_t>(kMaxDims)) throw std::invalid_argument("Shape: more than 6 dims");
    for (int64_t v : d) dims[ndim++] = v;
  }
  static Shape from(const int64_t* d, int n) {
    if (n > kMaxDims) throw std::invalid_argument("Shape: more than 6 dims");
    Shape s;
    for (int i = 0; i < n; ++i) s.dims[s.ndim++] = d[i];
    return s;
  }
  int64_t operator[](int i) const { return dims[i]; }
  int64_t& operator[](int i) { return dims[i]; }
  // Size of dimension i, negative i counts from the end (-1 is the last).
  int64_t size(int i) const { return dims[i < 0 ? i + ndim : i]; }
  int64_t numel() const {
    int64_t n = 1;
    for (int i = 0; i < ndim; ++i) n *= dims[i];
    return n;
  }
  void push_back(int64_t v) {
    if (ndim == kMaxDims) throw std::invalid_argument("Shape: more than 6 dims");
    dims[ndim++] = v;
  }
  bool operator==(const Shape& o) const {
    if (ndim != o.ndim) return false;
    for (int i = 0; i < ndim; ++i)
      if (dims[i] != o.dims[i]) return false;
    return true;
  }
  bool operator!=(const Shape& o) const { return !(*this == o); }
  // "[2, 3, 4]"
  std::string str() const {
    std::string s = "[";
    for (int i = 0; i < ndim; ++i) {
      if (i) s += ", ";
      s += std::to_string(dims[i]);
    }
    return s + "]";
  }
};

// Row-major contiguous strides for a shape.
inline Shape contiguous_strides(const Shape& s) {
  Shape st;
  st.ndim = s.ndim;
  int64_t acc = 1;
  for (int i = s.ndim - 1; i >= 0; --i) {
    st.dims[i] = acc;
    acc *= s.dims[i];
  }
  return st;
}

}  // namespace mf
