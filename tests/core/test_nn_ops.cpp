// NN ops (core/ops/nn.h) and their kernels (core/kernels/nn_kernels.h):
//  - gradient checks in double precision (central differences vs back-propagated one-hots),
//  - forward + backward against PyTorch float64 values (tests/fixtures/gen_nn_ops.py),
//  - every ISA against the scalar reference (and the double kernels) on awkward row lengths,
//  - dropout mask contract, keep rate and expectation; argmin tie rule; misuse errors.
// Thread-count determinism is in test_determinism.cpp.
#include <doctest/doctest.h>

#include <cmath>
#include <cstring>
#include <string>
#include <vector>

#include "core/autograd.h"
#include "core/kernels/isa.h"
#include "core/kernels/nn_kernels.h"
#include "core/ops/nn.h"
#include "core/parallel.h"
#include "tests/support/check.h"
#include "tests/support/fixture.h"
#include "tests/support/gradcheck.h"
#include "tests/support/random_data.h"
#include "tests/support/restore_guards.h"

using namespace mf;

namespace {

using Inputs = std::vector<TensorD>;

TensorD input_without_grad(const Shape& s, uint64_t seed, double lo = -1.0, double hi = 1.0) {
  TensorD t = test::random_input(s, seed, lo, hi);
  t.set_requires_grad(false);
  return t;
}

IndexTensor make_ids(const Shape& s, const std::vector<int32_t>& v) {
  REQUIRE(static_cast<int64_t>(v.size()) == s.numel());
  return IndexTensor::from(s, v.data());
}

template <class T>
BasicTensor<T> fixture_tensor(const test::FixtureArray& a) {
  if constexpr (std::is_same_v<T, float>) return a.as_float();
  else return a.as_double();
}

IndexTensor fixture_ids(const test::FixtureArray& a) {
  IndexTensor t = IndexTensor::empty(a.shape);
  for (size_t i = 0; i < a.data.size(); ++i) t.data()[i] = static_cast<int32_t>(std::lround(a.data[i]));
  return t;
}

bool contains(const std::string& s, const std::string& part) { return s.find(part) != std::string::npos; }

}  // namespace

// ---------------------------------------------------------------------------------------------
// Gradient checks. Tolerances: torch.autograd.gradcheck's defaults, eps 1e-6, atol 1e-5,
// rtol 1e-3 (GradcheckOptions{}), on double inputs in [-1, 1) unless stated.

TEST_CASE("gradcheck: softmax and log_softmax over the last axis") {
  for (Shape s : {Shape{3, 5}, Shape{2, 3, 4}, Shape{7}, Shape{4, 1}}) {
    CAPTURE(s.str());
    CHECK_GRADCHECK([](const Inputs& in) { return softmax(in[0]); }, (Inputs{test::random_input(s, 11, -2, 2)}));
    CHECK_GRADCHECK([](const Inputs& in) { return log_softmax(in[0]); }, (Inputs{test::random_input(s, 12, -2, 2)}));
  }
  // A strided view as input (the contiguous copy keeps the grad path).
  CHECK_GRADCHECK([](const Inputs& in) { return softmax(in[0].transpose_last2()); },
                  (Inputs{test::random_input({3, 4}, 13, -2, 2)}));
}

TEST_CASE("gradcheck: layer_norm with and without gamma / beta") {
  auto x = test::random_input({4, 6}, 21, -2, 2);
  auto gamma = test::random_input({6}, 22, 0.5, 1.5);
  auto beta = test::random_input({6}, 23);
  CHECK_GRADCHECK([](const Inputs& in) { return layer_norm(in[0], in[1], in[2]); }, (Inputs{x, gamma, beta}));
  CHECK_GRADCHECK([](const Inputs& in) { return layer_norm(in[0], TensorD(), TensorD()); }, (Inputs{x}));
  CHECK_GRADCHECK([](const Inputs& in) { return layer_norm(in[0], in[1], TensorD()); }, (Inputs{x, gamma}));
  CHECK_GRADCHECK([](const Inputs& in) { return layer_norm(in[0], TensorD(), in[1]); }, (Inputs{x, beta}));
  // 3-D input, a frozen gamma (x and beta still get gradients), a larger eps.
  auto x3 = test::random_input({2, 3, 5}, 24, -2, 2);
  auto gamma5 = input_without_grad({5}, 25, 0.5, 1.5);
  auto beta5 = test::random_input({5}, 26);
  CHECK_GRADCHECK([](const Inputs& in) { return layer_norm(in[0], in[1], in[2], 1e-3); }, (Inputs{x3, gamma5, beta5}));
}

TEST_CASE("gradcheck: dropout (fixed counter-based mask)") {
  const Rng rng(7, 3);
  auto x = test::random_input({5, 7}, 31);
  CHECK_GRADCHECK([&](const Inputs& in) { return dropout(in[0], 0.3, rng, 11, true); }, (Inputs{x}));
}

TEST_CASE("gradcheck: embedding and index_select0 with repeated ids") {
  const IndexTensor ids = make_ids({2, 4}, {0, 3, 3, 1, 4, 0, 3, 2});
  CHECK_GRADCHECK([&](const Inputs& in) { return embedding(in[0], ids); }, (Inputs{test::random_input({5, 3}, 41)}));
  const IndexTensor idx = make_ids({5}, {2, 0, 2, 3, 2});
  CHECK_GRADCHECK([&](const Inputs& in) { return index_select0(in[0], idx); },
                  (Inputs{test::random_input({4, 2, 3}, 42)}));
}

TEST_CASE("gradcheck: concat, split and stack0") {
  auto a = test::random_input({2, 3}, 51), b = test::random_input({2, 1}, 52), c = test::random_input({2, 4}, 53);
  CHECK_GRADCHECK([](const Inputs& in) { return concat({in[0], in[1], in[2]}, 1); }, (Inputs{a, b, c}));
  CHECK_GRADCHECK([](const Inputs& in) { return concat({in[0], in[1], in[2]}, -1); }, (Inputs{a, b, c}));
  auto r1 = test::random_input({1, 3}, 54), r3 = test::random_input({3, 3}, 55);
  CHECK_GRADCHECK([](const Inputs& in) { return concat({in[0], in[1], in[0]}, 0); }, (Inputs{r1, r3}));  // reused part
  auto frozen = input_without_grad({2, 2}, 56);
  CHECK_GRADCHECK([&](const Inputs& in) { return concat({frozen, in[0]}, 1); }, (Inputs{a}));
  auto v = test::random_input({2, 3, 4}, 57);
  CHECK_GRADCHECK([](const Inputs& in) { return concat({in[0], in[0].transpose_last2().transpose_last2()}, 1); },
                  (Inputs{v}));

  // split: every piece alone, then all pieces recombined out of order.
  auto x = test::random_input({3, 7}, 58);
  for (int k = 0; k < 4; ++k) {
    CAPTURE(k);
    CHECK_GRADCHECK([k](const Inputs& in) { return split(in[0], {2, 0, 4, 1}, 1)[k].contiguous(); }, (Inputs{x}));
  }
  CHECK_GRADCHECK([](const Inputs& in) {
    auto p = split(in[0], {2, 0, 4, 1}, -1);
    return concat({p[3], p[0], p[2], p[1], p[0]}, 1);
  }, (Inputs{x}));
  CHECK_GRADCHECK([](const Inputs& in) { return split(in[0], {1, 2}, 0)[1].contiguous(); }, (Inputs{x}));

  auto s0 = test::random_input({2, 3}, 59), s1 = test::random_input({2, 3}, 60);
  CHECK_GRADCHECK([](const Inputs& in) { return stack0({in[0], in[1], in[0]}); }, (Inputs{s0, s1}));
}

TEST_CASE("gradcheck: cross_entropy (hard targets, ignore_index) and cross_entropy_with_probs") {
  const IndexTensor t = make_ids({5}, {1, -100, 3, 0, 3});
  CHECK_GRADCHECK([&](const Inputs& in) { return cross_entropy(in[0], t); },
                  (Inputs{test::random_input({5, 4}, 61, -2, 2)}));
  // An ignore_index inside the class range (allowed, as in PyTorch).
  const IndexTensor t2 = make_ids({4}, {2, 2, 0, 1});
  CHECK_GRADCHECK([&](const Inputs& in) { return cross_entropy(in[0], t2, 2); },
                  (Inputs{test::random_input({4, 3}, 62, -2, 2)}));
  CHECK_GRADCHECK([](const Inputs& in) { return cross_entropy_with_probs(in[0], in[1]); },
                  (Inputs{test::random_input({3, 5}, 63, -2, 2), test::random_input({3, 5}, 64, 0.05, 1.0)}));
}

// ---------------------------------------------------------------------------------------------
// Against PyTorch (float64 references). double: atol 1e-12, rtol 1e-10. float (inputs rounded to
// float, every ISA): atol 1e-5, rtol 1e-4.

namespace {

template <class T>
void check_against_torch(double atol, double rtol) {
  const test::Fixture fx("nn_ops.mfx");
  auto leaf = [&](const std::string& name) {
    BasicTensor<T> t = fixture_tensor<T>(fx[name]);
    t.set_requires_grad(true);
    return t;
  };
  auto ref = [&](const std::string& name) { return fixture_tensor<T>(fx[name]); };
  {
    INFO("softmax");
    auto x = leaf("softmax.x");
    auto y = softmax(x);
    CHECK_ALLCLOSE(y, ref("softmax.y"), atol, rtol);
    auto dy = ref("softmax.dy");
    backward(y, &dy);
    CHECK_ALLCLOSE(x.grad(), ref("softmax.dx"), atol, rtol);
  }
  {
    INFO("log_softmax");
    auto x = leaf("log_softmax.x");
    auto y = log_softmax(x);
    CHECK_ALLCLOSE(y, ref("log_softmax.y"), atol, rtol);
    auto dy = ref("log_softmax.dy");
    backward(y, &dy);
    CHECK_ALLCLOSE(x.grad(), ref("log_softmax.dx"), atol, rtol);
  }
  {
    INFO("layer_norm with gamma, beta");
    auto x = leaf("layer_norm.x"), gamma = leaf("layer_norm.gamma"), beta = leaf("layer_norm.beta");
    auto y = layer_norm(x, gamma, beta, 1e-5);
    CHECK_ALLCLOSE(y, ref("layer_norm.y"), atol, rtol);
    auto dy = ref("layer_norm.dy");
    backward(y, &dy);
    CHECK_ALLCLOSE(x.grad(), ref("layer_norm.dx"), atol, rtol);
    CHECK_ALLCLOSE(gamma.grad(), ref("layer_norm.dgamma"), atol, rtol);
    CHECK_ALLCLOSE(beta.grad(), ref("layer_norm.dbeta"), atol, rtol);
  }
  {
    INFO("layer_norm without affine parameters");
    auto x = leaf("layer_norm_plain.x");
    auto y = layer_norm(x, BasicTensor<T>(), BasicTensor<T>(), 1e-5);
    CHECK_ALLCLOSE(y, ref("layer_norm_plain.y"), atol, rtol);
    auto dy = ref("layer_norm_plain.dy");
    backward(y, &dy);
    CHECK_ALLCLOSE(x.grad(), ref("layer_norm_plain.dx"), atol, rtol);
  }
  {
    INFO("cross_entropy");
    auto logits = leaf("cross_entropy.logits");
    auto loss = cross_entropy(logits, fixture_ids(fx["cross_entropy.targets"]), -100);
    CHECK(loss.shape() == Shape{});
    // write_mfx stores 0-d arrays as [1] (np.ascontiguousarray promotes them), hence the reshapes.
    CHECK_ALLCLOSE(loss.reshape({1}), ref("cross_entropy.loss"), atol, rtol);
    auto dloss = ref("cross_entropy.dloss").reshape(Shape{});
    backward(loss, &dloss);
    CHECK_ALLCLOSE(logits.grad(), ref("cross_entropy.dlogits"), atol, rtol);
  }
  {
    INFO("cross_entropy_with_probs");
    auto logits = leaf("xent_probs.logits"), probs = leaf("xent_probs.probs");
    auto loss = cross_entropy_with_probs(logits, probs);
    CHECK(loss.shape() == Shape{});
    CHECK_ALLCLOSE(loss.reshape({1}), ref("xent_probs.loss"), atol, rtol);
    auto dloss = ref("xent_probs.dloss").reshape(Shape{});
    backward(loss, &dloss);
    CHECK_ALLCLOSE(logits.grad(), ref("xent_probs.dlogits"), atol, rtol);
    CHECK_ALLCLOSE(probs.grad(), ref("xent_probs.dprobs"), atol, rtol);
  }
}

}  // namespace

TEST_CASE("torch reference: softmax, log_softmax, layer_norm, cross_entropy in double") {
  check_against_torch<double>(1e-12, 1e-10);
}

TEST_CASE("torch reference: the same ops in float on every ISA") {
  test::IsaRestore restore;
  for (Isa isa : available_isas()) {
    const std::string isa_label = isa_name(isa);
    CAPTURE(isa_label);
    set_isa_for_testing(isa);
    check_against_torch<float>(1e-5, 1e-4);
  }
}

// ---------------------------------------------------------------------------------------------
// SIMD bodies vs the scalar reference, on the row lengths that exercise every body / tail split.

namespace {

struct KernelOutputs {
  std::vector<float> softmax_y, softmax_dx, log_softmax_y, log_softmax_dx, lse, lse_dx;
  std::vector<float> ln_y, ln_mean, ln_rstd, ln_dx, ln_dgamma, ln_dbeta, ln_plain_y, ln_plain_dx;
  std::vector<int32_t> argmin;
};

// Inputs for [rows, D]: x in [-5, 5), dy in [-1, 1), gamma in [0.5, 1.5), beta in [-1, 1),
// coef in [-1, 1), distances with a tie for the minimum in every row.
struct KernelInputs {
  int64_t rows, D;
  std::vector<float> x, dy, gamma, beta, coef, dist;
  KernelInputs(int64_t rows_, int64_t D_, uint64_t seed) : rows(rows_), D(D_) {
    const int64_t n = rows * D;
    x = test::uniform_floats(n, seed, -5, 5);
    dy = test::uniform_floats(n, seed + 1, -1, 1);
    gamma = test::uniform_floats(D, seed + 2, 0.5f, 1.5f);
    beta = test::uniform_floats(D, seed + 3, -1, 1);
    coef = test::uniform_floats(rows, seed + 4, -1, 1);
    dist = test::uniform_floats(n, seed + 5, 0, 10);
    for (int64_t r = 0; r < rows; ++r) {  // minimum -1 at two (or one) positions, chosen per row
      const int64_t a = (r * 7) % D, b = D - 1 - (r % D);
      dist[r * D + a] = -1.0f;
      dist[r * D + b] = -1.0f;
    }
  }
};

template <class T>
KernelOutputs run_kernels(const KernelInputs& in) {
  const int64_t rows = in.rows, D = in.D, n = rows * D;
  auto cast = [](const std::vector<float>& v) { return std::vector<T>(v.begin(), v.end()); };
  const std::vector<T> x = cast(in.x), dy = cast(in.dy), gamma = cast(in.gamma), beta = cast(in.beta),
                       coef = cast(in.coef), dist = cast(in.dist);
  std::vector<T> y(n), dx(n, T(0.5)), lse(rows), mean(rows), rstd(rows), dgamma(D, T(0.25)), dbeta(D, T(-0.25));
  KernelOutputs out;
  auto keep = [](const std::vector<T>& v) { return std::vector<float>(v.begin(), v.end()); };

  softmax_forward(y.data(), x.data(), rows, D);
  out.softmax_y = keep(y);
  softmax_backward(dx.data(), dy.data(), y.data(), rows, D);  // accumulates onto 0.5
  out.softmax_dx = keep(dx);

  log_softmax_forward(y.data(), x.data(), rows, D);
  out.log_softmax_y = keep(y);
  std::fill(dx.begin(), dx.end(), T(0.5));
  log_softmax_backward(dx.data(), dy.data(), y.data(), rows, D);
  out.log_softmax_dx = keep(dx);

  logsumexp_forward(lse.data(), x.data(), rows, D);
  out.lse = keep(lse);
  std::fill(dx.begin(), dx.end(), T(0.5));
  softmax_from_lse_accumulate(dx.data(), x.data(), lse.data(), coef.data(), rows, D);
  out.lse_dx = keep(dx);

  layer_norm_forward(y.data(), mean.data(), rstd.data(), x.data(), gamma.data(), beta.data(), rows, D, T(1e-5));
  out.ln_y = keep(y);
  out.ln_mean = keep(mean);
  out.ln_rstd = keep(rstd);
  std::fill(dx.begin(), dx.end(), T(0.5));
  layer_norm_backward_input(dx.data(), dy.data(), x.data(), mean.data(), rstd.data(), gamma.data(), rows, D);
  out.ln_dx = keep(dx);
  layer_norm_backward_params(dgamma.data(), dbeta.data(), dy.data(), x.data(), mean.data(), rstd.data(), rows, D);
  out.ln_dgamma = keep(dgamma);
  out.ln_dbeta = keep(dbeta);

  layer_norm_forward(y.data(), mean.data(), rstd.data(), x.data(), nullptr, nullptr, rows, D, T(1e-5));
  out.ln_plain_y = keep(y);
  std::fill(dx.begin(), dx.end(), T(0.5));
  layer_norm_backward_input(dx.data(), dy.data(), x.data(), mean.data(), rstd.data(), nullptr, rows, D);
  out.ln_plain_dx = keep(dx);

  out.argmin.resize(rows);
  argmin_rows_forward(out.argmin.data(), dist.data(), rows, D);
  return out;
}

// Compares two kernel runs; atol / rtol as stated at the call.
void compare_outputs(const KernelOutputs& got, const KernelOutputs& ref, double atol, double rtol) {
  auto cmp = [&](const char* what, const std::vector<float>& a, const std::vector<float>& b) {
    INFO(what);
    REQUIRE(a.size() == b.size());
    CHECK_ALLCLOSE_ARRAYS(a.data(), b.data(), static_cast<int64_t>(a.size()), atol, rtol);
  };
  cmp("softmax y", got.softmax_y, ref.softmax_y);
  cmp("softmax dx", got.softmax_dx, ref.softmax_dx);
  cmp("log_softmax y", got.log_softmax_y, ref.log_softmax_y);
  cmp("log_softmax dx", got.log_softmax_dx, ref.log_softmax_dx);
  cmp("logsumexp", got.lse, ref.lse);
  cmp("softmax_from_lse dx", got.lse_dx, ref.lse_dx);
  cmp("layer_norm y", got.ln_y, ref.ln_y);
  cmp("layer_norm mean", got.ln_mean, ref.ln_mean);
  cmp("layer_norm rstd", got.ln_rstd, ref.ln_rstd);
  cmp("layer_norm dx", got.ln_dx, ref.ln_dx);
  cmp("layer_norm dgamma", got.ln_dgamma, ref.ln_dgamma);
  cmp("layer_norm dbeta", got.ln_dbeta, ref.ln_dbeta);
  cmp("layer_norm (no affine) y", got.ln_plain_y, ref.ln_plain_y);
  cmp("layer_norm (no affine) dx", got.ln_plain_dx, ref.ln_plain_dx);
  CHECK(got.argmin == ref.argmin);
}

std::vector<int32_t> serial_argmin(const std::vector<float>& d, int64_t rows, int64_t M) {
  std::vector<int32_t> out(rows);
  for (int64_t r = 0; r < rows; ++r) {
    int64_t best = 0;
    for (int64_t j = 1; j < M; ++j)
      if (d[r * M + j] < d[r * M + best]) best = j;
    out[r] = static_cast<int32_t>(best);
  }
  return out;
}

}  // namespace

TEST_CASE("nn kernels: every ISA matches the scalar reference and the double kernels") {
  // Tolerances: ISA vs scalar float differ only by summation trees and fused multiply-adds:
  // atol 3e-6, rtol 2e-5 (backward outputs accumulate onto 0.5, so their absolute error is that
  // of O(1) operands: up to 1.2e-6 seen at D = 513). float vs double kernels: atol 2e-5, rtol 1e-4.
  test::IsaRestore restore;
  const int64_t kLengths[] = {1, 3, 7, 15, 16, 17, 33, 255, 513, 1000};
  for (int64_t D : kLengths) {
    CAPTURE(D);
    const KernelInputs in(3, D, 1000 + D);
    const KernelOutputs truth = run_kernels<double>(in);
    set_isa_for_testing(Isa::Scalar);
    const KernelOutputs scalar = run_kernels<float>(in);
    CHECK(scalar.argmin == serial_argmin(in.dist, in.rows, D));
    for (Isa isa : available_isas()) {
      const std::string isa_label = isa_name(isa);
      CAPTURE(isa_label);
      set_isa_for_testing(isa);
      const KernelOutputs got = run_kernels<float>(in);
      compare_outputs(got, scalar, 3e-6, 2e-5);
      compare_outputs(got, truth, 2e-5, 1e-4);
    }
  }
}

TEST_CASE("nn kernels: layer_norm parameter gradients over many row blocks") {
  // rows = 300 spans several blocks of layer_norm_param_row_block(); compared with the double
  // kernel (atol 1e-4, rtol 1e-4: sums of 300 terms of size ~1) on every ISA.
  test::IsaRestore restore;
  const int64_t rows = 300, D = 33;
  REQUIRE((rows + layer_norm_param_row_block(rows) - 1) / layer_norm_param_row_block(rows) > 1);
  const KernelInputs in(rows, D, 77);
  const KernelOutputs truth = run_kernels<double>(in);
  for (Isa isa : available_isas()) {
    const std::string isa_label = isa_name(isa);
    CAPTURE(isa_label);
    set_isa_for_testing(isa);
    const KernelOutputs got = run_kernels<float>(in);
    CHECK_ALLCLOSE_ARRAYS(got.ln_dgamma.data(), truth.ln_dgamma.data(), D, 1e-4, 1e-4);
    CHECK_ALLCLOSE_ARRAYS(got.ln_dbeta.data(), truth.ln_dbeta.data(), D, 1e-4, 1e-4);
    CHECK(got.argmin == serial_argmin(in.dist, rows, D));
  }
}

TEST_CASE("softmax: stable for large logits and rows sum to one") {
  // exp(1000) overflows without the max shift. Tolerance: |sum - 1| <= 1e-6 in float.
  const float v[6] = {1000.0f, 999.0f, 998.0f, -1000.0f, 0.0f, 1.0f};
  Tensor y = softmax(Tensor::from({2, 3}, v));
  for (int r = 0; r < 2; ++r) {
    double s = 0;
    for (int j = 0; j < 3; ++j) {
      CHECK(std::isfinite(y.at(r * 3 + j)));
      s += y.at(r * 3 + j);
    }
    CHECK(std::fabs(s - 1.0) <= 1e-6);
  }
  CHECK(y.at(0) > y.at(1));
  Tensor ls = log_softmax(Tensor::from({2, 3}, v));
  // x - logsumexp(x) around 1000: float spacing there is 6.1e-5, so allow 2 ulp (1.2e-4).
  CHECK(std::fabs(ls.at(0) - (-std::log(1.0 + std::exp(-1.0) + std::exp(-2.0)))) <= 1.2e-4);
}

// ---------------------------------------------------------------------------------------------
// argmin

TEST_CASE("argmin_rows: ties give the lowest index, NaN is never chosen, every ISA") {
  test::IsaRestore restore;
  const float nan = NAN, inf = INFINITY;
  // Rows of 20 (crosses 16-lane vectors): hand-made cases.
  std::vector<float> d(5 * 20, 5.0f);
  d[0 * 20 + 3] = 1.0f, d[0 * 20 + 19] = 1.0f, d[0 * 20 + 11] = 1.0f;  // tie -> 3
  d[1 * 20 + 17] = -2.0f, d[1 * 20 + 1] = -2.0f;                        // tie across lanes/tail -> 1
  d[2 * 20 + 0] = nan, d[2 * 20 + 18] = 0.0f;                           // NaN skipped -> 18
  for (int j = 0; j < 20; ++j) d[3 * 20 + j] = inf;                     // all +inf -> 0
  d[4 * 20 + 16] = -inf, d[4 * 20 + 2] = nan;                           // -inf -> 16
  const int32_t expect[5] = {3, 1, 18, 0, 16};
  for (Isa isa : available_isas()) {
    const std::string isa_label = isa_name(isa);
    CAPTURE(isa_label);
    set_isa_for_testing(isa);
    IndexTensor idx = argmin_rows(Tensor::from({5, 20}, d.data()));
    REQUIRE(idx.shape() == Shape{5});
    for (int r = 0; r < 5; ++r) CHECK(idx.at(r) == expect[r]);
    TensorD dd = TensorD::empty({5, 20});
    for (int i = 0; i < 100; ++i) dd.data()[i] = d[i];
    IndexTensor idx_d = argmin_rows(dd);
    for (int r = 0; r < 5; ++r) CHECK(idx_d.at(r) == expect[r]);
  }
  // A transposed (strided) view is read correctly.
  Tensor t = Tensor::from({20, 5}, d.data()).transpose_last2();
  IndexTensor it = argmin_rows(t);
  const Tensor t_copy = t.contiguous();
  const std::vector<float> tc(t_copy.data(), t_copy.data() + 100);
  const auto ref = serial_argmin(tc, 5, 20);
  for (int r = 0; r < 5; ++r) CHECK(it.at(r) == ref[r]);
}

// ---------------------------------------------------------------------------------------------
// dropout

TEST_CASE("dropout: mask is rng.uniform_at(counter_base + i) >= p, kept values scaled by 1/(1-p)") {
  const Rng rng = Rng(42).split(3);
  const double p = 0.25;
  const uint64_t base = 5;  // not a multiple of 4: blocks of the Philox output straddle elements
  const int64_t n = 1037;
  const std::vector<float> xv = test::uniform_floats(n, 9, 0.5f, 1.5f);
  Tensor x = Tensor::from({n}, xv.data());
  Tensor y = dropout(x, p, rng, base, true);
  const float scale = static_cast<float>(1.0 / (1.0 - p));
  int64_t mismatches = 0;
  for (int64_t i = 0; i < n; ++i) {
    const bool keep = static_cast<double>(rng.uniform_at(base + i)) >= p;
    const float expect = keep ? xv[i] * scale : 0.0f;
    if (y.at(i) != expect) ++mismatches;
  }
  CHECK(mismatches == 0);
  // double uses the same mask.
  TensorD xd = TensorD::full({n}, 1.0);
  TensorD yd = dropout(xd, p, rng, base, true);
  for (int64_t i = 0; i < n; ++i) CHECK_MESSAGE((yd.at(i) != 0.0) == (y.at(i) != 0.0f), "element ", i);
  // Another counter_base gives another mask.
  Tensor y2 = dropout(x, p, rng, base + static_cast<uint64_t>(n), true);
  int64_t differ = 0;
  for (int64_t i = 0; i < n; ++i) differ += (y.at(i) == 0.0f) != (y2.at(i) == 0.0f);
  CHECK(differ > n / 10);
}

TEST_CASE("dropout: keep rate 1-p and the expectation is preserved") {
  // n = 200000 ones: kept fraction within 5 standard deviations sqrt(p(1-p)/n) of 1-p; the mean
  // of y within 5 standard deviations sqrt(p/((1-p) n)) of 1.
  const int64_t n = 200000;
  Tensor x = Tensor::full({n}, 1.0f);
  for (double p : {0.1, 0.5, 0.9}) {
    CAPTURE(p);
    Tensor y = dropout(x, p, Rng(1234), 0, true);
    int64_t kept = 0;
    double sum = 0;
    for (int64_t i = 0; i < n; ++i) {
      kept += y.data()[i] != 0.0f;
      sum += y.data()[i];
    }
    const double rate = static_cast<double>(kept) / n;
    CHECK(std::fabs(rate - (1.0 - p)) <= 5.0 * std::sqrt(p * (1.0 - p) / n));
    CHECK(std::fabs(sum / n - 1.0) <= 5.0 * std::sqrt(p / ((1.0 - p) * n)));
  }
}

TEST_CASE("dropout: backward uses the forward mask, identity when not training or p == 0") {
  const Rng rng(99);
  Tensor x = Tensor::full({4, 50}, 2.0f);
  x.set_requires_grad(true);
  Tensor y = dropout(x, 0.4, rng, 17, true);
  const std::vector<float> dyv = test::uniform_floats(200, 3, -1, 1);
  Tensor dy = Tensor::from({4, 50}, dyv.data());
  backward(y, &dy);
  const float scale = static_cast<float>(1.0 / 0.6);
  int64_t bad = 0, kept = 0;
  for (int64_t i = 0; i < 200; ++i) {
    const bool k = y.at(i) != 0.0f;
    kept += k;
    if (x.grad().at(i) != (k ? dyv[i] * scale : 0.0f)) ++bad;
  }
  CHECK(bad == 0);
  CHECK(kept > 0);
  CHECK(kept < 200);

  Tensor z = Tensor::full({3}, 1.0f);
  CHECK(dropout(z, 0.5, rng, 0, false).data() == z.data());
  CHECK(dropout(z, 0.0, rng, 0, true).data() == z.data());
  Tensor all_dropped = dropout(z, 1.0, rng, 0, true);
  for (int i = 0; i < 3; ++i) CHECK(all_dropped.at(i) == 0.0f);
  CHECK_THROWS_AS(dropout(z, -0.1, rng, 0, true), std::invalid_argument);
  CHECK_THROWS_AS(dropout(z, 1.5, rng, 0, true), std::invalid_argument);
  CHECK_THROWS_AS(dropout(z, std::nan(""), rng, 0, true), std::invalid_argument);
}

// ---------------------------------------------------------------------------------------------
// Forward values of the index and shape ops

TEST_CASE("embedding and index_select0: forward rows and shapes") {
  const std::vector<float> w = test::uniform_floats(5 * 3, 4, -1, 1);
  Tensor weight = Tensor::from({5, 3}, w.data());
  const IndexTensor ids = make_ids({2, 2}, {4, 0, 4, 2});
  Tensor e = embedding(weight, ids);
  REQUIRE(e.shape() == Shape{2, 2, 3});
  for (int i = 0; i < 4; ++i)
    for (int j = 0; j < 3; ++j) CHECK(e.at(i * 3 + j) == w[ids.at(i) * 3 + j]);
  Tensor x = Tensor::from({5, 3}, w.data()).reshape({5, 1, 3});
  Tensor s = index_select0(x, make_ids({3}, {1, 1, 3}));
  REQUIRE(s.shape() == Shape{3, 1, 3});
  for (int j = 0; j < 3; ++j) {
    CHECK(s.at(j) == w[3 + j]);
    CHECK(s.at(6 + j) == w[9 + j]);
  }
  CHECK(index_select0(x, IndexTensor::empty({0})).shape() == Shape{0, 1, 3});
}

TEST_CASE("concat / split / stack0: values round-trip exactly") {
  const std::vector<float> v = test::uniform_floats(2 * 3 * 4, 5, -1, 1);
  Tensor x = Tensor::from({2, 3, 4}, v.data());
  for (int axis : {0, 1, 2, -1}) {
    CAPTURE(axis);
    const int ax = axis < 0 ? axis + 3 : axis;
    std::vector<int64_t> sizes = {1, x.size(ax) - 1};
    auto pieces = split(x, sizes, axis);
    REQUIRE(pieces.size() == 2);
    CHECK(pieces[0].size(ax) == 1);
    Tensor back = concat(pieces, axis);
    CHECK_ALLCLOSE(back, x, 0.0, 0.0);
  }
  auto pieces = split(x, {2, 2}, 2);
  CHECK(pieces[1].at(0) == v[2]);  // x[0, 0, 2]
  Tensor st = stack0({x, x});
  REQUIRE(st.shape() == Shape{2, 2, 3, 4});
  for (int i = 0; i < 24; ++i) CHECK(st.at(24 + i) == v[i]);
}

// ---------------------------------------------------------------------------------------------
// Misuse

using test::shape_error_message;

TEST_CASE("nn ops: misuse throws ShapeError naming the op and what was found") {
  Tensor x = Tensor::zeros({2, 3});
  CHECK(contains(shape_error_message([&] { softmax(Tensor::scalar(1.0f)); }), "softmax"));
  CHECK(contains(shape_error_message([&] { log_softmax(Tensor()); }), "log_softmax"));

  std::string m = shape_error_message([&] { layer_norm(x, Tensor::zeros({4}), Tensor()); });
  CHECK(contains(m, "layer_norm"));
  CHECK(contains(m, "[2, 3]"));
  CHECK(contains(m, "[4]"));
  CHECK(contains(shape_error_message([&] { layer_norm(x, Tensor(), Tensor::zeros({2})); }), "beta"));

  Tensor w = Tensor::zeros({10, 4});
  m = shape_error_message([&] { embedding(w, make_ids({3}, {1, 12, 0})); });
  CHECK(contains(m, "embedding"));
  CHECK(contains(m, "12"));
  CHECK(contains(m, "V=10"));
  CHECK(contains(shape_error_message([&] { embedding(w, make_ids({1}, {-1})); }), "-1"));
  CHECK(contains(shape_error_message([&] { embedding(Tensor::zeros({10}), make_ids({1}, {0})); }), "embedding"));
  CHECK(contains(shape_error_message([&] { index_select0(w, make_ids({1, 1}, {0})); }), "index_select0"));
  CHECK(contains(shape_error_message([&] { index_select0(w, make_ids({2}, {3, 10})); }), "V=10"));

  m = shape_error_message([&] { concat({x, Tensor::zeros({3, 3})}, 1); });
  CHECK(contains(m, "concat"));
  CHECK(contains(m, "[3, 3]"));
  CHECK(contains(shape_error_message([&] { concat(std::vector<Tensor>{}, 0); }), "concat"));
  CHECK(contains(shape_error_message([&] { concat({x, x}, 2); }), "axis 2"));
  m = shape_error_message([&] { split(x, {1, 1}, 1); });
  CHECK(contains(m, "split"));
  CHECK(contains(m, "sum to 2"));
  CHECK(contains(shape_error_message([&] { split(x, {4, -1}, 1); }), "negative"));
  CHECK(contains(shape_error_message([&] { stack0({x, Tensor::zeros({3, 2})}); }), "stack0"));

  m = shape_error_message([&] { cross_entropy(x, make_ids({2}, {0, 3})); });
  CHECK(contains(m, "cross_entropy"));
  CHECK(contains(m, "target 3"));
  CHECK(contains(shape_error_message([&] { cross_entropy(x, make_ids({3}, {0, 0, 0})); }), "[3]"));
  CHECK(contains(shape_error_message([&] { cross_entropy_with_probs(x, Tensor::zeros({2, 4})); }), "cross_entropy_with_probs"));

  CHECK(contains(shape_error_message([&] { argmin_rows(Tensor::zeros({6})); }), "argmin_rows"));
  CHECK(contains(shape_error_message([&] { argmin_rows(Tensor::zeros({2, 0})); }), "M >= 1"));
}

TEST_CASE("cross_entropy: every row ignored gives NaN and a zero gradient (as PyTorch)") {
  Tensor logits = Tensor::zeros({2, 3});
  logits.set_requires_grad(true);
  Tensor loss = cross_entropy(logits, make_ids({2}, {-100, -100}));
  CHECK(std::isnan(loss.item()));
  backward(loss);
  for (int i = 0; i < 6; ++i) CHECK(logits.grad().at(i) == 0.0f);
}
