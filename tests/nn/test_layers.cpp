// Layers: forward against naive double-precision references, parameter gradients reaching the
// registered tensors, PyTorch-default initialisation statistics, modes and misuse.
#include <doctest/doctest.h>

#include <cmath>
#include <cstring>
#include <vector>

#include "core/autograd.h"
#include "core/ops/elementwise.h"
#include "core/ops/reduce.h"
#include "core/parallel.h"
#include "nn/layers.h"
#include "tests/support/check.h"
#include "tests/support/fixture.h"

using namespace mf;

namespace {

Tensor random_tensor(const Shape& s, uint64_t seed, float lo = -1, float hi = 1) {
  Tensor t = Tensor::empty(s);
  Rng rng(seed);
  for (int64_t i = 0; i < t.numel(); ++i) t.data()[i] = rng.uniform(lo, hi);
  return t;
}

struct Stats {
  double min, max, mean, var;
};
Stats stats_of(const Tensor& t) {
  Stats s{1e300, -1e300, 0, 0};
  for (int64_t i = 0; i < t.numel(); ++i) {
    const double v = t.data()[i];
    s.min = std::min(s.min, v);
    s.max = std::max(s.max, v);
    s.mean += v;
  }
  s.mean /= t.numel();
  for (int64_t i = 0; i < t.numel(); ++i) s.var += (t.data()[i] - s.mean) * (t.data()[i] - s.mean);
  s.var /= t.numel();
  return s;
}

// U(-b, b): mean 0 (sd b/sqrt(3n)), variance b^2/3 (relative sd sqrt(0.8/n)); 5 sigma.
void check_uniform(const Tensor& t, double bound, const char* what) {
  INFO(what << " (" << t.numel() << " values, bound " << bound << ")");
  const Stats s = stats_of(t);
  const double n = static_cast<double>(t.numel());
  CHECK(s.min >= -bound);
  CHECK(s.max < bound);
  CHECK(std::fabs(s.mean) <= 5 * bound / std::sqrt(3 * n));
  CHECK(std::fabs(s.var / (bound * bound / 3) - 1) <= 5 * std::sqrt(0.8 / n));
  if (n >= 1000) {  // the range is really used
    CHECK(s.max > bound * (1 - 20 / n));
    CHECK(s.min < -bound * (1 - 20 / n));
  }
}

}  // namespace

TEST_CASE("init: kaiming_uniform(a = sqrt 5) is U(+-1/sqrt(fan_in)), torch's bound and sample statistics agree") {
  // The bound formula: gain(leaky_relu, sqrt 5) * sqrt(3 / fan_in) = 1 / sqrt(fan_in).
  for (int64_t fan_in : {1, 3, 7, 64, 512, 1536})
    CHECK(kaiming_uniform_bound(fan_in, std::sqrt(5.0)) == doctest::Approx(1.0 / std::sqrt(double(fan_in))).epsilon(1e-12));
  CHECK(fan_in_of({256, 512}) == 512);
  CHECK(fan_in_of({512, 128, 4}) == 512);
  CHECK_THROWS_AS(fan_in_of({5}), ShapeError);

  test::Fixture fx("nn_init.mfx");
  Rng rng(123);
  Linear lin(rng, 512, 256);
  Conv1d conv(rng, 128, 512, 4);
  struct Case {
    const char* name;
    Tensor w, b;
    double bound;
  } cases[] = {{"linear", lin.weight, lin.bias, 1.0 / std::sqrt(512.0)}, {"conv1d", conv.weight, conv.bias, 1.0 / std::sqrt(512.0)}};
  for (const auto& c : cases) {
    INFO(c.name);
    CHECK(fx[std::string(c.name) + "_bound"].data[0] == doctest::Approx(c.bound).epsilon(1e-12));
    check_uniform(c.w, c.bound, "weight");
    check_uniform(c.b, c.bound, "bias");
    // torch's own sample (another generator) has the same statistics within sampling noise.
    const auto& tw = fx[std::string(c.name) + "_weight_stats"].data;
    const Stats s = stats_of(c.w);
    const double n = static_cast<double>(c.w.numel());
    CHECK(std::fabs(s.var - tw[3]) <= 7 * std::sqrt(0.8 / n) * c.bound * c.bound / 3);
    CHECK(std::fabs(s.mean - tw[2]) <= 7 * c.bound / std::sqrt(3 * n));
    CHECK(tw[0] >= -c.bound);
    CHECK(tw[1] <= c.bound);
  }
  CHECK(lin.weight.shape() == Shape{256, 512});
  CHECK(conv.weight.shape() == Shape{512, 128, 4});
  CHECK(conv.bias.shape() == Shape{512});
}

TEST_CASE("init: deterministic from the seed, independent of the thread count, Embedding ~ N(0, 1)") {
  const int saved = num_threads();
  Tensor w[2];
  for (int t = 0; t < 2; ++t) {
    set_num_threads(t + 1);
    Rng rng(42);
    Linear lin(rng, 300, 200);  // 60000 weights: parallel fill
    w[t] = lin.weight;
    CHECK(rng.counter() == 60000 + 200);  // weight draws, then bias draws
  }
  set_num_threads(saved);
  CHECK(std::memcmp(w[0].data(), w[1].data(), sizeof(float) * w[0].numel()) == 0);
  Rng other(43);
  Linear lin2(other, 300, 200);
  CHECK(std::memcmp(w[0].data(), lin2.weight.data(), sizeof(float) * w[0].numel()) != 0);

  Rng rng(7);
  Embedding emb(rng, 512, 64);
  const Stats s = stats_of(emb.weight);
  const double n = static_cast<double>(emb.weight.numel());
  CHECK(std::fabs(s.mean) <= 5 / std::sqrt(n));
  CHECK(std::fabs(s.var - 1) <= 5 * std::sqrt(2 / n));
  // Fourth moment of a normal is 3: tells it from a uniform of the same variance (1.8).
  double m4 = 0;
  for (int64_t i = 0; i < emb.weight.numel(); ++i) m4 += std::pow(emb.weight.data()[i] - s.mean, 4);
  CHECK(m4 / n / (s.var * s.var) == doctest::Approx(3.0).epsilon(0.1));
}

TEST_CASE("Linear: forward is x W^T + b, gradients reach weight and bias") {
  Rng rng(1);
  Linear lin(rng, 5, 3);
  Tensor x = random_tensor({2, 4, 5}, 2);
  Tensor y = lin.forward(x);
  REQUIRE(y.shape() == Shape{2, 4, 3});
  for (int64_t r = 0; r < 8; ++r)
    for (int64_t o = 0; o < 3; ++o) {
      double acc = lin.bias.data()[o];
      for (int64_t i = 0; i < 5; ++i) acc += double(x.data()[r * 5 + i]) * lin.weight.data()[o * 5 + i];
      CHECK(y.data()[r * 3 + o] == doctest::Approx(acc).epsilon(1e-5));
    }
  // L = sum(y * R): dW[o, i] = sum_r R[r, o] x[r, i], db[o] = sum_r R[r, o].
  const Tensor R = random_tensor({2, 4, 3}, 3);
  backward(sum_all(mul(lin.forward(x), R)));
  for (int64_t o = 0; o < 3; ++o) {
    double db = 0;
    for (int64_t r = 0; r < 8; ++r) db += R.data()[r * 3 + o];
    CHECK(lin.bias.grad().data()[o] == doctest::Approx(db).epsilon(1e-5));
    for (int64_t i = 0; i < 5; ++i) {
      double dw = 0;
      for (int64_t r = 0; r < 8; ++r) dw += double(R.data()[r * 3 + o]) * x.data()[r * 5 + i];
      CHECK(lin.weight.grad().data()[o * 5 + i] == doctest::Approx(dw).epsilon(1e-5));
    }
  }
  Linear nobias(rng, 5, 3, false);
  CHECK_FALSE(nobias.bias.defined());
  CHECK(nobias.named_parameters().size() == 1);
  CHECK_THROWS_WITH_AS(lin.forward(Tensor::zeros({2, 4})), doctest::Contains("Linear(5, 3)"), ShapeError);
  CHECK_THROWS_AS(Linear(rng, 0, 3), std::invalid_argument);
}

TEST_CASE("Conv1d: forward matches a naive convolution (stride, padding, dilation), weight gradient too") {
  const int64_t N = 2, Ci = 3, Co = 4, K = 3, T = 11;
  struct Geo {
    int64_t stride, padding, dilation;
  };
  for (Geo g : {Geo{1, 1, 1}, Geo{2, 1, 1}, Geo{1, 3, 3}, Geo{2, 0, 2}}) {
    INFO("stride " << g.stride << " padding " << g.padding << " dilation " << g.dilation);
    Rng rng(5);
    Conv1d conv(rng, Ci, Co, K, g.stride, g.padding, g.dilation);
    Tensor x = random_tensor({N, Ci, T}, 6);
    Tensor y = conv.forward(x);
    const int64_t To = (T + 2 * g.padding - g.dilation * (K - 1) - 1) / g.stride + 1;
    REQUIRE(y.shape() == Shape{N, Co, To});
    const Tensor R = random_tensor({N, Co, To}, 7);
    std::vector<double> dw(Co * Ci * K, 0.0);
    for (int64_t n = 0; n < N; ++n)
      for (int64_t co = 0; co < Co; ++co)
        for (int64_t t = 0; t < To; ++t) {
          double acc = conv.bias.data()[co];
          for (int64_t ci = 0; ci < Ci; ++ci)
            for (int64_t k = 0; k < K; ++k) {
              const int64_t s = t * g.stride - g.padding + k * g.dilation;
              if (s < 0 || s >= T) continue;
              const double xv = x.data()[(n * Ci + ci) * T + s];
              acc += double(conv.weight.data()[(co * Ci + ci) * K + k]) * xv;
              dw[(co * Ci + ci) * K + k] += R.data()[(n * Co + co) * To + t] * xv;
            }
          CHECK(y.data()[(n * Co + co) * To + t] == doctest::Approx(acc).epsilon(1e-5));
        }
    backward(sum_all(mul(conv.forward(x), R)));
    CHECK_ALLCLOSE_ARRAYS(conv.weight.grad().data(), dw.data(), Co * Ci * K, 1e-5, 1e-5);
  }
  Rng rng(1);
  Conv1d conv(rng, 3, 4, 3);
  CHECK_THROWS_WITH_AS(conv.forward(Tensor::zeros({2, 5, 8})), doctest::Contains("must be [N, 3, T]"), ShapeError);
  CHECK_THROWS_AS(Conv1d(rng, 3, 4, 3, 0), std::invalid_argument);
}

TEST_CASE("activations, Upsample, LayerNorm, Embedding: forward against formulas") {
  const Tensor x = random_tensor({2, 3, 4}, 9, -3, 3);
  const Tensor r = ReLU().forward(x), g = GELU().forward(x), s = SiLU().forward(x);
  for (int64_t i = 0; i < x.numel(); ++i) {
    const double v = x.data()[i];
    CHECK(r.data()[i] == doctest::Approx(v > 0 ? v : 0.0));
    CHECK(g.data()[i] == doctest::Approx(0.5 * v * (1 + std::erf(v / std::sqrt(2.0)))).epsilon(1e-5));
    CHECK(s.data()[i] == doctest::Approx(v / (1 + std::exp(-v))).epsilon(1e-5));
  }
  const Tensor u = Upsample().forward(x);
  REQUIRE(u.shape() == Shape{2, 3, 8});
  for (int64_t i = 0; i < u.numel(); ++i) CHECK(u.data()[i] == x.data()[(i / 8) * 4 + (i % 8) / 2]);
  CHECK_THROWS_AS(Upsample(3), std::invalid_argument);

  LayerNorm ln(4);
  CHECK(ln.weight.at(0) == 1.0f);
  CHECK(ln.bias.at(3) == 0.0f);
  const Tensor y = ln.forward(x);
  for (int64_t row = 0; row < 6; ++row) {
    double m = 0, v = 0;
    for (int j = 0; j < 4; ++j) m += x.data()[row * 4 + j];
    m /= 4;
    for (int j = 0; j < 4; ++j) v += std::pow(x.data()[row * 4 + j] - m, 2);
    v /= 4;
    for (int j = 0; j < 4; ++j)
      CHECK(y.data()[row * 4 + j] == doctest::Approx((x.data()[row * 4 + j] - m) / std::sqrt(v + 1e-5)).epsilon(1e-4));
  }
  CHECK(LayerNorm(4, 1e-5, false).named_parameters().empty());

  Rng rng(2);
  Embedding emb(rng, 10, 3);
  const int32_t ids_v[4] = {3, 0, 9, 3};
  const Tensor e = emb.forward(IndexTensor::from({2, 2}, ids_v));
  REQUIRE(e.shape() == Shape{2, 2, 3});
  for (int p = 0; p < 4; ++p)
    for (int j = 0; j < 3; ++j) CHECK(e.data()[p * 3 + j] == emb.weight.data()[ids_v[p] * 3 + j]);
  CHECK_THROWS_AS(emb.forward(x), std::logic_error);
}

TEST_CASE("Dropout: identity in eval, inverted scaling and fresh masks in training, the stream restores the mask") {
  Dropout d(0.25, Rng(11, 0));
  const Tensor x = Tensor::full({4, 1000}, 2.0f);
  d.eval();
  CHECK(d.forward(x).data() == x.data());
  d.train();
  const Tensor y1 = d.forward(x);
  const Rng after_first = d.named_rng_states()[0].second;
  CHECK(after_first.counter() == 4000);
  const Tensor y2 = d.forward(x);
  int64_t zeros = 0, differ = 0;
  for (int64_t i = 0; i < x.numel(); ++i) {
    const float v = y1.data()[i];
    CHECK((v == 0.0f || v == doctest::Approx(2.0 / 0.75)));
    zeros += v == 0.0f;
    differ += (y1.data()[i] == 0.0f) != (y2.data()[i] == 0.0f);
  }
  CHECK(std::fabs(zeros / 4000.0 - 0.25) < 0.03);  // binomial sd 0.007
  CHECK(differ > 0);
  // Restoring the stream state reproduces the second mask exactly.
  *d.named_rngs()[0].second = after_first;
  const Tensor y2_again = d.forward(x);
  CHECK(std::memcmp(y2.data(), y2_again.data(), sizeof(float) * x.numel()) == 0);
  CHECK_THROWS_AS(Dropout(1.5, Rng(1)), std::invalid_argument);
}

TEST_CASE("Sequential: children 0, 1, ..., forward chains them") {
  Rng rng(4);
  Sequential seq;
  auto l0 = seq.emplace_back<Linear>(rng, 3, 5);
  seq.emplace_back<ReLU>();
  auto l2 = seq.emplace_back<Linear>(rng, 5, 2);
  CHECK(seq.size() == 3);
  CHECK(&seq[1] != nullptr);
  std::vector<std::string> names;
  for (const auto& nt : seq.named_parameters()) names.push_back(nt.name);
  CHECK(names == std::vector<std::string>{"0.weight", "0.bias", "2.weight", "2.bias"});
  const Tensor x = random_tensor({4, 3}, 5);
  const Tensor expect = l2->forward(relu(l0->forward(x)));
  CHECK_ALLCLOSE(seq.forward(x), expect, 0.0, 0.0);
  Sequential from_list({std::make_shared<ReLU>(), std::make_shared<GELU>()});
  CHECK(from_list.size() == 2);
  CHECK(from_list.named_children()[1].first == "1");
}
