// Gradient check in double precision (flashlight / PyTorch gradcheck style): for a function
// f(inputs) -> TensorD, builds the full Jacobian twice — by central differences
// (f(x+eps e_i) - f(x-eps e_i)) / 2eps and by back-propagating one-hot output gradients — and
// compares them elementwise with |analytic - numeric| <= atol + rtol*|numeric|.
// Defaults follow torch.autograd.gradcheck: eps 1e-6, atol 1e-5, rtol 1e-3.
#pragma once
#include <doctest/doctest.h>

#include <functional>
#include <sstream>
#include <vector>

#include "core/autograd.h"
#include "core/rng.h"
#include "core/tensor.h"

namespace mf::test {

struct GradcheckOptions {
  double eps = 1e-6;
  double atol = 1e-5;
  double rtol = 1e-3;
};

// Random double tensor in [lo, hi) that requires grad.
inline TensorD random_input(const Shape& s, uint64_t seed, double lo = -1.0, double hi = 1.0) {
  TensorD t = TensorD::empty(s);
  Rng rng(seed);
  for (int64_t i = 0; i < t.numel(); ++i) t.data()[i] = lo + (hi - lo) * rng.uniform_double();
  t.set_requires_grad(true);
  return t;
}

// Returns an empty string when the check passes, else a description of the worst entry.
inline std::string gradcheck(const std::function<TensorD(const std::vector<TensorD>&)>& f,
                             std::vector<TensorD> inputs, GradcheckOptions opt = {}) {
  for (auto& x : inputs) {
    x.zero_grad();
  }
  TensorD y0;
  {
    NoGradGuard ng;
    y0 = f(inputs).clone();
  }
  const int64_t ny = y0.numel();
  std::ostringstream err;
  double worst = 0;
  for (size_t which = 0; which < inputs.size(); ++which) {
    TensorD& x = inputs[which];
    if (!x.requires_grad()) continue;
    const int64_t nx = x.numel();
    // Numeric Jacobian column by column.
    std::vector<double> numeric(static_cast<size_t>(nx * ny));
    for (int64_t i = 0; i < nx; ++i) {
      const double orig = x.data()[i];
      TensorD yp, ym;
      {
        NoGradGuard ng;
        x.data()[i] = orig + opt.eps;
        yp = f(inputs).clone();
        x.data()[i] = orig - opt.eps;
        ym = f(inputs).clone();
        x.data()[i] = orig;
      }
      for (int64_t j = 0; j < ny; ++j) numeric[j * nx + i] = (yp.data()[j] - ym.data()[j]) / (2 * opt.eps);
    }
    // Analytic Jacobian row by row.
    for (int64_t j = 0; j < ny; ++j) {
      for (auto& in : inputs) in.zero_grad();
      TensorD y = f(inputs);
      if (!y.requires_grad()) {
        return "output does not require grad";
      }
      TensorD seed = TensorD::zeros(y.shape());
      seed.data()[j] = 1.0;
      backward(y, &seed);
      TensorD g = x.grad();
      for (int64_t i = 0; i < nx; ++i) {
        const double a = g.defined() ? g.data()[i] : 0.0;
        const double n = numeric[j * nx + i];
        const double excess = std::fabs(a - n) - (opt.atol + opt.rtol * std::fabs(n));
        if (excess > worst) {
          worst = excess;
          err.str("");
          err << "input " << which << " element " << i << ", output " << j << ": analytic " << a
              << " vs numeric " << n;
        }
      }
    }
  }
  return err.str();
}

}  // namespace mf::test

#define CHECK_GRADCHECK(f, inputs, ...)                                  \
  do {                                                                   \
    std::string mf_gc_err_ = ::mf::test::gradcheck((f), (inputs), ##__VA_ARGS__); \
    INFO(mf_gc_err_);                                                    \
    CHECK(mf_gc_err_.empty());                                           \
  } while (0)
