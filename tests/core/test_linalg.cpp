// matmul, bmm and linear: double-precision gradient checks (batched, shared right operand,
// transposed and offset views), float results vs the naive GEMM reference on awkward sizes for
// every ISA, PyTorch reference values for linear (tests/fixtures/gen_conv_linear.py), in-place
// use of transposed views, thread-count bit-identity and shape errors.
#include <doctest/doctest.h>

#include <cstring>
#include <functional>
#include <string>
#include <vector>

#include "core/autograd.h"
#include "core/kernels/gemm.h"
#include "core/kernels/isa.h"
#include "core/ops/linalg.h"
#include "core/parallel.h"
#include "core/rng.h"
#include "tests/support/check.h"
#include "tests/support/fixture.h"
#include "tests/support/gradcheck.h"
#include "tests/support/random_data.h"
#include "tests/support/restore_guards.h"

using namespace mf;

namespace {

// out [batch, M, N] = a [batch, M, K] · b [batch or 1, K, N] in double from contiguous float
// copies (gemm_reference, the naive triple loop).
std::vector<double> reference_matmul(const Tensor& a_in, const Tensor& b_in) {
  Tensor a = a_in.contiguous(), b = b_in.contiguous();
  const int64_t M = a.size(-2), K = a.size(-1), N = b.size(-1);
  const int64_t batch = a.numel() / (M * K), b_batch = b.numel() / (K * N);
  std::vector<double> ad(a.data(), a.data() + a.numel()), bd(b.data(), b.data() + b.numel());
  std::vector<double> out(static_cast<size_t>(batch * M * N));
  for (int64_t i = 0; i < batch; ++i)
    gemm_reference(false, false, M, N, K, 1.0, ad.data() + i * M * K, K, bd.data() + (b_batch == 1 ? 0 : i * K * N), N,
                   0.0, out.data() + i * M * N, N);
  return out;
}

using test::shape_error_message;

}  // namespace

TEST_CASE("matmul: gradcheck in double (2-D, batched, shared b, transposed and offset views)") {
  // Central differences, eps 1e-6, atol 1e-5, rtol 1e-3 (torch.autograd.gradcheck defaults).
  using In = std::vector<TensorD>;
  SUBCASE("2-D") {
    CHECK_GRADCHECK([](const In& in) { return matmul(in[0], in[1]); },
                    (In{test::random_input({3, 4}, 1), test::random_input({4, 5}, 2)}));
  }
  SUBCASE("batched 3-D and 4-D") {
    CHECK_GRADCHECK([](const In& in) { return matmul(in[0], in[1]); },
                    (In{test::random_input({2, 3, 4}, 3), test::random_input({2, 4, 2}, 4)}));
    CHECK_GRADCHECK([](const In& in) { return bmm(in[0], in[1]); },
                    (In{test::random_input({3, 2, 3}, 5), test::random_input({3, 3, 2}, 6)}));
    CHECK_GRADCHECK([](const In& in) { return matmul(in[0], in[1]); },
                    (In{test::random_input({2, 2, 2, 3}, 7), test::random_input({2, 2, 3, 2}, 8)}));
  }
  SUBCASE("shared b (2-D right operand across the batch)") {
    CHECK_GRADCHECK([](const In& in) { return matmul(in[0], in[1]); },
                    (In{test::random_input({2, 3, 4}, 9), test::random_input({4, 3}, 10)}));
    CHECK_GRADCHECK([](const In& in) { return matmul(in[0], in[1]); },
                    (In{test::random_input({2, 2, 2, 3}, 11), test::random_input({3, 2}, 12)}));
  }
  SUBCASE("transposed views (GEMM trans flags)") {
    // a stored [B, K, M], b stored [B, N, K]
    CHECK_GRADCHECK([](const In& in) { return matmul(in[0].transpose_last2(), in[1]); },
                    (In{test::random_input({2, 4, 3}, 13), test::random_input({2, 4, 2}, 14)}));
    CHECK_GRADCHECK([](const In& in) { return matmul(in[0], in[1].transpose_last2()); },
                    (In{test::random_input({2, 3, 4}, 15), test::random_input({2, 2, 4}, 16)}));
    CHECK_GRADCHECK([](const In& in) { return matmul(in[0].transpose_last2(), in[1].transpose_last2()); },
                    (In{test::random_input({3, 4}, 17), test::random_input({5, 3}, 18)}));
    // shared b with a transposed a: db is a per-batch sum (no folding possible)
    CHECK_GRADCHECK([](const In& in) { return matmul(in[0].transpose_last2(), in[1]); },
                    (In{test::random_input({3, 4, 2}, 19), test::random_input({4, 3}, 20)}));
    // shared b itself transposed
    CHECK_GRADCHECK([](const In& in) { return matmul(in[0], in[1].transpose_last2()); },
                    (In{test::random_input({2, 3, 4}, 21), test::random_input({3, 4}, 22)}));
  }
  SUBCASE("offset views (narrow0) and a row-strided view") {
    CHECK_GRADCHECK([](const In& in) { return matmul(in[0].narrow0(1, 2), in[1]); },
                    (In{test::random_input({3, 3, 4}, 23), test::random_input({4, 2}, 24)}));
    // a transposed narrow0 view: an offset and the trans flag, read in place
    CHECK_GRADCHECK([](const In& in) { return matmul(in[0].narrow0(1, 3).transpose_last2(), in[1]); },
                    (In{test::random_input({5, 2}, 25), test::random_input({3, 4}, 26)}));
  }
}

TEST_CASE("matmul: transposed views are read in place (no contiguous copy on the tape)") {
  Tensor a_store = test::uniform_tensor({2, 4, 3}, 1), b = test::uniform_tensor({2, 4, 5}, 2);
  a_store.set_requires_grad(true);
  Tensor a_view = a_store.transpose_last2();  // [2, 3, 4], strided
  Tensor y = matmul(a_view, b);
  REQUIRE(y.grad_fn() != nullptr);
  REQUIRE(y.grad_fn()->inputs.size() == 1);
  CHECK(y.grad_fn()->inputs[0].get() == a_view.impl());  // the view itself, not a copy of it
  CHECK(std::string(y.grad_fn()->op) == "matmul");
  // And the values agree with the reference on the materialised copy.
  const std::vector<double> ref = reference_matmul(a_view.contiguous(), b);
  CHECK_ALLCLOSE_ARRAYS(y.data(), ref.data(), y.numel(), 1e-6, 1e-6);
}

TEST_CASE("matmul/bmm: float results match the naive reference on awkward sizes, every ISA") {
  // float vs double reference on the same inputs: atol 1e-5 * K, rtol 1e-5 (K-term float sums).
  test::IsaRestore restore;
  const int64_t sizes[] = {1, 3, 7, 15, 16, 17, 33};
  uint64_t seed = 100;
  for (Isa isa : available_isas()) {
    set_isa_for_testing(isa);
    CAPTURE(isa_name(isa));
    for (int64_t M : sizes)
      for (int64_t K : {int64_t{1}, int64_t{7}, int64_t{17}, int64_t{33}})
        for (int64_t N : {int64_t{1}, int64_t{16}, int64_t{17}}) {
          CAPTURE(M);
          CAPTURE(K);
          CAPTURE(N);
          const double atol = 1e-5 * static_cast<double>(K);
          Tensor a = test::uniform_tensor({2, M, K}, seed++), b = test::uniform_tensor({2, K, N}, seed++);
          Tensor y = bmm(a, b);
          std::vector<double> ref = reference_matmul(a, b);
          CHECK_ALLCLOSE_ARRAYS(y.data(), ref.data(), y.numel(), atol, 1e-5);
          // shared b, transposed a (stored [2, K, M]) and transposed b (stored [N, K])
          Tensor at = test::uniform_tensor({2, K, M}, seed++), bs = test::uniform_tensor({N, K}, seed++);
          Tensor y2 = matmul(at.transpose_last2(), bs.transpose_last2());
          std::vector<double> ref2 = reference_matmul(at.transpose_last2(), bs.transpose_last2());
          CHECK_ALLCLOSE_ARRAYS(y2.data(), ref2.data(), y2.numel(), atol, 1e-5);
        }
    // A larger case: 255 x 513 x 33 (crosses any blocking of the GEMM), batch folded into rows.
    Tensor a = test::uniform_tensor({3, 255, 33}, 1), b = test::uniform_tensor({33, 513}, 2);
    Tensor y = matmul(a, b);
    std::vector<double> ref = reference_matmul(a, b);
    CHECK_ALLCLOSE_ARRAYS(y.data(), ref.data(), y.numel(), 33e-5, 1e-5);
  }
}

TEST_CASE("matmul/linear: empty inner dimension gives zeros (or the bias), empty batch gives an empty result") {
  Tensor y = matmul(Tensor::full({2, 3, 0}, 1.0f), Tensor::full({0, 4}, 1.0f));
  REQUIRE(y.shape() == Shape{2, 3, 4});
  CHECK_ALLCLOSE(y, Tensor::zeros({2, 3, 4}), 0.0, 0.0);
  CHECK(matmul(Tensor::zeros({0, 3, 2}), Tensor::zeros({0, 2, 5})).shape() == Shape{0, 3, 5});
  // linear with no input features: y is the bias on every row
  const float bias_values[3] = {1, -2, 3};
  Tensor bias = Tensor::from({3}, bias_values);
  Tensor y0 = linear(Tensor::zeros({2, 0}), Tensor::zeros({3, 0}), bias);
  REQUIRE(y0.shape() == Shape{2, 3});
  const float expect[6] = {1, -2, 3, 1, -2, 3};
  CHECK_ALLCLOSE(y0, Tensor::from({2, 3}, expect), 0.0, 0.0);
  CHECK(linear(Tensor::zeros({0, 4}), Tensor::zeros({3, 4})).shape() == Shape{0, 3});
}

TEST_CASE("matmul/bmm/linear: shape errors name the op and both shapes") {
  std::string m = shape_error_message([] { matmul(Tensor::zeros({2, 3, 4}), Tensor::zeros({2, 5, 6})); });
  CHECK(m.find("matmul") != std::string::npos);
  CHECK(m.find("[2, 3, 4]") != std::string::npos);
  CHECK(m.find("[2, 5, 6]") != std::string::npos);
  m = shape_error_message([] { matmul(Tensor::zeros({2, 3, 4}), Tensor::zeros({3, 4, 6})); });
  CHECK(m.find("batch") != std::string::npos);
  m = shape_error_message([] { matmul(Tensor::zeros({4}), Tensor::zeros({4, 6})); });
  CHECK(m.find("[4]") != std::string::npos);
  m = shape_error_message([] { matmul(Tensor::zeros({3, 4}), Tensor::zeros({2, 4, 6})); });
  CHECK(m.find("[2, 4, 6]") != std::string::npos);
  m = shape_error_message([] { bmm(Tensor::zeros({3, 4}), Tensor::zeros({4, 6})); });
  CHECK(m.find("bmm") != std::string::npos);
  CHECK(m.find("[3, 4]") != std::string::npos);
  m = shape_error_message([] { linear(Tensor::zeros({2, 5}), Tensor::zeros({3, 4})); });
  CHECK(m.find("linear") != std::string::npos);
  CHECK(m.find("[2, 5]") != std::string::npos);
  CHECK(m.find("[3, 4]") != std::string::npos);
  m = shape_error_message([] { linear(Tensor::zeros({2, 4}), Tensor::zeros({3, 4}), Tensor::zeros({4})); });
  CHECK(m.find("bias") != std::string::npos);
  CHECK_THROWS_AS(linear(Tensor::zeros({2, 4}), Tensor::zeros({3, 4, 1})), ShapeError);
}

TEST_CASE("linear: gradcheck in double (with and without bias, 1-D/3-D x, transposed views)") {
  // Central differences, eps 1e-6, atol 1e-5, rtol 1e-3.
  using In = std::vector<TensorD>;
  CHECK_GRADCHECK([](const In& in) { return linear(in[0], in[1], in[2]); },
                  (In{test::random_input({2, 3, 4}, 1), test::random_input({5, 4}, 2), test::random_input({5}, 3)}));
  CHECK_GRADCHECK([](const In& in) { return linear(in[0], in[1]); },
                  (In{test::random_input({3, 4}, 4), test::random_input({2, 4}, 5)}));
  CHECK_GRADCHECK([](const In& in) { return linear(in[0], in[1], in[2]); },
                  (In{test::random_input({4}, 6), test::random_input({3, 4}, 7), test::random_input({3}, 8)}));
  // x and W as transposed views (x stored [in, R], W stored [in, out]): GEMM flags, no copies.
  CHECK_GRADCHECK([](const In& in) { return linear(in[0].transpose_last2(), in[1].transpose_last2(), in[2]); },
                  (In{test::random_input({4, 3}, 9), test::random_input({4, 2}, 10), test::random_input({2}, 11)}));
  // A batched transposed x cannot fold into rows: copied once, gradients still flow.
  CHECK_GRADCHECK([](const In& in) { return linear(in[0].transpose_last2(), in[1]); },
                  (In{test::random_input({2, 4, 3}, 12), test::random_input({2, 4}, 13)}));
}

TEST_CASE("linear: float forward (gemm_ex bias epilogue) and backward match a double reference, awkward sizes, every ISA") {
  // float vs double on the same inputs: atol 1e-5 * (summed terms), rtol 1e-5.
  test::IsaRestore restore;
  uint64_t seed = 500;
  for (Isa isa : available_isas()) {
    set_isa_for_testing(isa);
    CAPTURE(isa_name(isa));
    for (int64_t R : {1, 7, 16, 33, 255})
      for (int64_t in : {1, 15, 17})
        for (int64_t out : {1, 3, 16, 33, 513}) {
          CAPTURE(R);
          CAPTURE(in);
          CAPTURE(out);
          Tensor x = test::uniform_tensor({R, in}, seed++), w = test::uniform_tensor({out, in}, seed++);
          Tensor b = test::uniform_tensor({out}, seed++), g = test::uniform_tensor({R, out}, seed++);
          for (Tensor* t : {&x, &w, &b}) t->set_requires_grad(true);
          Tensor y = linear(x, w, b);
          backward(y, &g);
          std::vector<double> y_ref(static_cast<size_t>(R * out)), dx_ref(static_cast<size_t>(R * in), 0.0),
              dw_ref(static_cast<size_t>(out * in), 0.0), db_ref(static_cast<size_t>(out), 0.0);
          for (int64_t r = 0; r < R; ++r)
            for (int64_t o = 0; o < out; ++o) {
              double acc = b.data()[o];
              const double go = g.data()[r * out + o];
              db_ref[o] += go;
              for (int64_t i = 0; i < in; ++i) {
                acc += static_cast<double>(x.data()[r * in + i]) * w.data()[o * in + i];
                dx_ref[r * in + i] += go * w.data()[o * in + i];
                dw_ref[o * in + i] += go * x.data()[r * in + i];
              }
              y_ref[r * out + o] = acc;
            }
          CHECK_ALLCLOSE_ARRAYS(y.data(), y_ref.data(), y.numel(), 1e-5 * static_cast<double>(in + 1), 1e-5);
          CHECK_ALLCLOSE_ARRAYS(x.grad().data(), dx_ref.data(), x.numel(), 1e-5 * static_cast<double>(out), 1e-5);
          CHECK_ALLCLOSE_ARRAYS(w.grad().data(), dw_ref.data(), w.numel(), 1e-5 * static_cast<double>(R), 1e-5);
          CHECK_ALLCLOSE_ARRAYS(b.grad().data(), db_ref.data(), b.numel(), 1e-5 * static_cast<double>(R), 1e-5);
        }
  }
}

TEST_CASE("linear: forward and backward match PyTorch float64") {
  // float32 here vs torch float64: atol 1e-5, rtol 1e-5.
  test::Fixture fx("conv_linear.mfx");
  const int64_t cases = static_cast<int64_t>(fx["counts"].data[1]);
  REQUIRE(cases >= 2);
  test::IsaRestore restore;
  for (Isa isa : available_isas()) {
    set_isa_for_testing(isa);
    for (int64_t c = 0; c < cases; ++c) {
      const std::string pre = "linear" + std::to_string(c) + ".";
      const bool has_bias = fx[pre + "config"].data[0] != 0;
      CAPTURE(isa_name(isa));
      CAPTURE(c);
      Tensor x = fx[pre + "x"].as_float(), w = fx[pre + "w"].as_float(), b;
      x.set_requires_grad(true);
      w.set_requires_grad(true);
      if (has_bias) {
        b = fx[pre + "b"].as_float();
        b.set_requires_grad(true);
      }
      Tensor y = linear(x, w, b);
      CHECK_ALLCLOSE(y, fx[pre + "y"].as_float(), 1e-5, 1e-5);
      Tensor dy = fx[pre + "dy"].as_float();
      backward(y, &dy);
      CHECK_ALLCLOSE(x.grad(), fx[pre + "dx"].as_float(), 1e-5, 1e-5);
      CHECK_ALLCLOSE(w.grad(), fx[pre + "dw"].as_float(), 1e-5, 1e-5);
      if (has_bias) CHECK_ALLCLOSE(b.grad(), fx[pre + "db"].as_float(), 1e-5, 1e-5);
    }
  }
}

TEST_CASE("matmul/linear: forward and backward are bit-identical at 1 and 2 threads") {
  // Covers the three schedules: many small GEMMs split across threads (attention-like batch),
  // one folded GEMM (shared b), and linear's column sums for dbias.
  test::ThreadRestore restore;
  struct Run {
    std::vector<float> values[7];
  } runs[2];
  Tensor a0 = test::uniform_tensor({64, 16, 32}, 1), b0 = test::uniform_tensor({64, 32, 16}, 2);
  Tensor c0 = test::uniform_tensor({4, 64, 96}, 3), s0 = test::uniform_tensor({96, 80}, 4);
  Tensor x0 = test::uniform_tensor({300, 96}, 5), w0 = test::uniform_tensor({130, 96}, 6), bias0 = test::uniform_tensor({130}, 7);
  for (int threads = 1; threads <= 2; ++threads) {
    set_num_threads(threads);
    Tensor a = a0.clone(), b = b0.clone(), c = c0.clone(), s = s0.clone(), x = x0.clone(), w = w0.clone(), bias = bias0.clone();
    for (Tensor* t : {&a, &b, &c, &s, &x, &w, &bias}) t->set_requires_grad(true);
    Tensor y1 = matmul(a, b.transpose_last2().contiguous().transpose_last2());  // b via a transposed view
    Tensor y2 = matmul(c, s);
    Tensor y3 = linear(x, w, bias);
    Tensor g1 = test::uniform_tensor(y1.shape(), 8), g2 = test::uniform_tensor(y2.shape(), 9), g3 = test::uniform_tensor(y3.shape(), 10);
    backward(y1, &g1);
    backward(y2, &g2);
    backward(y3, &g3);
    const Tensor outs[7] = {y1, a.grad(), b.grad(), s.grad(), y3, w.grad(), bias.grad()};
    for (int i = 0; i < 7; ++i) runs[threads - 1].values[i].assign(outs[i].data(), outs[i].data() + outs[i].numel());
  }
  for (int i = 0; i < 7; ++i) {
    CAPTURE(i);
    REQUIRE(runs[0].values[i].size() == runs[1].values[i].size());
    CHECK(std::memcmp(runs[0].values[i].data(), runs[1].values[i].data(), sizeof(float) * runs[0].values[i].size()) == 0);
  }
}
