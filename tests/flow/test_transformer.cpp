// Flow transformer tests: one encoder layer against PyTorch's nn.TransformerEncoderLayer with
// the same weights (forward and every gradient; tests/fixtures/gen_flow.py), gradient checks in
// double of the head split/merge ops and of the whole layer, dropout determinism.
#include <doctest/doctest.h>

#include <cmath>
#include <string>
#include <vector>

#include "core/autograd.h"
#include "core/ops/elementwise.h"
#include "core/ops/reduce.h"
#include "core/parallel.h"
#include "flow/dropout8.h"
#include "flow/heads_op.h"
#include "flow/transformer.h"
#include "tests/support/check.h"
#include "tests/support/fixture.h"
#include "tests/support/gradcheck.h"

using namespace mf;
using namespace mf::flow;

namespace {

const char* kParams[] = {"self_attn.in_proj_weight", "self_attn.in_proj_bias", "self_attn.out_proj.weight",
                         "self_attn.out_proj.bias",  "linear1.weight",         "linear1.bias",
                         "linear2.weight",           "linear2.bias",           "norm1.weight",
                         "norm1.bias",               "norm2.weight",           "norm2.bias"};

}  // namespace

TEST_CASE("encoder layer matches PyTorch nn.TransformerEncoderLayer forward and backward") {
  test::Fixture fx("flow.mfx");
  Rng rng(1);
  TransformerEncoderLayer layer(rng, 16, 4, 32, 0.0, Rng(2));
  layer.train();
  for (const char* name : kParams) {
    Tensor p = layer.parameter(name);
    CHECK_MESSAGE(p.shape() == fx[name].shape, name);
    p.copy_from_(fx[name].as_float());
  }
  Tensor x = fx["x"].as_float();
  x.set_requires_grad(true);
  Tensor y = layer.forward(x);
  CHECK_ALLCLOSE(y, fx["y"].as_float(), 1e-5, 1e-4);
  Tensor loss = sum_all(mul(y, fx["g"].as_float()));
  layer.zero_grad();
  backward(loss);
  CHECK_ALLCLOSE(x.grad(), fx["grad.x"].as_float(), 1e-5, 1e-4);
  for (const char* name : kParams) {
    INFO(name);
    CHECK_ALLCLOSE(layer.parameter(name).grad(), fx[std::string("grad.") + name].as_float(), 1e-5, 1e-4);
  }
}

TEST_CASE("split_heads and merge_heads are inverse permutations and pass gradient checks") {
  TensorD x = test::random_input({2, 3, 6}, 11);
  TensorD y = split_heads(x, 3);
  CHECK(y.shape() == Shape{6, 3, 2});
  // y[b*H + h, l, e] = x[b, l, h*E + e] at one hand-picked element: b 1, h 2, l 1, e 0
  CHECK(y.data()[((1 * 3 + 2) * 3 + 1) * 2 + 0] == x.data()[(1 * 3 + 1) * 6 + 2 * 2 + 0]);
  TensorD back = merge_heads(y, 3);
  CHECK_ALLCLOSE(back, x, 0.0, 0.0);
  auto split3 = [](const std::vector<TensorD>& in) { return split_heads(in[0], 3); };
  const std::vector<TensorD> xs{x};
  CHECK_GRADCHECK(split3, xs);
  TensorD z = test::random_input({6, 3, 2}, 12);
  auto merge2 = [](const std::vector<TensorD>& in) { return merge_heads(in[0], 2); };
  const std::vector<TensorD> zs{z};
  CHECK_GRADCHECK(merge2, zs);
  CHECK_THROWS_AS(split_heads(x, 4), ShapeError);
  CHECK_THROWS_AS(merge_heads(z, 4), ShapeError);
}

TEST_CASE("encoder layer passes a double-precision gradient check for input and weights") {
  const int64_t D = 8, F = 12, H = 2;
  EncoderLayerWeights<double> w;
  uint64_t seed = 100;
  auto rnd = [&](const Shape& s, double scale) { return mul_scalar(test::random_input(s, seed++), scale).detach(); };
  w.in_proj_weight = rnd({3 * D, D}, 0.5);
  w.in_proj_bias = rnd({3 * D}, 0.1);
  w.out_proj_weight = rnd({D, D}, 0.5);
  w.out_proj_bias = rnd({D}, 0.1);
  w.linear1_weight = rnd({F, D}, 0.5);
  w.linear1_bias = rnd({F}, 0.1);
  w.linear2_weight = rnd({D, F}, 0.5);
  w.linear2_bias = rnd({D}, 0.1);
  w.norm1_weight = add_scalar(rnd({D}, 0.2), 1.0).detach();
  w.norm1_bias = rnd({D}, 0.1);
  w.norm2_weight = add_scalar(rnd({D}, 0.2), 1.0).detach();
  w.norm2_bias = rnd({D}, 0.1);
  for (TensorD* t : {&w.in_proj_weight, &w.linear1_weight, &w.norm2_weight}) t->set_requires_grad(true);
  TensorD x = test::random_input({2, 3, D}, 5);
  auto f = [&](const std::vector<TensorD>& in) {
    EncoderLayerWeights<double> ww = w;
    ww.in_proj_weight = in[1];
    ww.linear1_weight = in[2];
    ww.norm2_weight = in[3];
    return encoder_layer_forward(in[0], ww, H);
  };
  const std::vector<TensorD> inputs{x, w.in_proj_weight, w.linear1_weight, w.norm2_weight};
  CHECK_GRADCHECK(f, inputs);
  CHECK_THROWS_AS(multi_head_attention(x, w.in_proj_weight, w.in_proj_bias, w.out_proj_weight, w.out_proj_bias, 3),
                  ShapeError);
}

TEST_CASE("encoder layer with dropout is deterministic and the same for 1 and 2 threads") {
  auto run = [](int threads) {
    set_num_threads(threads);
    Rng rng(3);
    TransformerEncoderLayer layer(rng, 32, 4, 64, 0.3, Rng(9));
    layer.train();
    Tensor x = Tensor::empty({4, 8, 32});
    Rng xr(4);
    for (int64_t i = 0; i < x.numel(); ++i) x.data()[i] = xr.uniform(-1, 1);
    Tensor a = layer.forward(x).clone();
    Tensor b = layer.forward(x).clone();  // the stream advanced: another mask
    layer.eval();
    Tensor c = layer.forward(x).clone();
    Tensor d = layer.forward(x).clone();
    return std::vector<Tensor>{a, b, c, d};
  };
  auto one = run(1), two = run(2);
  set_num_threads(2);
  for (size_t i = 0; i < one.size(); ++i) CHECK_ALLCLOSE(one[i], two[i], 0.0, 0.0);
  CHECK_FALSE(test::allclose(one[0], one[1], 1e-6, 0.0).ok);  // fresh masks per call in training
  CHECK_ALLCLOSE(one[2], one[3], 0.0, 0.0);                   // eval is deterministic
}

TEST_CASE("dropout8 keeps about 1 - p of the elements, scales them and passes a gradient check") {
  const int64_t n = 100003;
  Tensor x = Tensor::full({n}, 2.0f);
  const double p = 0.1;
  Tensor y = dropout8(x, p, Rng(5, 3), 17, true);
  int64_t kept = 0;
  for (int64_t i = 0; i < n; ++i) {
    const float v = y.data()[i];
    CHECK((v == 0.0f || v == static_cast<float>(2.0 / (1.0 - p))));
    kept += v != 0.0f;
  }
  CHECK(std::fabs(double(kept) / n - (1.0 - p)) < 0.005);  // binomial sd ~ 0.001
  // the mask of element i depends on i only: a shorter tensor is a prefix (awkward lengths)
  for (int64_t m : {1, 7, 8, 9, 17, 33}) {
    Tensor ym = dropout8(Tensor::full({m}, 2.0f), p, Rng(5, 3), 17, true);
    CHECK_ALLCLOSE_ARRAYS(ym.data(), y.data(), m, 0.0, 0.0);
  }
  // identity in eval mode and for p = 0; another block gives another mask
  CHECK(dropout8(x, p, Rng(5, 3), 17, false).data() == x.data());
  CHECK_FALSE(test::allclose(dropout8(x, p, Rng(5, 3), 18, true), y, 0.0, 0.0).ok);
  CHECK_THROWS_AS(dropout8(x, 1.0, Rng(1), 0, true), std::invalid_argument);
  TensorD xd = test::random_input({3, 11}, 8);
  auto f = [](const std::vector<TensorD>& in) { return dropout8(in[0], 0.3, Rng(2), 4, true); };
  const std::vector<TensorD> xs{xd};
  CHECK_GRADCHECK(f, xs);
}
