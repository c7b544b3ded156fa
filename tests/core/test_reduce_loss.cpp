// Reductions and losses (core/ops/reduce.h, core/ops/loss.h) and the sum kernels:
//  - gradients by double-precision central differences (sum / mean on every axis, keepdim,
//    sum_all / mean_all, cumsum, smooth_l1 with |d| on both sides of beta, mse);
//  - values against a naive loop and against PyTorch (tests/fixtures/elementwise.mfx);
//  - sum kernels on awkward lengths for every ISA level against the double reference;
//  - bit-identical results with 1 and 2 threads; errors name the op and the shapes.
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
#include "core/ops/loss.h"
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

// Naive sum over one axis of a contiguous double tensor (reference for values).
TensorD naive_sum(const TensorD& x, int axis, bool keepdim) {
  const Shape& s = x.shape();
  int64_t outer = 1, inner = 1;
  for (int i = 0; i < axis; ++i) outer *= s[i];
  for (int i = axis + 1; i < s.ndim; ++i) inner *= s[i];
  Shape out;
  for (int i = 0; i < s.ndim; ++i) {
    if (i != axis) out.push_back(s[i]);
    else if (keepdim) out.push_back(1);
  }
  TensorD y = TensorD::zeros(out);
  for (int64_t o = 0; o < outer; ++o)
    for (int64_t k = 0; k < s[axis]; ++k)
      for (int64_t i = 0; i < inner; ++i) y.data()[o * inner + i] += x.data()[(o * s[axis] + k) * inner + i];
  return y;
}

}  // namespace

TEST_CASE("reduce: sum and mean along an axis, values and gradients") {
  // tolerances: gradcheck defaults (eps 1e-6, atol 1e-5, rtol 1e-3); values to 1e-14.
  TensorD x = test::random_input({2, 3, 4}, 1);
  for (int axis : {0, 1, 2, -1, -2, -3})
    for (bool keepdim : {false, true}) {
      CAPTURE(axis);
      CAPTURE(keepdim);
      const int a = axis < 0 ? axis + 3 : axis;
      const TensorD s = sum(x, axis, keepdim);
      const TensorD ref = naive_sum(x, a, keepdim);
      CHECK(s.shape() == ref.shape());
      CHECK_ALLCLOSE(s, ref, 1e-14, 1e-14);
      const TensorD m = mean(x, axis, keepdim);
      CHECK_ALLCLOSE(m, mul_scalar(ref, 1.0 / static_cast<double>(x.size(a))), 1e-14, 1e-14);
      CHECK_GRADCHECK([&](const std::vector<TensorD>& in) { return sum(in[0], axis, keepdim); }, std::vector<TensorD>{x});
      CHECK_GRADCHECK([&](const std::vector<TensorD>& in) { return mean(in[0], axis, keepdim); }, std::vector<TensorD>{x});
    }
  // a strided view as input
  CHECK_GRADCHECK([](const std::vector<TensorD>& in) { return sum(in[0].transpose_last2(), 1); }, std::vector<TensorD>{x});
  // 1-D input reduces to 0-dim
  TensorD v = test::random_input({5}, 2);
  CHECK(sum(v, 0).ndim() == 0);
  CHECK(sum(v, 0, true).shape() == Shape{1});
}

TEST_CASE("reduce: sum_all and mean_all, values and gradients") {
  // tolerances: gradcheck defaults (eps 1e-6, atol 1e-5, rtol 1e-3)
  TensorD x = test::random_input({3, 5, 2}, 3);
  double ref = 0;
  for (int64_t i = 0; i < x.numel(); ++i) ref += x.data()[i];
  const TensorD s = sum_all(x), m = mean_all(x);
  CHECK(s.ndim() == 0);
  CHECK(s.item() == doctest::Approx(ref).epsilon(1e-14));
  CHECK(m.item() == doctest::Approx(ref / 30).epsilon(1e-14));
  CHECK_GRADCHECK([](const std::vector<TensorD>& in) { return sum_all(in[0]); }, std::vector<TensorD>{x});
  CHECK_GRADCHECK([](const std::vector<TensorD>& in) { return mean_all(in[0]); }, std::vector<TensorD>{x});
  CHECK_GRADCHECK([](const std::vector<TensorD>& in) { return mean_all(in[0].transpose_last2()); }, std::vector<TensorD>{x});
  // empty input: sum 0, mean NaN (as torch)
  CHECK(sum_all(Tensor::zeros({0, 4})).item() == 0.0f);
  CHECK(std::isnan(mean_all(Tensor::zeros({0, 4})).item()));
}

TEST_CASE("reduce: cumsum values and gradients, and against PyTorch") {
  // tolerances: gradcheck defaults (eps 1e-6, atol 1e-5, rtol 1e-3)
  TensorD x = test::random_input({2, 3, 4}, 4);
  for (int axis : {0, 1, 2, -1}) {
    CAPTURE(axis);
    CHECK_GRADCHECK([&](const std::vector<TensorD>& in) { return cumsum(in[0], axis); }, std::vector<TensorD>{x});
  }
  // float32 against torch's float64: sums of up to 17 terms of magnitude < 1 (atol 1e-6);
  // float64 path to 1e-13.
  const test::Fixture fx("elementwise.mfx");
  const TensorD w = fx["cumsum.w"].as_double();
  for (int axis : {0, 1, 2}) {
    CAPTURE(axis);
    const std::string tag = "cumsum.axis" + std::to_string(axis);
    Tensor xf = fx["cumsum.x"].as_float();
    xf.set_requires_grad(true);
    const Tensor yf = cumsum(xf, axis);
    CHECK_ALLCLOSE(yf, fx[tag + ".y"].as_double(), 1e-6, 1e-6);
    backward(sum_all(mul(yf, fx["cumsum.w"].as_float())));
    CHECK_ALLCLOSE(xf.grad(), fx[tag + ".dx"].as_double(), 1e-6, 1e-6);
    TensorD xd = fx["cumsum.x"].as_double();
    xd.set_requires_grad(true);
    const TensorD yd = cumsum(xd, axis - 3);  // negative axis, same dim
    CHECK_ALLCLOSE(yd, fx[tag + ".y"].as_double(), 1e-13, 1e-13);
    backward(sum_all(mul(yd, w)));
    CHECK_ALLCLOSE(xd.grad(), fx[tag + ".dx"].as_double(), 1e-13, 1e-13);
  }
}

TEST_CASE("loss: smooth_l1 and mse gradients to both arguments (double, finite differences)") {
  // tolerances: gradcheck defaults (eps 1e-6, atol 1e-5, rtol 1e-3). |pred - target| spans
  // [0, 4): both sides of beta; entries within 1e-3 of +-beta are moved off the seam.
  TensorD pred = test::random_input({3, 7}, 5, -2.0, 2.0);
  TensorD target = test::random_input({3, 7}, 6, -2.0, 2.0);
  for (double beta : {1.0, 0.5}) {
    CAPTURE(beta);
    int inside = 0, outside = 0;
    for (int64_t i = 0; i < pred.numel(); ++i) {
      const double d = pred.data()[i] - target.data()[i];
      if (std::fabs(std::fabs(d) - beta) < 1e-3) pred.data()[i] += 0.01;
      (std::fabs(pred.data()[i] - target.data()[i]) < beta ? inside : outside)++;
    }
    CHECK(inside > 0);
    CHECK(outside > 0);
    CHECK_GRADCHECK([&](const std::vector<TensorD>& in) { return smooth_l1_loss(in[0], in[1], beta); },
                    (std::vector<TensorD>{pred, target}));
  }
  CHECK_GRADCHECK([](const std::vector<TensorD>& in) { return smooth_l1_loss(in[0], in[1], 0.0); },
                  (std::vector<TensorD>{pred, target}));
  CHECK_GRADCHECK([](const std::vector<TensorD>& in) { return mse_loss(in[0], in[1]); },
                  (std::vector<TensorD>{pred, target}));
  // target frozen; pred a strided view
  const TensorD frozen = target.detach();
  CHECK_GRADCHECK([&](const std::vector<TensorD>& in) { return mse_loss(in[0], frozen); }, std::vector<TensorD>{pred});
  CHECK_GRADCHECK(
      [&](const std::vector<TensorD>& in) { return smooth_l1_loss(in[0].transpose_last2(), frozen.transpose_last2()); },
      std::vector<TensorD>{pred});
  // the same tensor as pred and target: zero loss, zero gradient
  TensorD same = test::random_input({4}, 7);
  const TensorD l = mse_loss(same, same);
  CHECK(l.item() == 0.0);
  backward(l);
  CHECK_ALLCLOSE(same.grad(), TensorD::zeros({4}), 0.0, 0.0);
}

TEST_CASE("loss: smooth_l1 and mse match PyTorch (fixture, float32 and float64)") {
  const test::Fixture fx("elementwise.mfx");
  const std::pair<const char*, double> betas[] = {{"1", 1.0}, {"0_5", 0.5}, {"0", 0.0}};
  auto run = [&](auto tag_value, const std::string& tag, auto loss_fn, double atol, double rtol) {
    using TT = decltype(tag_value);
    const auto load = [](const test::FixtureArray& a) {
      if constexpr (std::is_same_v<TT, float>) return a.as_float();
      else return a.as_double();
    };
    auto pred = load(fx["loss.pred"]);
    auto target = load(fx["loss.target"]);
    pred.set_requires_grad(true);
    target.set_requires_grad(true);
    const auto loss = loss_fn(pred, target);
    CHECK(loss.ndim() == 0);
    // (the fixture stores the 0-dim loss as [1]: numpy's ascontiguousarray makes it 1-D)
    CHECK_ALLCLOSE(loss.detach().reshape({1}), fx[tag + ".loss"].as_double(), atol, rtol);
    backward(loss);
    CHECK_ALLCLOSE(pred.grad(), fx[tag + ".dpred"].as_double(), atol, rtol);
    CHECK_ALLCLOSE(target.grad(), fx[tag + ".dtarget"].as_double(), atol, rtol);
  };
  // float32: a mean of 132 terms below 4 (1e-6 relative + 1e-7 absolute); float64: 1e-13.
  for (const auto& entry : betas) {  // (clang 14 cannot capture a structured binding in INFO)
    const auto& tag = entry.first;
    const auto& beta = entry.second;
    INFO("tag: " << std::string(tag));
    const double b = beta;
    run(0.0f, std::string("smooth_l1.beta") + tag, [b](const Tensor& p, const Tensor& t) {
      return smooth_l1_loss(p, t, static_cast<float>(b)); }, 1e-7, 1e-6);
    run(0.0, std::string("smooth_l1.beta") + tag, [b](const TensorD& p, const TensorD& t) {
      return smooth_l1_loss(p, t, b); }, 1e-15, 1e-13);
  }
  run(0.0f, "mse", [](const Tensor& p, const Tensor& t) { return mse_loss(p, t); }, 1e-7, 1e-6);
  run(0.0, "mse", [](const TensorD& p, const TensorD& t) { return mse_loss(p, t); }, 1e-15, 1e-13);
}

TEST_CASE("kernels: sums on awkward sizes, every ISA level vs the double reference") {
  // |float sum - exact| <= 1e-6 * sum |x| (a few roundings of partial sums for these sizes).
  test::IsaRestore restore;
  uint64_t seed = 500;
  for (int64_t n : test::kAwkwardSizes) {
    CAPTURE(n);
    const std::vector<float> x = test::uniform_floats(n, seed++, -1, 1);
    double exact = 0, magnitude = 0;
    for (float v : x) {
      exact += v;
      magnitude += std::fabs(v);
    }
    const std::vector<double> xd(x.begin(), x.end());
    CHECK(sum_contiguous(xd.data(), n) == doctest::Approx(exact).epsilon(1e-15));
    // rows x n with inner 1 (row sums) and 5 x n viewed as [5, n] summed over axis 0 (columns)
    const int64_t rows = 5;
    const std::vector<float> m = test::uniform_floats(rows * n, seed++, -1, 1);
    std::vector<double> row_ref(rows, 0.0), col_ref(n, 0.0), row_mag(rows, 0.0), col_mag(n, 0.0);
    for (int64_t r = 0; r < rows; ++r)
      for (int64_t c = 0; c < n; ++c) {
        row_ref[r] += m[r * n + c];
        row_mag[r] += std::fabs(m[r * n + c]);
        col_ref[c] += m[r * n + c];
        col_mag[c] += std::fabs(m[r * n + c]);
      }
    set_isa_for_testing(Isa::Scalar);
    const float scalar_sum = sum_contiguous(x.data(), n);
    std::vector<float> scalar_cols(n);
    sum_axis_forward(scalar_cols.data(), m.data(), int64_t{1}, rows, n);
    for (Isa isa : available_isas()) {
      INFO("isa_name(isa): " << std::string(isa_name(isa)));
      set_isa_for_testing(isa);
      const float s = sum_contiguous(x.data(), n);
      CHECK(std::fabs(s - exact) <= 1e-6 * magnitude);
      // other ISA levels sum in other trees: equal to the scalar level up to those roundings
      CHECK(std::fabs(s - scalar_sum) <= 2e-6 * magnitude);
      std::vector<float> row_sums(rows), col_sums(n);
      sum_axis_forward(row_sums.data(), m.data(), rows, n, int64_t{1});
      sum_axis_forward(col_sums.data(), m.data(), int64_t{1}, rows, n);
      for (int64_t r = 0; r < rows; ++r) CHECK(std::fabs(row_sums[r] - row_ref[r]) <= 1e-6 * row_mag[r]);
      for (int64_t c = 0; c < n; ++c) CHECK(std::fabs(col_sums[c] - col_ref[c]) <= 1e-6 * col_mag[c]);
      // column sums add rows in order at every level: the same bits as the scalar level
      if (n > 1) CHECK(std::memcmp(col_sums.data(), scalar_cols.data(), sizeof(float) * n) == 0);
      // a row sum is the same computation as sum_contiguous of that row
      for (int64_t r = 0; r < rows; ++r) CHECK(row_sums[r] == sum_contiguous(m.data() + r * n, n));
    }
  }
  // beyond one block (kSumBlock = 4096) the block partials are folded in order
  const int64_t big = 3 * 4096 + 77;
  const std::vector<float> x = test::uniform_floats(big, 9, 0, 1);
  double exact = 0;
  for (float v : x) exact += v;
  for (Isa isa : available_isas()) {
    set_isa_for_testing(isa);
    CHECK(std::fabs(sum_contiguous(x.data(), big) - exact) <= 1e-6 * exact);
  }
}

TEST_CASE("reduce/loss: bit-identical results with 1 and 2 threads") {
  test::ThreadRestore restore_threads;
  test::IsaRestore restore_isa;
  const Tensor big = test::uniform_tensor({1000003}, 41);
  const Tensor wide = test::uniform_tensor({3, 100000}, 42);  // row sums longer than one block
  const Tensor tall = test::uniform_tensor({100000, 3}, 43);  // column sums, inner 3
  const Tensor grid = test::uniform_tensor({40, 900, 7}, 44);
  const Tensor target = test::uniform_tensor({40, 900, 7}, 45);
  auto run = [&]() {
    std::vector<std::vector<float>> out;
    auto keep = [&](const Tensor& t) {
      const Tensor c = t.contiguous();
      out.emplace_back(c.data(), c.data() + c.numel());
    };
    keep(sum_all(big));
    keep(mean_all(big));
    keep(sum(wide, 1));
    keep(sum(tall, 0));
    keep(mean(grid, 1));
    keep(sum(grid, 0));
    keep(sum(grid, -1, true));
    keep(cumsum(grid, 1));
    Tensor x = grid.clone().detach();
    x.set_requires_grad(true);
    Tensor t = target.clone().detach();
    t.set_requires_grad(true);
    const Tensor l1 = smooth_l1_loss(x, t, 0.5f), l2 = mse_loss(x, t);
    const Tensor l3 = sum_all(mul(cumsum(x, 1), t)), l4 = mean_all(mean(x, 2));
    keep(l1);
    keep(l2);
    backward(add(add(l1, l2), add(l3, l4)));
    keep(x.grad());
    keep(t.grad());
    return out;
  };
  test::check_same_bits_on_1_and_2_threads(run);
}

TEST_CASE("reduce/loss: bad arguments throw and name the op and shapes") {
  const Tensor x = Tensor::zeros({2, 3});
  auto expect_message = [](const std::function<void()>& call, std::initializer_list<const char*> parts) {
    try {
      call();
      FAIL("expected ShapeError");
    } catch (const ShapeError& e) {
      const std::string m = e.what();
      for (const char* p : parts) {
        INFO("p: " << std::string(p));
        CHECK(m.find(p) != std::string::npos);
      }
    }
  };
  expect_message([&] { sum(x, 2); }, {"sum", "axis 2", "[2, 3]"});
  expect_message([&] { mean(x, -3); }, {"mean", "axis -3", "[2, 3]"});
  expect_message([&] { cumsum(x, 5); }, {"cumsum", "[2, 3]"});
  expect_message([&] { sum(Tensor::scalar(1.0f), 0); }, {"sum"});
  expect_message([&] { mse_loss(x, Tensor::zeros({3, 2})); }, {"mse_loss", "[2, 3]", "[3, 2]"});
  expect_message([&] { smooth_l1_loss(x, Tensor::zeros({6})); }, {"smooth_l1_loss", "[2, 3]", "[6]"});
  CHECK_THROWS_AS(smooth_l1_loss(x, x, -1.0f), std::invalid_argument);
}
