// Elementwise ops and their kernels (core/ops/elementwise.h, core/kernels/elementwise.h):
//  - gradients of every op by double-precision central differences, broadcasting included;
//  - forward values against an independent broadcasting loop and against <cmath>;
//  - activations against PyTorch (tests/fixtures/elementwise.mfx, float64 reference);
//  - every SIMD kernel against the scalar ISA level and the double reference on awkward lengths,
//    for each ISA level this CPU runs; erf / activation accuracy on dense grids;
//  - results independent of where a range is split, bit-identical with 1 and 2 threads;
//  - shape errors name the op and both shapes.
#include <doctest/doctest.h>

#include <cmath>
#include <cstring>
#include <functional>
#include <string>
#include <vector>

#include "core/autograd.h"
#include "core/kernels/elementwise.h"
#include "core/kernels/isa.h"
#include "core/ops/elementwise.h"
#include "core/ops/reduce.h"
#include "core/parallel.h"
#include "core/rng.h"
#include "tests/support/check.h"
#include "tests/support/fixture.h"
#include "tests/support/gradcheck.h"
#include "tests/support/random_data.h"
#include "tests/support/restore_guards.h"

using namespace mf;

namespace {

std::vector<double> to_double(const std::vector<float>& v) { return std::vector<double>(v.begin(), v.end()); }

// Moves every element at least `gap` away from each kink (finite differences must not straddle one).
void push_away_from(TensorD& x, const std::vector<double>& kinks, double gap) {
  for (int64_t i = 0; i < x.numel(); ++i)
    for (double k : kinks) {
      double& v = x.data()[i];
      if (std::fabs(v - k) < gap) v = v >= k ? k + gap : k - gap;
    }
}

using UnaryD = std::function<TensorD(const TensorD&)>;
using BinaryD = std::function<TensorD(const TensorD&, const TensorD&)>;

// Reference broadcasting: out[idx] = f(a[idx mapped], b[idx mapped]) by explicit multi-indices.
template <class F>
TensorD broadcast_reference(const TensorD& a, const TensorD& b, const Shape& out, F f) {
  TensorD y = TensorD::empty(out);
  const int nd = out.ndim;
  for (int64_t flat = 0; flat < out.numel(); ++flat) {
    int64_t idx[kMaxDims] = {0}, rest = flat;
    for (int d = nd - 1; d >= 0; --d) {
      idx[d] = rest % out[d];
      rest /= out[d];
    }
    auto offset = [&](const Shape& s) {
      int64_t off = 0;
      for (int d = 0; d < s.ndim; ++d) {
        const int od = d + (nd - s.ndim);
        off = off * s[d] + (s[d] == 1 ? 0 : idx[od]);
      }
      return off;
    };
    y.data()[flat] = f(a.data()[offset(a.shape())], b.data()[offset(b.shape())]);
  }
  return y;
}

}  // namespace

// ---------------------------------------------------------------------------------------------
// Gradients (double precision central differences; torch.autograd.gradcheck's defaults:
// eps 1e-6, atol 1e-5, rtol 1e-3 unless stated).

TEST_CASE("elementwise: broadcasting add/sub/mul/div values and gradients") {
  struct Op {
    const char* name;
    BinaryD f;
    std::function<double(double, double)> ref;
  };
  const std::vector<Op> ops = {
      {"add", [](const TensorD& a, const TensorD& b) { return add(a, b); }, [](double x, double y) { return x + y; }},
      {"sub", [](const TensorD& a, const TensorD& b) { return sub(a, b); }, [](double x, double y) { return x - y; }},
      {"mul", [](const TensorD& a, const TensorD& b) { return mul(a, b); }, [](double x, double y) { return x * y; }},
      {"div", [](const TensorD& a, const TensorD& b) { return div(a, b); }, [](double x, double y) { return x / y; }},
  };
  struct Case {
    Shape a, b, out;
  };
  const std::vector<Case> cases = {
      {{2, 3, 4}, {3, 1}, {2, 3, 4}},    {{2, 3, 4}, {4}, {2, 3, 4}},       {{2, 3, 4}, {2, 1, 4}, {2, 3, 4}},
      {{2, 3, 4}, {}, {2, 3, 4}},        {{3, 1}, {2, 3, 4}, {2, 3, 4}},    {{4}, {2, 3, 4}, {2, 3, 4}},
      {{}, {2, 3, 4}, {2, 3, 4}},        {{2, 1, 4}, {3, 1}, {2, 3, 4}},    {{2, 3, 4}, {2, 3, 4}, {2, 3, 4}},
      {{1, 3, 1}, {2, 1, 4}, {2, 3, 4}}, {{2, 1, 3, 1, 2}, {4, 1, 1, 2}, {2, 4, 3, 1, 2}}, {{}, {}, {}},
  };
  uint64_t seed = 100;
  for (const Op& op : ops)
    for (const Case& c : cases) {
      INFO("op.name: " << std::string(op.name));
      INFO("c.a.str(): " << std::string(c.a.str()));
      INFO("c.b.str(): " << std::string(c.b.str()));
      TensorD a = test::random_input(c.a, seed++, -1.0, 1.0);
      TensorD b = test::random_input(c.b, seed++, 0.5, 1.5);  // away from 0 for div
      const TensorD y = op.f(a, b);
      CHECK(y.shape() == c.out);
      CHECK(broadcast_shapes("test", c.a, c.b) == c.out);
      CHECK_ALLCLOSE(y, broadcast_reference(a, b, c.out, op.ref), 0.0, 0.0);
      CHECK_GRADCHECK([&](const std::vector<TensorD>& in) { return op.f(in[0], in[1]); },
                      (std::vector<TensorD>{a, b}));
      // One operand frozen: the other still gets its gradient.
      TensorD frozen = b.detach();
      CHECK_GRADCHECK([&](const std::vector<TensorD>& in) { return op.f(in[0], frozen); }, std::vector<TensorD>{a});
    }
}

TEST_CASE("elementwise: the same tensor on both sides, and strided views as inputs") {
  // tolerances: gradcheck defaults (eps 1e-6, atol 1e-5, rtol 1e-3)
  TensorD x = test::random_input({3, 5}, 7, 0.5, 1.5);
  CHECK_GRADCHECK([](const std::vector<TensorD>& in) { return mul(in[0], in[0]); }, std::vector<TensorD>{x});
  CHECK_GRADCHECK([](const std::vector<TensorD>& in) { return div(in[0], in[0]); }, std::vector<TensorD>{x});
  CHECK_GRADCHECK([](const std::vector<TensorD>& in) { return sub(in[0], in[0]); }, std::vector<TensorD>{x});
  TensorD y = test::random_input({3, 1}, 8);
  // x^T is a strided [5, 3] view; broadcast against [3] and [5, 1].
  TensorD r = test::random_input({3}, 9);
  CHECK_GRADCHECK([](const std::vector<TensorD>& in) { return add(in[0].transpose_last2(), in[1]); },
                  (std::vector<TensorD>{x, r}));
  CHECK_GRADCHECK([](const std::vector<TensorD>& in) { return mul(in[0].transpose_last2(), in[1].transpose_last2()); },
                  (std::vector<TensorD>{x, y}));
  const TensorD xt = x.transpose_last2();
  CHECK_ALLCLOSE(gelu(xt), gelu(xt.contiguous()), 0.0, 0.0);
  CHECK_ALLCLOSE(add(xt, r), add(xt.contiguous(), r), 0.0, 0.0);
}

TEST_CASE("elementwise: operators and scalar ops, values and gradients") {
  TensorD a = test::random_input({2, 3, 4}, 11, 0.5, 1.5);
  TensorD b = test::random_input({3, 1}, 12, 0.5, 1.5);
  {
    NoGradGuard ng;
    CHECK_ALLCLOSE(a + b, add(a, b), 0.0, 0.0);
    CHECK_ALLCLOSE(a - b, sub(a, b), 0.0, 0.0);
    CHECK_ALLCLOSE(a * b, mul(a, b), 0.0, 0.0);
    CHECK_ALLCLOSE(a / b, div(a, b), 0.0, 0.0);
    CHECK_ALLCLOSE(-a, mul_scalar(a, -1.0), 0.0, 0.0);
    // tensor-scalar operators match broadcasting against a 0-dim tensor, bit for bit
    const TensorD s = TensorD::scalar(2.5);
    CHECK_ALLCLOSE(a + 2.5, add(a, s), 0.0, 0.0);
    CHECK_ALLCLOSE(2.5 + a, add(s, a), 0.0, 0.0);
    CHECK_ALLCLOSE(a - 2.5, sub(a, s), 0.0, 0.0);
    CHECK_ALLCLOSE(2.5 - a, sub(s, a), 0.0, 0.0);
    CHECK_ALLCLOSE(a * 2.5, mul(a, s), 0.0, 0.0);
    CHECK_ALLCLOSE(2.5 * a, mul(s, a), 0.0, 0.0);
    CHECK_ALLCLOSE(a / 2.5, div(a, s), 0.0, 0.0);
    CHECK_ALLCLOSE(2.5 / a, div(s, a), 0.0, 0.0);
    // float tensors take double literals as float scalars
    const Tensor f = test::uniform_tensor({7}, 13, 0.5f, 1.5f);
    CHECK_ALLCLOSE(f * 2.0, mul_scalar(f, 2.0f), 0.0, 0.0);
    CHECK_ALLCLOSE(1.0 - f, rsub_scalar(1.0f, f), 0.0, 0.0);
    CHECK_FALSE((a + b).requires_grad());
  }
  CHECK((a + b).requires_grad());
  // tolerances: gradcheck defaults (eps 1e-6, atol 1e-5, rtol 1e-3)
  CHECK_GRADCHECK(
      [](const std::vector<TensorD>& in) {
        const TensorD& x = in[0];
        const TensorD& y = in[1];
        return (x * y - x / 3.0 + 2.0) / (y + 1.5) - (-x) + (1.0 - y) * 0.5 + 2.0 / x - 0.25 * x;
      },
      (std::vector<TensorD>{a, b}));
  const std::vector<std::pair<const char*, UnaryD>> scalar_ops = {
      {"add_scalar", [](const TensorD& x) { return add_scalar(x, 0.75); }},
      {"sub_scalar", [](const TensorD& x) { return sub_scalar(x, 0.75); }},
      {"rsub_scalar", [](const TensorD& x) { return rsub_scalar(0.75, x); }},
      {"mul_scalar", [](const TensorD& x) { return mul_scalar(x, -1.25); }},
      {"div_scalar", [](const TensorD& x) { return div_scalar(x, -1.25); }},
      {"rdiv_scalar", [](const TensorD& x) { return rdiv_scalar(-1.25, x); }},
      {"neg", [](const TensorD& x) { return neg(x); }},
  };
  for (const auto& entry : scalar_ops) {
    const auto& name = entry.first;
    const auto& f = entry.second;
    INFO("name: " << std::string(name));
    CHECK_GRADCHECK([&](const std::vector<TensorD>& in) { return f(in[0]); }, std::vector<TensorD>{a});
  }
  CHECK_ALLCLOSE(rdiv_scalar(-1.25, a), div(TensorD::scalar(-1.25), a), 0.0, 0.0);
}

TEST_CASE("elementwise: unary math and activations, gradients (double, finite differences)") {
  // tolerances: gradcheck defaults (eps 1e-6, atol 1e-5, rtol 1e-3); inputs kept 0.05 away from kinks.
  struct Case {
    const char* name;
    UnaryD f;
    double lo, hi;
    std::vector<double> kinks;
  };
  const std::vector<Case> cases = {
      {"pow_scalar 3", [](const TensorD& x) { return pow_scalar(x, 3.0); }, -1.5, 1.5, {}},
      {"pow_scalar 2", [](const TensorD& x) { return pow_scalar(x, 2.0); }, -1.5, 1.5, {}},
      {"pow_scalar 0.5", [](const TensorD& x) { return pow_scalar(x, 0.5); }, 0.3, 2.0, {}},
      {"pow_scalar -1.5", [](const TensorD& x) { return pow_scalar(x, -1.5); }, 0.3, 2.0, {}},
      {"pow_scalar 1", [](const TensorD& x) { return pow_scalar(x, 1.0); }, -1.5, 1.5, {}},
      {"square", [](const TensorD& x) { return square(x); }, -2.0, 2.0, {}},
      {"sqrt", [](const TensorD& x) { return mf::sqrt(x); }, 0.3, 2.0, {}},
      {"exp", [](const TensorD& x) { return mf::exp(x); }, -2.0, 2.0, {}},
      {"log", [](const TensorD& x) { return mf::log(x); }, 0.3, 2.0, {}},
      {"abs", [](const TensorD& x) { return mf::abs(x); }, -2.0, 2.0, {0.0}},
      {"clamp", [](const TensorD& x) { return clamp(x, -0.5, 0.75); }, -2.0, 2.0, {-0.5, 0.75}},
      {"sin", [](const TensorD& x) { return mf::sin(x); }, -3.0, 3.0, {}},
      {"cos", [](const TensorD& x) { return mf::cos(x); }, -3.0, 3.0, {}},
      {"relu", [](const TensorD& x) { return relu(x); }, -2.0, 2.0, {0.0}},
      {"gelu", [](const TensorD& x) { return gelu(x); }, -5.0, 5.0, {}},
      {"silu", [](const TensorD& x) { return silu(x); }, -6.0, 6.0, {}},
      {"tanh", [](const TensorD& x) { return mf::tanh(x); }, -3.0, 3.0, {}},
      {"sigmoid", [](const TensorD& x) { return sigmoid(x); }, -6.0, 6.0, {}},
  };
  uint64_t seed = 300;
  for (const Case& c : cases) {
    INFO("c.name: " << std::string(c.name));
    TensorD x = test::random_input({3, 7}, seed++, c.lo, c.hi);
    push_away_from(x, c.kinks, 0.05);
    CHECK_GRADCHECK([&](const std::vector<TensorD>& in) { return c.f(in[0]); }, std::vector<TensorD>{x});
  }
  // pow with p = 0 is the constant 1 with zero gradient.
  TensorD x = test::random_input({5}, 399);
  TensorD y = pow_scalar(x, 0.0);
  CHECK_ALLCLOSE(y, TensorD::full({5}, 1.0), 0.0, 0.0);
  backward(sum_all(y));
  if (x.grad().defined()) CHECK_ALLCLOSE(x.grad(), TensorD::zeros({5}), 0.0, 0.0);
}

TEST_CASE("elementwise: unary math forward values (float) against <cmath>") {
  const int64_t n = 257;
  const Tensor xp = test::uniform_tensor({n}, 21, 0.01f, 4.0f);   // positive
  const Tensor xs = test::uniform_tensor({n}, 22, -4.0f, 4.0f);   // signed
  auto check = [&](const char* name, const Tensor& y, const Tensor& x, float (*f)(float)) {
    INFO("name: " << std::string(name));
    Tensor ref = Tensor::empty(x.shape());
    for (int64_t i = 0; i < n; ++i) ref.data()[i] = f(x.data()[i]);
    CHECK_ALLCLOSE(y, ref, 0.0, 0.0);
  };
  check("sqrt", mf::sqrt(xp), xp, [](float v) { return std::sqrt(v); });
  check("log", mf::log(xp), xp, [](float v) { return std::log(v); });
  check("abs", mf::abs(xs), xs, [](float v) { return std::fabs(v); });
  check("sin", mf::sin(xs), xs, [](float v) { return std::sin(v); });
  check("cos", mf::cos(xs), xs, [](float v) { return std::cos(v); });
  check("square", square(xs), xs, [](float v) { return v * v; });
  check("relu", relu(xs), xs, [](float v) { return v > 0 ? v : 0.0f; });
  check("clamp", clamp(xs, -1.0f, 2.0f), xs, [](float v) { return std::min(std::max(v, -1.0f), 2.0f); });
  check("pow 1.5", pow_scalar(xp, 1.5f), xp, [](float v) { return std::pow(v, 1.5f); });
  check("add_scalar", add_scalar(xs, 0.3f), xs, [](float v) { return v + 0.3f; });
  check("mul_scalar", mul_scalar(xs, 0.3f), xs, [](float v) { return v * 0.3f; });
  // exp against std::exp within the kernel's stated accuracy (3 ulp)
  Tensor exp_ref = Tensor::empty({n});
  for (int64_t i = 0; i < n; ++i) exp_ref.data()[i] = std::exp(xs.data()[i]);
  CHECK_ALLCLOSE(mf::exp(xs), exp_ref, 0.0, 4e-7);
  // clamp with lo > hi gives hi, as torch.clamp
  CHECK_ALLCLOSE(clamp(xs, 1.0f, -1.0f), Tensor::full({n}, -1.0f), 0.0, 0.0);
}

TEST_CASE("elementwise: special values (inf, NaN) in the float kernels") {
  test::IsaRestore restore;
  const float inf = INFINITY, nan = NAN;
  const float x[6] = {inf, -inf, nan, 0.0f, 100.0f, -100.0f};
  for (Isa isa : available_isas()) {
    INFO("isa_name(isa): " << std::string(isa_name(isa)));
    set_isa_for_testing(isa);
    const Tensor t = Tensor::from({6}, x);
    const Tensor e = mf::exp(t), s = sigmoid(t), th = mf::tanh(t), g = gelu(t), r = relu(t), si = silu(t);
    CHECK(std::isinf(e.at(0)));
    CHECK(e.at(1) == 0.0f);
    CHECK(std::isnan(e.at(2)));
    CHECK(e.at(3) == 1.0f);
    CHECK(std::isinf(e.at(4)));
    CHECK(s.at(0) == 1.0f);
    CHECK(s.at(1) == 0.0f);
    CHECK(std::isnan(s.at(2)));
    CHECK(s.at(3) == 0.5f);
    CHECK(th.at(0) == 1.0f);
    CHECK(th.at(1) == -1.0f);
    CHECK(std::isnan(th.at(2)));
    CHECK(th.at(3) == 0.0f);
    CHECK(std::isnan(g.at(2)));
    CHECK(g.at(3) == 0.0f);
    CHECK(g.at(4) == 100.0f);
    CHECK(std::fabs(g.at(5)) < 1e-30f);
    CHECK(std::isnan(r.at(2)));
    CHECK(std::isnan(si.at(2)));
    CHECK(si.at(4) == 100.0f);
  }
}

// ---------------------------------------------------------------------------------------------
// Against PyTorch.

TEST_CASE("activations: forward and backward match PyTorch (fixture, every ISA level)") {
  test::IsaRestore restore;
  const test::Fixture fx("elementwise.mfx");
  using OpF = std::function<Tensor(const Tensor&)>;
  using OpD = std::function<TensorD(const TensorD&)>;
  struct Act {
    const char* name;
    OpF f;
    OpD d;
  };
  const std::vector<Act> acts = {
      {"gelu", [](const Tensor& x) { return gelu(x); }, [](const TensorD& x) { return gelu(x); }},
      {"silu", [](const Tensor& x) { return silu(x); }, [](const TensorD& x) { return silu(x); }},
      {"sigmoid", [](const Tensor& x) { return sigmoid(x); }, [](const TensorD& x) { return sigmoid(x); }},
      {"tanh", [](const Tensor& x) { return mf::tanh(x); }, [](const TensorD& x) { return mf::tanh(x); }},
  };
  for (const Act& act : acts) {
    INFO("act.name: " << std::string(act.name));
    const TensorD y_ref = fx[std::string(act.name) + ".y"].as_double();
    const TensorD dx_ref = fx[std::string(act.name) + ".dx"].as_double();
    for (Isa isa : available_isas()) {
      INFO("isa_name(isa): " << std::string(isa_name(isa)));
      set_isa_for_testing(isa);
      // float32: forward within 1e-6 relative; backward within 1e-6 relative + 2e-7 absolute
      // (|dx| <= 1.1, and f'(x) from a saved float y, such as y (1 - y), carries float's absolute
      // rounding of y). The 1e-15 absolute term is the reference's own error: torch evaluates
      // gelu as x (1 + erf(x/sqrt2)) / 2 even in float64, which cancels for x < -6 (|y| < 1e-9);
      // the tail's relative accuracy is checked against std::erfc in "kernels: ... accuracy".
      Tensor x = fx["act.x"].as_float();
      x.set_requires_grad(true);
      const Tensor w = fx["act.w"].as_float();
      const Tensor y = act.f(x);
      CHECK_ALLCLOSE(y, y_ref, 1e-15, 1e-6);
      backward(sum_all(mul(y, w)));
      CHECK_ALLCLOSE(x.grad(), dx_ref, 2e-7, 1e-6);
    }
    // float64: the <cmath> path agrees to 1e-12 (+ the reference's 1e-15 above).
    TensorD xd = fx["act.x"].as_double();
    xd.set_requires_grad(true);
    const TensorD yd = act.d(xd);
    CHECK_ALLCLOSE(yd, y_ref, 1e-15, 1e-12);
    backward(sum_all(mul(yd, fx["act.w"].as_double())));
    CHECK_ALLCLOSE(xd.grad(), dx_ref, 1e-15, 1e-12);
  }
}

// ---------------------------------------------------------------------------------------------
// Kernels: each ISA level against the scalar level and the double reference.

namespace {

// Runs `run(out, in0, in1, n)` (a generic lambda, called with float* and double*) for every
// awkward length and ISA level. in0 in [lo, hi), in1 in [-1, 1), out starts random in [-1, 1) (the
// backward kernels accumulate into it). Float results must equal the scalar ISA's bit for bit when
// `exact`, else agree with it to 8 ulp-ish (1e-6 relative + atol); all must agree with the double
// path to atol + rtol.
template <class Run>
void check_kernel(const char* name, const Run& run, float lo, float hi, double atol, double rtol, bool exact) {
  test::IsaRestore restore;
  INFO("name: " << std::string(name));
  uint64_t seed = 1000;
  for (int64_t n : test::kAwkwardSizes) {
    CAPTURE(n);
    const std::vector<float> in0 = test::uniform_floats(n, seed++, lo, hi);
    const std::vector<float> in1 = test::uniform_floats(n, seed++, -1.0f, 1.0f);
    const std::vector<float> out0 = test::uniform_floats(n, seed++, -1.0f, 1.0f);
    std::vector<double> ref = to_double(out0);
    const std::vector<double> in0d = to_double(in0), in1d = to_double(in1);
    run(ref.data(), in0d.data(), in1d.data(), n);
    set_isa_for_testing(Isa::Scalar);
    std::vector<float> scalar = out0;
    run(scalar.data(), in0.data(), in1.data(), n);
    for (Isa isa : available_isas()) {
      INFO("isa_name(isa): " << std::string(isa_name(isa)));
      set_isa_for_testing(isa);
      std::vector<float> got = out0;
      run(got.data(), in0.data(), in1.data(), n);
      if (exact) CHECK(std::memcmp(got.data(), scalar.data(), sizeof(float) * n) == 0);
      else CHECK_ALLCLOSE_ARRAYS(got.data(), scalar.data(), n, atol, 1e-6);
      CHECK_ALLCLOSE_ARRAYS(got.data(), ref.data(), n, atol, rtol);
    }
  }
}

}  // namespace

TEST_CASE("kernels: activation forward/backward, every ISA level vs scalar and double, awkward sizes") {
  // Tolerances against double: forward 1e-6 relative (+1e-30 absolute); backward outputs are
  // out0 + dy f'(x) with |out| <= ~2, so 2.5e-7 absolute.
  check_kernel("relu_forward", [](auto* y, const auto* x, const auto*, int64_t n) { relu_forward(y, x, n); },
               -3, 3, 0.0, 0.0, true);
  check_kernel("relu_backward", [](auto* dx, const auto* x, const auto* dy, int64_t n) { relu_backward(dx, dy, x, n); },
               -3, 3, 1.2e-7, 0.0, false);
  check_kernel("gelu_forward", [](auto* y, const auto* x, const auto*, int64_t n) { gelu_forward(y, x, n); },
               -9, 9, 1e-30, 1e-6, false);
  check_kernel("gelu_backward", [](auto* dx, const auto* x, const auto* dy, int64_t n) { gelu_backward(dx, dy, x, n); },
               -9, 9, 2.5e-7, 1e-6, false);
  check_kernel("silu_forward", [](auto* y, const auto* x, const auto*, int64_t n) { silu_forward(y, x, n); },
               -20, 20, 1e-30, 1e-6, false);
  check_kernel("silu_backward", [](auto* dx, const auto* x, const auto* dy, int64_t n) { silu_backward(dx, dy, x, n); },
               -20, 20, 2.5e-7, 1e-6, false);
  check_kernel("tanh_forward", [](auto* y, const auto* x, const auto*, int64_t n) { tanh_forward(y, x, n); },
               -5, 5, 1e-30, 1e-6, false);
  check_kernel("tanh_backward", [](auto* dx, const auto* y, const auto* dy, int64_t n) { tanh_backward(dx, dy, y, n); },
               -1, 1, 2.5e-7, 1e-6, false);
  check_kernel("sigmoid_forward", [](auto* y, const auto* x, const auto*, int64_t n) { sigmoid_forward(y, x, n); },
               -20, 20, 1e-30, 1e-6, false);
  check_kernel("sigmoid_backward",
               [](auto* dx, const auto* y, const auto* dy, int64_t n) { sigmoid_backward(dx, dy, y, n); }, 0, 1,
               2.5e-7, 1e-6, false);
  check_kernel("exp_forward", [](auto* y, const auto* x, const auto*, int64_t n) { exp_forward(y, x, n); }, -80, 80,
               1e-30, 4e-7, false);
  check_kernel("exp_backward", [](auto* dx, const auto* y, const auto* dy, int64_t n) { exp_backward(dx, dy, y, n); },
               0, 3, 2.5e-7, 1e-6, false);
  check_kernel("erf_forward", [](auto* y, const auto* x, const auto*, int64_t n) { erf_forward(y, x, n); }, -5, 5,
               1.5e-7, 0.0, false);
  check_kernel("accumulate", [](auto* dx, const auto* g, const auto*, int64_t n) { accumulate(dx, g, n); }, -3, 3,
               1.2e-7, 0.0, true);
  check_kernel("accumulate_scaled",
               [](auto* dx, const auto* g, const auto*, int64_t n) {
                 using T = std::remove_cv_t<std::remove_reference_t<decltype(*g)>>;
                 accumulate_scaled(dx, g, T(-0.3), n);
               },
               -3, 3, 2.5e-7, 0.0, false);
}

TEST_CASE("kernels: binary forward/backward over broadcast layouts, every ISA level, awkward sizes") {
  // Layouts over [rows, n]: flat contiguous/contiguous, a row broadcast of b, a column broadcast
  // of b (one value per row), a scalar a.
  test::IsaRestore restore;
  const BinaryOp ops[] = {BinaryOp::Add, BinaryOp::Sub, BinaryOp::Mul, BinaryOp::Div};
  uint64_t seed = 2000;
  for (int64_t n : test::kAwkwardSizes) {
    const int64_t rows = 3;
    std::vector<BroadcastLayout> layouts;
    layouts.push_back(flat_layout(rows * n, 1, 1));
    BroadcastLayout row{};  // b[n] against a[rows, n]
    row.ndim = 2;
    row.dims[0] = rows, row.dims[1] = n;
    row.a_strides[0] = n, row.a_strides[1] = 1;
    row.b_strides[0] = 0, row.b_strides[1] = 1;
    layouts.push_back(row);
    BroadcastLayout col = row;  // b[rows, 1] against a[rows, n]
    col.b_strides[0] = 1, col.b_strides[1] = 0;
    layouts.push_back(col);
    layouts.push_back(flat_layout(rows * n, 0, 1));  // a is one value
    const std::vector<float> a = test::uniform_floats(rows * n, seed++, -2, 2);
    const std::vector<float> b = test::uniform_floats(rows * n, seed++, 0.5f, 2);  // away from 0
    const std::vector<float> g = test::uniform_floats(rows * n, seed++, -1, 1);
    const std::vector<float> init = test::uniform_floats(rows * n, seed++, -1, 1);
    const std::vector<double> ad = to_double(a), bd = to_double(b), gd = to_double(g);
    for (const BinaryOp op : ops)
      for (size_t li = 0; li < layouts.size(); ++li) {
        CAPTURE(n);
        CAPTURE(static_cast<int>(op));
        CAPTURE(li);
        const BroadcastLayout& L = layouts[li];
        const int64_t total = rows * n;
        // double reference
        std::vector<double> fwd_ref(total), da_ref = to_double(init), db_ref = to_double(init);
        binary_forward(op, fwd_ref.data(), ad.data(), bd.data(), L);
        binary_backward_a(op, da_ref.data(), gd.data(), bd.data(), L);
        binary_backward_b(op, db_ref.data(), gd.data(), ad.data(), bd.data(), L);
        std::vector<float> fwd_scalar(total);
        set_isa_for_testing(Isa::Scalar);
        binary_forward(op, fwd_scalar.data(), a.data(), b.data(), L);
        for (Isa isa : available_isas()) {
          INFO("isa_name(isa): " << std::string(isa_name(isa)));
          set_isa_for_testing(isa);
          std::vector<float> fwd(total), da = init, db = init;
          binary_forward(op, fwd.data(), a.data(), b.data(), L);
          binary_backward_a(op, da.data(), g.data(), b.data(), L);
          binary_backward_b(op, db.data(), g.data(), a.data(), b.data(), L);
          // one rounding per element: every ISA level gives the same bits, and the double path
          // rounded to float.
          CHECK(std::memcmp(fwd.data(), fwd_scalar.data(), sizeof(float) * total) == 0);
          std::vector<float> fwd_ref_rounded(fwd_ref.begin(), fwd_ref.end());
          CHECK(std::memcmp(fwd.data(), fwd_ref_rounded.data(), sizeof(float) * total) == 0);
          CHECK_ALLCLOSE_ARRAYS(da.data(), da_ref.data(), total, 5e-7, 1e-6);
          CHECK_ALLCLOSE_ARRAYS(db.data(), db_ref.data(), total, 5e-7, 1e-6);
        }
      }
  }
}

TEST_CASE("kernels: erf and activation accuracy on dense grids (every ISA level)") {
  // The bounds stated in core/kernels/isa_elementwise.cpp.
  test::IsaRestore restore;
  const int64_t n = 200001;
  std::vector<float> x(n), y(n);
  for (Isa isa : available_isas()) {
    INFO("isa_name(isa): " << std::string(isa_name(isa)));
    set_isa_for_testing(isa);
    auto max_error = [&](float lo, float hi, void (*kernel)(float*, const float*, int64_t), double (*ref)(double),
                         bool relative) {
      for (int64_t i = 0; i < n; ++i) x[i] = lo + (hi - lo) * static_cast<float>(i) / static_cast<float>(n - 1);
      kernel(y.data(), x.data(), n);
      double worst = 0;
      for (int64_t i = 0; i < n; ++i) {
        const double r = ref(static_cast<double>(x[i]));
        const double err = std::fabs(static_cast<double>(y[i]) - r) / (relative && r != 0.0 ? std::fabs(r) : 1.0);
        if (!(err <= worst)) worst = err;
      }
      return worst;
    };
    const double erf_abs = max_error(-6, 6, erf_forward<float>, [](double v) { return std::erf(v); }, false);
    const double exp_rel = max_error(-87, 88, exp_forward<float>, [](double v) { return std::exp(v); }, true);
    const double tanh_rel = max_error(-10, 10, tanh_forward<float>, [](double v) { return std::tanh(v); }, true);
    const double sigmoid_rel =
        max_error(-30, 30, sigmoid_forward<float>, [](double v) { return 1 / (1 + std::exp(-v)); }, true);
    const double silu_rel =
        max_error(-30, 30, silu_forward<float>, [](double v) { return v / (1 + std::exp(-v)); }, true);
    const double gelu_rel =
        max_error(-13, 13, gelu_forward<float>, [](double v) { return 0.5 * v * std::erfc(-v / std::sqrt(2.0)); }, true);
    INFO("erf abs " << erf_abs << ", exp rel " << exp_rel << ", tanh rel " << tanh_rel << ", sigmoid rel "
                    << sigmoid_rel << ", silu rel " << silu_rel << ", gelu rel " << gelu_rel);
    CHECK(erf_abs <= 1.5e-7);
    CHECK(exp_rel <= 2.5e-7);
    CHECK(tanh_rel <= 2.5e-7);
    CHECK(sigmoid_rel <= 3.6e-7);
    CHECK(silu_rel <= 3.6e-7);
    CHECK(gelu_rel <= 6e-7);
  }
}

TEST_CASE("kernels: an element's result does not depend on where its range starts or ends") {
  // The property that makes the chunked parallel loops thread-count independent.
  test::IsaRestore restore;
  const int64_t n = 1000;
  const std::vector<float> x = test::uniform_floats(n, 77, -8, 8);
  const std::vector<float> dy = test::uniform_floats(n, 78, -1, 1);
  using Fwd = void (*)(float*, const float*, int64_t);
  using Bwd = void (*)(float*, const float*, const float*, int64_t);
  const std::pair<const char*, Fwd> fwds[] = {{"gelu", gelu_forward<float>},     {"silu", silu_forward<float>},
                                              {"tanh", tanh_forward<float>},     {"sigmoid", sigmoid_forward<float>},
                                              {"exp", exp_forward<float>},       {"erf", erf_forward<float>}};
  const std::pair<const char*, Bwd> bwds[] = {{"gelu", gelu_backward<float>}, {"silu", silu_backward<float>}};
  const std::pair<int64_t, int64_t> ranges[] = {{1, 17}, {5, 33}, {13, 100}, {999, 1}, {3, 990}};
  for (Isa isa : available_isas()) {
    INFO("isa_name(isa): " << std::string(isa_name(isa)));
    set_isa_for_testing(isa);
    for (const auto& entry : fwds) {
      const auto& name = entry.first;
      const auto& f = entry.second;
      INFO("name: " << std::string(name));
      std::vector<float> whole(n), part(n);
      f(whole.data(), x.data(), n);
      for (const auto& [begin, len] : ranges) {
        f(part.data() + begin, x.data() + begin, len);
        CHECK(std::memcmp(part.data() + begin, whole.data() + begin, sizeof(float) * len) == 0);
      }
    }
    for (const auto& entry : bwds) {
      const auto& name = entry.first;
      const auto& f = entry.second;
      INFO("name: " << std::string(name));
      std::vector<float> whole(n, 0.0f), part(n, 0.0f);
      f(whole.data(), dy.data(), x.data(), n);
      for (const auto& [begin, len] : ranges) {
        std::fill(part.begin(), part.end(), 0.0f);
        f(part.data() + begin, dy.data() + begin, x.data() + begin, len);
        CHECK(std::memcmp(part.data() + begin, whole.data() + begin, sizeof(float) * len) == 0);
      }
    }
  }
}

TEST_CASE("elementwise: bit-identical results with 1 and 2 threads (large ops, forward and backward)") {
  test::ThreadRestore restore_threads;
  test::IsaRestore restore_isa;
  // Sizes above worth_parallel() so the pool really splits the work.
  const Tensor a = test::uniform_tensor({300, 1001}, 31, -4, 4);
  const Tensor b_row = test::uniform_tensor({1001}, 32, 0.5f, 2);
  const Tensor b_col = test::uniform_tensor({300, 1}, 33, 0.5f, 2);
  auto run = [&]() {
    std::vector<std::vector<float>> out;
    Tensor x = a.clone().detach();
    x.set_requires_grad(true);
    Tensor r = b_row.clone().detach();
    r.set_requires_grad(true);
    Tensor c = b_col.clone().detach();
    c.set_requires_grad(true);
    Tensor y = add(mul(gelu(x), r), div(silu(x), c));
    y = sub(mf::tanh(y), sigmoid(mf::exp(mul_scalar(y, 0.1f))));
    Tensor loss = sum_all(mul(y, a));
    backward(loss);
    for (const Tensor& t : {y, x.grad(), r.grad(), c.grad(), loss})
      out.emplace_back(t.contiguous().data(), t.contiguous().data() + t.numel());
    return out;
  };
  test::check_same_bits_on_1_and_2_threads(run);
}

TEST_CASE("elementwise: shape errors name the op and both shapes") {
  const Tensor a = Tensor::zeros({2, 3});
  const Tensor b = Tensor::zeros({4});
  const std::pair<const char*, std::function<Tensor()>> calls[] = {
      {"add", [&] { return add(a, b); }},
      {"sub", [&] { return sub(a, b); }},
      {"mul", [&] { return a * b; }},
      {"div", [&] { return div(b, a); }},
  };
  for (const auto& entry : calls) {
    const auto& op = entry.first;
    const auto& call = entry.second;
    INFO("op: " << std::string(op));
    try {
      call();
      FAIL("expected ShapeError");
    } catch (const ShapeError& e) {
      const std::string m = e.what();
      CHECK(m.find(op) != std::string::npos);
      CHECK(m.find("[2, 3]") != std::string::npos);
      CHECK(m.find("[4]") != std::string::npos);
    }
  }
  CHECK_THROWS_AS(add(Tensor::zeros({2, 3, 4}), Tensor::zeros({2, 4, 1})), ShapeError);
  CHECK_THROWS_AS(broadcast_shapes("test", Shape{5, 1}, Shape{4, 2}), ShapeError);
  CHECK(add(Tensor::zeros({0, 3}), Tensor::zeros({3})).shape() == Shape{0, 3});
}
