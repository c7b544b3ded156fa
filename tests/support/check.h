// Test helpers: CHECK_ALLCLOSE for tensors / arrays (|a-b| <= atol + rtol*|b| elementwise),
// printing the worst index and both values on failure.
#pragma once
#include <doctest/doctest.h>

#include <cmath>
#include <cstdint>
#include <sstream>
#include <string>

#include "core/tensor.h"

namespace mf::test {

struct CloseResult {
  bool ok = true;
  int64_t worst = -1;
  double worst_excess = 0, a = 0, b = 0, max_abs_diff = 0;
  std::string message;
};

template <class TA, class TB>
CloseResult allclose_arrays(const TA* a, const TB* b, int64_t n, double atol, double rtol) {
  CloseResult r;
  for (int64_t i = 0; i < n; ++i) {
    const double x = static_cast<double>(a[i]), y = static_cast<double>(b[i]);
    const double diff = std::fabs(x - y);
    const double excess = diff - (atol + rtol * std::fabs(y));
    if (!(diff <= r.max_abs_diff)) r.max_abs_diff = diff;
    if (!(excess <= 0) && (r.worst < 0 || !(excess <= r.worst_excess))) {
      r.ok = false;
      r.worst = i;
      r.worst_excess = excess;
      r.a = x;
      r.b = y;
    }
  }
  std::ostringstream os;
  if (!r.ok)
    os << "mismatch: worst index " << r.worst << ": " << r.a << " vs " << r.b << " (max |diff| "
       << r.max_abs_diff << ", atol " << atol << ", rtol " << rtol << ")";
  r.message = os.str();
  return r;
}

template <class TA, class TB>
CloseResult allclose(const BasicTensor<TA>& a, const BasicTensor<TB>& b, double atol, double rtol) {
  if (a.shape() != b.shape()) {
    CloseResult r;
    r.ok = false;
    r.message = "shape mismatch " + a.shape().str() + " vs " + b.shape().str();
    return r;
  }
  auto ca = a.contiguous();
  auto cb = b.contiguous();
  return allclose_arrays(ca.data(), cb.data(), ca.numel(), atol, rtol);
}

// The message of the ShapeError f() throws, or "" when it throws none (tests of misuse then
// check the message names the op and the shapes).
template <class F>
std::string shape_error_message(F&& f) {
  try {
    f();
  } catch (const ShapeError& e) {
    return e.what();
  }
  return "";
}

}  // namespace mf::test

#define CHECK_ALLCLOSE(a, b, atol, rtol)                              \
  do {                                                                \
    auto mf_close_result_ = ::mf::test::allclose((a), (b), (atol), (rtol)); \
    INFO(mf_close_result_.message);                                   \
    CHECK(mf_close_result_.ok);                                       \
  } while (0)

#define CHECK_ALLCLOSE_ARRAYS(a, b, n, atol, rtol)                                  \
  do {                                                                              \
    auto mf_close_result_ = ::mf::test::allclose_arrays((a), (b), (n), (atol), (rtol)); \
    INFO(mf_close_result_.message);                                                 \
    CHECK(mf_close_result_.ok);                                                     \
  } while (0)
