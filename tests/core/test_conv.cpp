// conv1d and upsample_nearest_x2: PyTorch reference values (tests/fixtures/gen_conv_linear.py),
// double-precision gradient checks, fast kernels vs the naive reference on awkward sizes for
// every ISA, thread-count bit-identity and argument errors.
#include <doctest/doctest.h>

#include <cstring>
#include <string>
#include <vector>

#include "core/autograd.h"
#include "core/kernels/conv1d.h"
#include "core/kernels/isa.h"
#include "core/ops/conv.h"
#include "core/parallel.h"
#include "core/rng.h"
#include "tests/support/check.h"
#include "tests/support/fixture.h"
#include "tests/support/gradcheck.h"
#include "tests/support/random_data.h"
#include "tests/support/restore_guards.h"

using namespace mf;

namespace {

std::vector<double> to_double(const Tensor& t) {
  Tensor c = t.contiguous();
  return std::vector<double>(c.data(), c.data() + c.numel());
}

int64_t fixture_int(const test::FixtureArray& a, int i) { return static_cast<int64_t>(a.data[static_cast<size_t>(i)]); }

}  // namespace

TEST_CASE("conv1d: forward and backward match PyTorch float64 (stride 2, dilation 3/9, padding, K 1/3/4)") {
  // float32 here vs torch float64: atol 1e-5, rtol 1e-5 (inputs are rounded to float; sums have <= 30 terms).
  const double atol = 1e-5, rtol = 1e-5;
  test::Fixture fx("conv_linear.mfx");
  const int64_t cases = fixture_int(fx["counts"], 0);
  REQUIRE(cases >= 6);
  test::IsaRestore restore;
  for (Isa isa : available_isas()) {
    set_isa_for_testing(isa);
    for (int64_t c = 0; c < cases; ++c) {
      const std::string pre = "conv" + std::to_string(c) + ".";
      const auto& cfg = fx[pre + "config"];
      const int64_t stride = fixture_int(cfg, 5), padding = fixture_int(cfg, 6), dilation = fixture_int(cfg, 7);
      const bool has_bias = fixture_int(cfg, 8) != 0;
      CAPTURE(isa_name(isa));
      CAPTURE(c);
      Tensor x = fx[pre + "x"].as_float(), w = fx[pre + "w"].as_float(), b;
      x.set_requires_grad(true);
      w.set_requires_grad(true);
      if (has_bias) {
        b = fx[pre + "b"].as_float();
        b.set_requires_grad(true);
      }
      Tensor y = conv1d(x, w, b, stride, padding, dilation);
      CHECK_ALLCLOSE(y, fx[pre + "y"].as_float(), atol, rtol);
      Tensor dy = fx[pre + "dy"].as_float();
      backward(y, &dy);
      CHECK_ALLCLOSE(x.grad(), fx[pre + "dx"].as_float(), atol, rtol);
      CHECK_ALLCLOSE(w.grad(), fx[pre + "dw"].as_float(), atol, rtol);
      if (has_bias) CHECK_ALLCLOSE(b.grad(), fx[pre + "db"].as_float(), atol, rtol);
    }
  }
}

TEST_CASE("conv1d: gradcheck in double (stride 1/2, padding 0/1/2, dilation 1/3/9, K 1/3/4)") {
  // Central differences, eps 1e-6, atol 1e-5, rtol 1e-3 (torch.autograd.gradcheck defaults).
  struct Case {
    int64_t n, ci, co, t, k, stride, padding, dilation;
    bool bias;
  };
  const Case cases[] = {
      {2, 2, 3, 7, 3, 1, 0, 1, true},  {2, 2, 3, 7, 3, 1, 1, 1, false}, {1, 3, 2, 9, 4, 2, 1, 1, true},
      {2, 2, 2, 8, 4, 2, 2, 1, true},  {2, 2, 3, 9, 3, 1, 3, 3, true},  {1, 2, 2, 10, 3, 2, 2, 3, false},
      {2, 2, 2, 8, 3, 1, 9, 9, true},  {1, 2, 3, 20, 3, 1, 0, 9, true}, {2, 3, 2, 5, 1, 1, 0, 1, true},
      {2, 3, 2, 6, 1, 2, 1, 1, false}, {3, 1, 1, 1, 1, 1, 0, 1, true},
  };
  int seed = 100;
  for (const Case& c : cases) {
    CAPTURE(c.t);
    CAPTURE(c.k);
    CAPTURE(c.stride);
    CAPTURE(c.padding);
    CAPTURE(c.dilation);
    std::vector<TensorD> inputs = {test::random_input({c.n, c.ci, c.t}, seed++), test::random_input({c.co, c.ci, c.k}, seed++)};
    if (c.bias) inputs.push_back(test::random_input({c.co}, seed++));
    const int64_t s = c.stride, p = c.padding, d = c.dilation;
    auto f = [s, p, d](const std::vector<TensorD>& in) {
      return conv1d(in[0], in[1], in.size() > 2 ? in[2] : TensorD(), s, p, d);
    };
    CHECK_GRADCHECK(f, inputs);
  }
}

TEST_CASE("conv1d: fast kernels match the naive reference on awkward sizes, every ISA") {
  // float kernels vs the double reference on the same (float) inputs: atol 1e-4, rtol 1e-4
  // (dw sums up to N*T_out = 2000 products of values in [-1, 1]); double kernels vs the double
  // reference: atol 1e-11, rtol 1e-11 (only the summation order differs).
  struct Case {
    int64_t n, ci, co, t, k, stride, padding, dilation;
  };
  std::vector<Case> cases;
  for (int64_t t : {1, 3, 7, 15, 16, 17, 33, 255, 513, 1000}) cases.push_back({2, 3, 5, t, 3, 1, 1, 1});
  for (int64_t t : {1, 7, 17, 33}) cases.push_back({3, 7, 16, t, 1, 1, 0, 1});     // pointwise
  for (int64_t t : {16, 17, 255}) cases.push_back({2, 17, 33, t, 4, 2, 1, 1});     // stride 2
  for (int64_t t : {8, 15, 33}) cases.push_back({3, 5, 3, t, 3, 1, 9, 9});        // dilation 9
  cases.push_back({5, 2, 3, 300, 3, 1, 3, 3});  // 3 samples per chunk: chunks of 3 and 2
  cases.push_back({3, 2, 3, 1100, 1, 1, 0, 1}); // T_out > 1024: one sample per chunk, pointwise in place
  cases.push_back({4, 2, 3, 1100, 3, 2, 0, 1}); // T_out = 549: one sample per chunk, stride 2
  test::IsaRestore restore;
  uint64_t seed = 7;
  for (const Case& c : cases) {
    Conv1dGeometry g;
    g.batch = c.n;
    g.in_channels = c.ci;
    g.out_channels = c.co;
    g.in_length = c.t;
    g.kernel_size = c.k;
    g.stride = c.stride;
    g.padding = c.padding;
    g.dilation = c.dilation;
    const int64_t To = g.out_length();
    REQUIRE(To >= 1);
    CAPTURE(c.t);
    CAPTURE(c.k);
    CAPTURE(c.stride);
    CAPTURE(c.dilation);
    Tensor x = test::uniform_tensor({c.n, c.ci, c.t}, seed++), w = test::uniform_tensor({c.co, c.ci, c.k}, seed++);
    Tensor b = test::uniform_tensor({c.co}, seed++), dy = test::uniform_tensor({c.n, c.co, To}, seed++);
    // Double reference on the float inputs.
    std::vector<double> xd = to_double(x), wd = to_double(w), bd = to_double(b), dyd = to_double(dy);
    std::vector<double> y_ref(static_cast<size_t>(c.n * c.co * To)), dx_ref(xd.size(), 0.5), dw_ref(wd.size(), -0.25),
        db_ref(bd.size(), 0.125);
    conv1d_forward_reference(y_ref.data(), xd.data(), wd.data(), bd.data(), g);
    conv1d_backward_input_reference(dx_ref.data(), dyd.data(), wd.data(), g);
    conv1d_backward_weight_reference(dw_ref.data(), db_ref.data(), dyd.data(), xd.data(), g);
    // Double fast path (accumulating onto the same non-zero starting values as the reference).
    {
      std::vector<double> ws(static_cast<size_t>(conv1d_workspace_size(g))), y(y_ref.size()), dx(xd.size(), 0.5),
          dw(wd.size(), -0.25), db(bd.size(), 0.125);
      conv1d_forward(y.data(), xd.data(), wd.data(), bd.data(), g, ws.data());
      conv1d_backward_input(dx.data(), dyd.data(), wd.data(), g, ws.data());
      conv1d_backward_weight(dw.data(), db.data(), dyd.data(), xd.data(), g, ws.data());
      CHECK_ALLCLOSE_ARRAYS(y.data(), y_ref.data(), static_cast<int64_t>(y.size()), 1e-11, 1e-11);
      CHECK_ALLCLOSE_ARRAYS(dx.data(), dx_ref.data(), static_cast<int64_t>(dx.size()), 1e-11, 1e-11);
      CHECK_ALLCLOSE_ARRAYS(dw.data(), dw_ref.data(), static_cast<int64_t>(dw.size()), 1e-11, 1e-11);
      CHECK_ALLCLOSE_ARRAYS(db.data(), db_ref.data(), static_cast<int64_t>(db.size()), 1e-11, 1e-11);
    }
    for (Isa isa : available_isas()) {
      set_isa_for_testing(isa);
      CAPTURE(isa_name(isa));
      std::vector<float> ws(static_cast<size_t>(conv1d_workspace_size(g))), y(y_ref.size()), dx(xd.size(), 0.5f),
          dw(wd.size(), -0.25f), db(bd.size(), 0.125f);
      conv1d_forward(y.data(), x.data(), w.data(), b.data(), g, ws.data());
      conv1d_backward_input(dx.data(), dy.data(), w.data(), g, ws.data());
      conv1d_backward_weight(dw.data(), db.data(), dy.data(), x.data(), g, ws.data());
      CHECK_ALLCLOSE_ARRAYS(y.data(), y_ref.data(), static_cast<int64_t>(y.size()), 1e-4, 1e-4);
      CHECK_ALLCLOSE_ARRAYS(dx.data(), dx_ref.data(), static_cast<int64_t>(dx.size()), 1e-4, 1e-4);
      CHECK_ALLCLOSE_ARRAYS(dw.data(), dw_ref.data(), static_cast<int64_t>(dw.size()), 1e-4, 1e-4);
      CHECK_ALLCLOSE_ARRAYS(db.data(), db_ref.data(), static_cast<int64_t>(db.size()), 1e-4, 1e-4);
    }
  }
}

TEST_CASE("conv1d: forward and backward are bit-identical at 1 and 2 threads") {
  // Big enough that every parallel loop (im2col, col2im, permutes, bias sums, GEMM) takes its
  // parallel branch; T_out = 100, so 10 samples per chunk and two chunks (10 + 6).
  test::ThreadRestore restore;
  const int64_t N = 16, Ci = 64, Co = 48, T = 100, K = 3;
  Tensor x0 = test::uniform_tensor({N, Ci, T}, 1), w0 = test::uniform_tensor({Co, Ci, K}, 2), b0 = test::uniform_tensor({Co}, 3);
  Tensor dy = test::uniform_tensor({N, Co, T}, 4);
  std::vector<float> out[2][4];
  for (int threads = 1; threads <= 2; ++threads) {
    set_num_threads(threads);
    Tensor x = x0.clone(), w = w0.clone(), b = b0.clone();
    x.set_requires_grad(true);
    w.set_requires_grad(true);
    b.set_requires_grad(true);
    Tensor y = conv1d(x, w, b, 1, 3, 3);
    REQUIRE(y.shape() == Shape{N, Co, T});
    backward(y, &dy);
    for (const auto& [slot, t] : {std::pair{0, y}, std::pair{1, x.grad()}, std::pair{2, w.grad()}, std::pair{3, b.grad()}})
      out[threads - 1][slot].assign(t.data(), t.data() + t.numel());
  }
  for (int slot = 0; slot < 4; ++slot) {
    CAPTURE(slot);
    REQUIRE(out[0][slot].size() == out[1][slot].size());
    CHECK(std::memcmp(out[0][slot].data(), out[1][slot].data(), sizeof(float) * out[0][slot].size()) == 0);
  }
}

TEST_CASE("conv1d: bad arguments throw ShapeError naming conv1d and the shapes") {
  Tensor x = Tensor::zeros({2, 3, 8}), w = Tensor::zeros({4, 3, 3});
  std::string m = test::shape_error_message([&] { conv1d(x, Tensor::zeros({4, 5, 3})); });
  CHECK(m.find("conv1d") != std::string::npos);
  CHECK(m.find("[2, 3, 8]") != std::string::npos);
  CHECK(m.find("[4, 5, 3]") != std::string::npos);
  m = test::shape_error_message([&] { conv1d(Tensor::zeros({3, 8}), w); });
  CHECK(m.find("conv1d") != std::string::npos);
  CHECK(m.find("[3, 8]") != std::string::npos);
  m = test::shape_error_message([&] { conv1d(x, w, Tensor::zeros({5})); });
  CHECK(m.find("bias") != std::string::npos);
  CHECK(m.find("[5]") != std::string::npos);
  m = test::shape_error_message([&] { conv1d(x, w, Tensor(), 1, 0, 9); });  // needs T >= 19
  CHECK(m.find("output length") != std::string::npos);
  CHECK_THROWS_AS(conv1d(x, w, Tensor(), 0), ShapeError);
  CHECK_THROWS_AS(conv1d(x, w, Tensor(), 1, -1), ShapeError);
  CHECK_THROWS_AS(conv1d(x, w, Tensor(), 1, 0, 0), ShapeError);
  CHECK_THROWS_AS(conv1d(x, Tensor::zeros({4, 3})), ShapeError);
  // The shortest valid input works: T = d(K-1)+1 - 2p.
  CHECK(conv1d(Tensor::zeros({1, 3, 19}), w, Tensor(), 1, 0, 9).shape() == Shape{1, 4, 1});
  CHECK(conv1d(Tensor::zeros({0, 3, 8}), w).shape() == Shape{0, 4, 6});
}

TEST_CASE("conv1d: strided (non-contiguous) inputs give the same values and gradients") {
  // x as a transposed view of [N, T, C] storage: conv1d copies it once; values must not change.
  Tensor xt = test::uniform_tensor({2, 9, 3}, 11);  // [N, T, C]
  Tensor w = test::uniform_tensor({4, 3, 3}, 12);
  Tensor x_view = xt.transpose_last2();        // [N, C, T], strided
  Tensor y1 = conv1d(x_view, w, Tensor(), 2, 1, 1);
  Tensor y2 = conv1d(x_view.contiguous(), w, Tensor(), 2, 1, 1);
  CHECK_ALLCLOSE(y1, y2, 0.0, 0.0);
  auto f = [](const std::vector<TensorD>& in) { return conv1d(in[0].transpose_last2(), in[1], TensorD(), 2, 1, 1); };
  // tolerances: eps 1e-6, atol 1e-5, rtol 1e-3
  CHECK_GRADCHECK(f, (std::vector<TensorD>{test::random_input({2, 9, 3}, 13), test::random_input({4, 3, 3}, 14)}));
}

TEST_CASE("upsample_nearest_x2: matches PyTorch, gradcheck, awkward sizes, errors") {
  test::Fixture fx("conv_linear.mfx");
  Tensor x = fx["upsample.x"].as_float();
  x.set_requires_grad(true);
  Tensor y = upsample_nearest_x2(x);
  CHECK_ALLCLOSE(y, fx["upsample.y"].as_float(), 0.0, 0.0);  // a copy: exact
  Tensor dy = fx["upsample.dy"].as_float();
  backward(y, &dy);
  CHECK_ALLCLOSE(x.grad(), fx["upsample.dx"].as_float(), 1e-6, 1e-6);  // float sum of two float64-rounded values
  // tolerances: eps 1e-6, atol 1e-5, rtol 1e-3
  CHECK_GRADCHECK([](const std::vector<TensorD>& in) { return upsample_nearest_x2(in[0]); },
                  std::vector<TensorD>{test::random_input({2, 3, 4}, 21)});
  for (int64_t t : {1, 3, 7, 15, 16, 17, 33, 255, 513, 1000}) {
    Tensor xs = test::uniform_tensor({2, 3, t}, static_cast<uint64_t>(t));
    Tensor ys = upsample_nearest_x2(xs);
    REQUIRE(ys.shape() == Shape{2, 3, 2 * t});
    bool ok = true;
    for (int64_t r = 0; r < 6; ++r)
      for (int64_t i = 0; i < 2 * t; ++i) ok = ok && ys.data()[r * 2 * t + i] == xs.data()[r * t + i / 2];
    CHECK(ok);
  }
  CHECK_THROWS_AS(upsample_nearest_x2(Tensor::zeros({3, 4})), ShapeError);
}
