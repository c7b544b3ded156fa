// Cost matrices and the nearest-neighbour argmin: against the double references, every ISA level
// against scalar on awkward sizes, 1 vs 2 threads bit-identical, ties and errors.
#include <doctest/doctest.h>

#include <cmath>
#include <cstring>
#include <string>
#include <vector>

#include "core/kernels/isa.h"
#include "core/parallel.h"
#include "core/rng.h"
#include "coupling/cost.h"
#include "coupling/kernels.h"
#include "tests/support/check.h"
#include "tests/support/random_data.h"
#include "tests/support/restore_guards.h"

using namespace mf;

namespace {

std::vector<float> normal(Rng& rng, int64_t count, double sd = 1.0) {
  std::vector<float> x(static_cast<size_t>(count));
  for (float& v : x) v = static_cast<float>(sd * rng.normal());
  return x;
}

}  // namespace

TEST_CASE("cost: squared Euclidean and cosine match the double reference") {
  // float accumulation over d <= 40 terms: |error| <= ~d * eps * sum of squares; atol 1e-5,
  // rtol 1e-5 relative to values of order d.
  Rng rng(1);
  const int64_t shapes[][3] = {{1, 1, 1}, {5, 3, 2}, {17, 33, 6}, {64, 65, 12}, {3, 100, 40}};
  for (const auto& s : shapes) {
    const int64_t k = s[0], kt = s[1], d = s[2];
    const std::vector<float> x = normal(rng, k * d), y = normal(rng, kt * d);
    for (const CostMetric metric : {CostMetric::SquaredEuclidean, CostMetric::Cosine}) {
      std::vector<float> fast(k * kt);
      std::vector<double> ref(k * kt);
      pairwise_cost(metric, x.data(), k, y.data(), kt, d, fast.data());
      pairwise_cost_reference(metric, x.data(), k, y.data(), kt, d, ref.data());
      INFO(cost_metric_name(metric), " k = ", k, " k' = ", kt, " d = ", d);
      CHECK_ALLCLOSE_ARRAYS(fast.data(), ref.data(), k * kt, 1e-5, 1e-5);
    }
  }
}

TEST_CASE("cost: cosine special cases (parallel, opposite, orthogonal, zero rows)") {
  const float x[] = {1, 2, 0, 0, 0, 0};  // rows (1, 2, 0) and the zero row
  const float y[] = {2, 4, 0, -1, -2, 0, 0, 0, 5};
  std::vector<float> c(2 * 3);
  cosine_cost(x, 2, y, 3, 3, c.data());
  CHECK(std::fabs(c[0]) <= 1e-6f);  // 1 - <u, u> for a unit u: rounding only
  CHECK(c[1] == doctest::Approx(2.0).epsilon(1e-6));
  CHECK(c[2] == doctest::Approx(1.0).epsilon(1e-6));
  for (int j = 0; j < 3; ++j) CHECK(c[3 + j] == 1.0f);  // a zero row is orthogonal to everything
  for (float v : c) CHECK((v >= 0.0f && v <= 2.0f));
  // Squared Euclidean of a set with itself: exact zeros on the diagonal.
  Rng rng(2);
  const std::vector<float> p = normal(rng, 20 * 7);
  std::vector<float> self(20 * 20);
  sqeuclidean_cost(p.data(), 20, p.data(), 20, 7, self.data());
  for (int i = 0; i < 20; ++i) CHECK(self[i * 20 + i] == 0.0f);
}

TEST_CASE("cost: every ISA level matches the scalar kernels on awkward sizes") {
  // FMA (AVX) vs separate multiply-add (scalar) differ in the last bits: rtol 1e-6 of values of
  // order d; the argmin and the finiteness scan must agree exactly.
  test::IsaRestore restore;
  Rng rng(3);
  for (const int64_t cols : test::kAwkwardSizes) {
    for (const int64_t d : {1, 6, 12}) {
      const int64_t rows = 3;
      const std::vector<float> x = normal(rng, rows * d), yt = normal(rng, d * cols);
      std::vector<float> ref_sq(rows * cols), ref_dot(rows * cols);
      set_isa_for_testing(Isa::Scalar);
      kernels::sqeuclidean_rows(x.data(), yt.data(), rows, cols, d, ref_sq.data());
      kernels::one_minus_dot_rows(x.data(), yt.data(), rows, cols, d, ref_dot.data());
      // Ties: integer-valued costs with repeated minima, plus a negative zero.
      std::vector<float> ties(rows * cols);
      for (float& t : ties) t = static_cast<float>(rng.below(4));
      ties[cols / 2] = -0.0f;
      std::vector<int32_t> ref_arg(rows), ref_arg_real(rows);
      kernels::argmin_rows(ties.data(), rows, cols, ref_arg.data());
      kernels::argmin_rows(ref_sq.data(), rows, cols, ref_arg_real.data());
      std::vector<int32_t> naive(rows);
      rowwise_argmin_reference(ties.data(), rows, cols, naive.data());
      CHECK(ref_arg == naive);
      for (const Isa isa : available_isas()) {
        set_isa_for_testing(isa);
        std::vector<float> sq(rows * cols), dot(rows * cols);
        kernels::sqeuclidean_rows(x.data(), yt.data(), rows, cols, d, sq.data());
        kernels::one_minus_dot_rows(x.data(), yt.data(), rows, cols, d, dot.data());
        std::vector<int32_t> arg(rows), arg_real(rows);
        kernels::argmin_rows(ties.data(), rows, cols, arg.data());
        kernels::argmin_rows(ref_sq.data(), rows, cols, arg_real.data());
        INFO(isa_name(isa), " cols = ", cols, " d = ", d);
        CHECK_ALLCLOSE_ARRAYS(sq.data(), ref_sq.data(), rows * cols, 1e-6 * d, 1e-6);
        CHECK_ALLCLOSE_ARRAYS(dot.data(), ref_dot.data(), rows * cols, 1e-6 * d, 1e-6);
        CHECK(arg == ref_arg);
        CHECK(arg_real == ref_arg_real);
        std::vector<float> bad(ties);
        CHECK(kernels::first_nonfinite(bad.data(), rows * cols) == -1);
        bad[rows * cols - 1] = INFINITY;
        CHECK(kernels::first_nonfinite(bad.data(), rows * cols) == rows * cols - 1);
        bad[cols / 3] = NAN;
        CHECK(kernels::first_nonfinite(bad.data(), rows * cols) == cols / 3);
      }
    }
  }
}

TEST_CASE("cost: bit-identical results with 1 and 2 threads") {
  test::ThreadRestore restore;
  Rng rng(4);
  const int64_t k = 300, kt = 257, d = 12;  // above the parallel threshold
  const std::vector<float> x = normal(rng, k * d), y = normal(rng, kt * d);
  for (const CostMetric metric : {CostMetric::SquaredEuclidean, CostMetric::Cosine}) {
    std::vector<float> one(k * kt), two(k * kt);
    std::vector<int32_t> arg_one(k), arg_two(k);
    set_num_threads(1);
    pairwise_cost(metric, x.data(), k, y.data(), kt, d, one.data());
    rowwise_argmin(one.data(), k, kt, arg_one.data());
    set_num_threads(2);
    pairwise_cost(metric, x.data(), k, y.data(), kt, d, two.data());
    rowwise_argmin(two.data(), k, kt, arg_two.data());
    CHECK(std::memcmp(one.data(), two.data(), sizeof(float) * one.size()) == 0);
    CHECK(arg_one == arg_two);
  }
}

TEST_CASE("cost: tensor form, shapes and errors") {
  Rng rng(5);
  const std::vector<float> xv = normal(rng, 4 * 3), yv = normal(rng, 6 * 3);
  const Tensor x = Tensor::from({4, 3}, xv.data()), y = Tensor::from({6, 3}, yv.data());
  const Tensor c = pairwise_cost(x, y, CostMetric::SquaredEuclidean);
  CHECK(c.shape() == Shape{4, 6});
  std::vector<double> ref(24);
  pairwise_cost_reference(CostMetric::SquaredEuclidean, xv.data(), 4, yv.data(), 6, 3, ref.data());
  CHECK_ALLCLOSE_ARRAYS(c.data(), ref.data(), 24, 1e-5, 1e-5);
  // A strided view gives the same numbers as its contiguous copy.
  const Tensor xt = Tensor::from({3, 4}, xv.data()).transpose_last2();
  CHECK_ALLCLOSE(pairwise_cost(xt, y, CostMetric::Cosine), pairwise_cost(xt.contiguous(), y, CostMetric::Cosine),
                 0.0, 0.0);
  try {
    pairwise_cost(x, Tensor::zeros({6, 2}), CostMetric::SquaredEuclidean);
    FAIL("expected ShapeError");
  } catch (const ShapeError& e) {
    const std::string msg = e.what();
    CHECK(msg.find("pairwise_cost") != std::string::npos);
    CHECK(msg.find("[4, 3]") != std::string::npos);
    CHECK(msg.find("[6, 2]") != std::string::npos);
  }
  float out[4];
  CHECK_THROWS_AS(sqeuclidean_cost(xv.data(), 2, yv.data(), 2, 0, out), std::invalid_argument);
  CHECK_THROWS_AS(rowwise_argmin(out, 2, 0, nullptr), std::invalid_argument);
  CHECK(parse_cost_metric("cosine") == CostMetric::Cosine);
  CHECK(parse_cost_metric("sqeuclidean") == CostMetric::SquaredEuclidean);
  try {
    parse_cost_metric("l1");
    FAIL("expected std::invalid_argument");
  } catch (const std::invalid_argument& e) {
    CHECK(std::string(e.what()).find("sqeuclidean or cosine") != std::string::npos);
  }
}
