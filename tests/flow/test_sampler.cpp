// Sampler tests: driven by a fixed dummy posterior, the Euler sampler leaves a fraction of about
// 1 - kappa(q) of positions on input tokens at time q (sampled and most-likely modes, linear and
// quadratic kappa); guided posteriors (Eq. 10) mix, clip and renormalise as documented; gamma = 0
// equals the unconditional model; the sampler is deterministic for a seed.
#include <doctest/doctest.h>

#include <algorithm>
#include <cmath>
#include <cstring>
#include <numeric>
#include <vector>

#include "core/autograd.h"
#include "core/kernels/guided_posterior.h"
#include "core/ops/nn.h"
#include "core/rng.h"
#include "flow/model.h"
#include "flow/retarget.h"
#include "flow/sampler.h"
#include "tests/support/check.h"

using namespace mf;
using namespace mf::flow;

namespace {

// Uniform posterior over V output tokens for every position.
PosteriorFn uniform_posterior(int64_t V) {
  return [V](const IndexTensor& x, double) { return Tensor::full({x.size(0), x.size(1), V}, 1.0f / float(V)); };
}

IndexTensor input_tokens(int64_t B, int64_t L, int64_t Vin) {
  IndexTensor x = IndexTensor::empty({B, L});
  for (int64_t i = 0; i < x.numel(); ++i) x.data()[i] = static_cast<int32_t>(i % Vin);
  return x;
}

}  // namespace

TEST_CASE("dummy posterior with kappa = q leaves about 1 - q of positions on source tokens") {
  const int64_t B = 64, L = 64, Vin = 5, V = 7;  // output ids [Vin, Vin + V)
  for (bool sample : {true, false}) {
    INFO("sample " << sample);
    SamplerOptions o;
    o.steps = 16;
    o.sample = sample;
    o.seed = 3;
    std::vector<double> frac;
    IndexTensor out = euler_sample(uniform_posterior(V), input_tokens(B, L, Vin), Vin, V, o, &frac);
    REQUIRE(frac.size() == 16);
    for (int s = 0; s < 16; ++s) {
      const double q = (s + 1) / 16.0;
      // sampled: binomial over 4096 positions, sd <= 0.008; most likely: exact round(lambda m)
      CHECK(std::fabs(frac[s] - (1.0 - q)) <= (sample ? 0.03 : 1e-12));
    }
    CHECK(frac.back() == 0.0);
    for (int64_t i = 0; i < out.numel(); ++i) CHECK((out.data()[i] >= 0 && out.data()[i] < V));
  }
}

TEST_CASE("dummy posterior with kappa = q^2 follows 1 - q^2") {
  SamplerOptions o;
  o.steps = 8;
  o.sample = true;
  o.kappa.exponent = 2.0;
  std::vector<double> frac;
  euler_sample(uniform_posterior(3), input_tokens(64, 64, 4), 4, 3, o, &frac);
  for (int s = 0; s < 8; ++s) {
    const double q = (s + 1) / 8.0;
    CHECK(std::fabs(frac[s] - (1.0 - q * q)) <= 0.03);
  }
}

TEST_CASE("sampler is deterministic for a seed and draws tokens in proportion to the posterior") {
  // posterior: token 0 with 0.75, token 1 with 0.25 everywhere
  PosteriorFn p = [](const IndexTensor& x, double) {
    Tensor t = Tensor::empty({x.size(0), x.size(1), 2});
    for (int64_t i = 0; i < x.numel(); ++i) t.data()[2 * i] = 0.75f, t.data()[2 * i + 1] = 0.25f;
    return t;
  };
  SamplerOptions o;
  o.sample = true;
  o.seed = 11;
  IndexTensor a = euler_sample(p, input_tokens(32, 32, 3), 3, 2, o);
  IndexTensor b = euler_sample(p, input_tokens(32, 32, 3), 3, 2, o);
  int64_t ones = 0;
  for (int64_t i = 0; i < a.numel(); ++i) {
    CHECK(a.data()[i] == b.data()[i]);
    ones += a.data()[i];
  }
  CHECK(std::fabs(double(ones) / a.numel() - 0.25) < 0.04);
  o.sample = false;
  IndexTensor m = euler_sample(p, input_tokens(4, 8, 3), 3, 2, o);
  for (int64_t i = 0; i < m.numel(); ++i) CHECK(m.data()[i] == 0);  // the most likely token
  o.steps = 0;
  CHECK_THROWS_AS(euler_sample(p, input_tokens(1, 2, 3), 3, 2, o), std::invalid_argument);
}

TEST_CASE("guided posterior mixes, clips negative mass and renormalises") {
  const float n[] = {0.5f, 0.5f, 0.2f, 0.8f}, c[] = {0.9f, 0.1f, 0.6f, 0.4f};
  Tensor pn = Tensor::from({2, 2}, n), pc = Tensor::from({2, 2}, c);
  CHECK_ALLCLOSE(guided_posterior(pn, pc, 0.0), pn, 0.0, 0.0);
  CHECK_ALLCLOSE(guided_posterior(pn, pc, 1.0), pc, 0.0, 0.0);
  const float half[] = {0.7f, 0.3f, 0.4f, 0.6f};
  CHECK_ALLCLOSE(guided_posterior(pn, pc, 0.5), Tensor::from({2, 2}, half), 1e-7, 0.0);
  // gamma 2: row 0 -> (1.3, -0.3) -> clip (1.3, 0) -> (1, 0); row 1 -> (1.0, 0.0) unchanged
  const float two[] = {1.0f, 0.0f, 1.0f, 0.0f};
  CHECK_ALLCLOSE(guided_posterior(pn, pc, 2.0), Tensor::from({2, 2}, two), 1e-6, 0.0);
}

TEST_CASE("guided posterior: flow's path and infer's engine path give identical bytes, equal to the contract") {
  // flow: guided_posterior on [L, V] tensors; infer/engine.cpp: guided_posterior_rows over its
  // probs buffer [2L, V] (the null copy's rows first, then the condition's). Both are compared
  // byte for byte with guided_posterior.h's contract written out one row at a time (the float mix,
  // then a row with a negative entry clipped and divided by its sum in double, or p_cond where that
  // sum is 0), on softmaxes of random logits.
  auto contract = [](const float* p_null, const float* p_cond, int64_t rows, int64_t V, double g) {
    const float a = static_cast<float>(1.0 - g), c = static_cast<float>(g);
    std::vector<float> out;
    for (int64_t r = 0; r < rows; ++r) {
      std::vector<float> mix(static_cast<size_t>(V));
      for (int64_t v = 0; v < V; ++v) mix[v] = a * p_null[r * V + v] + c * p_cond[r * V + v];
      if (std::any_of(mix.begin(), mix.end(), [](float x) { return x < 0; })) {
        for (float& x : mix) x = std::max(x, 0.0f);
        const double sum = std::accumulate(mix.begin(), mix.end(), 0.0);
        if (sum > 0) {
          for (float& x : mix) x = static_cast<float>(x / sum);
        } else {
          mix.assign(p_cond + r * V, p_cond + (r + 1) * V);
        }
      }
      out.insert(out.end(), mix.begin(), mix.end());
    }
    return out;
  };
  Rng rng(23, 4);
  for (int64_t V : {5, 64, 257}) {
    const int64_t L = 8;
    Tensor logits = Tensor::empty({2 * L, V});
    for (int64_t i = 0; i < logits.numel(); ++i) logits.data()[i] = static_cast<float>(3.0 * rng.normal());
    const Tensor probs = softmax(logits).contiguous();  // [2L, V]: rows [0, L) null, [L, 2L) condition
    const Tensor p_null = probs.narrow0(0, L).contiguous(), p_cond = probs.narrow0(L, L).contiguous();
    for (double g : {0.0, 1.0, 1.5, 2.0, 4.0, -0.5}) {
      INFO("V " << V << ", guidance " << g);
      const Tensor flow_path = guided_posterior(p_null, p_cond, g);
      std::vector<float> infer_path(static_cast<size_t>(L * V));
      guided_posterior_rows(infer_path.data(), probs.data(), probs.data() + L * V, L, V, g);
      const std::vector<float> expected = contract(probs.data(), probs.data() + L * V, L, V, g);
      CHECK(std::memcmp(flow_path.data(), infer_path.data(), infer_path.size() * sizeof(float)) == 0);
      CHECK(std::memcmp(infer_path.data(), expected.data(), expected.size() * sizeof(float)) == 0);
      // and the formula itself, in double: p = (1 - g) p_null + g p_cond where nothing clips
      bool clipped = false;
      for (int64_t i = 0; i < L * V; ++i) clipped |= (1 - g) * p_null.data()[i] + g * p_cond.data()[i] < 0;
      if (!clipped)
        for (int64_t i = 0; i < L * V; ++i)
          CHECK(infer_path[i] == doctest::Approx((1 - g) * p_null.data()[i] + g * p_cond.data()[i]).epsilon(1e-5));
    }
  }
}

TEST_CASE("guidance 0 equals the unconditional model and guidance 1 differs from it") {
  FlowArch a;
  a.d_model = 32;
  a.layers = 2;
  a.heads = 4;
  a.d_ff = 64;
  a.dropout = 0.0;
  a.seq_len = 8;
  a.source_vocab = 10;
  a.target_vocab = 12;
  a.num_conditions = 2;
  a.cond_max_dim = 3;
  FlowModel m(a, 5);
  m.eval();
  IndexTensor codes = input_tokens(6, 8, 10);
  Tensor phi = Tensor::empty({6, 3});
  for (int64_t i = 0; i < phi.numel(); ++i) phi.data()[i] = 0.3f * float(i % 7) - 1.0f;
  for (bool sample : {false, true}) {
    SamplerOptions so;
    so.sample = sample;
    so.seed = 2;
    IndexTensor g0 = sample_codes(m, codes, 1, phi, false, 0.0, so);
    IndexTensor un = sample_codes(m, codes, 0, Tensor(), false, 1.0, so);
    for (int64_t i = 0; i < g0.numel(); ++i) CHECK(g0.data()[i] == un.data()[i]);
  }
  // the conditional posterior is not the unconditional one (the condition reaches the model)
  Tensor p1 = model_posterior(m, false, 1, phi, 1.0)(codes, 0.5);
  Tensor p0 = model_posterior(m, false, 0, Tensor(), 1.0)(codes, 0.5);
  CHECK_FALSE(test::allclose(p1, p0, 1e-6, 0.0).ok);
  // and guidance 0.5 is their average
  Tensor ph = model_posterior(m, false, 1, phi, 0.5)(codes, 0.5);
  Tensor avg = Tensor::empty(p0.shape());
  for (int64_t i = 0; i < avg.numel(); ++i) avg.data()[i] = 0.5f * p0.data()[i] + 0.5f * p1.data()[i];
  CHECK_ALLCLOSE(ph, avg, 1e-6, 1e-5);
}

TEST_CASE("the inference path (W^T copies) gives the training path's posteriors and is dropped in training") {
  FlowArch a;
  a.d_model = 32;
  a.layers = 2;
  a.heads = 4;
  a.d_ff = 64;
  a.dropout = 0.1;
  a.seq_len = 8;
  a.source_vocab = 10;
  a.target_vocab = 12;
  a.num_conditions = 2;
  a.cond_max_dim = 3;
  FlowModel m(a, 6);
  m.eval();
  IndexTensor codes = input_tokens(5, 8, 22);
  Tensor phi = Tensor::full({5, 3}, 0.25f);
  Tensor plain = model_posterior(m, true, 1, phi, 1.5)(codes, 0.25);
  m.prepare_inference();
  CHECK(m.layers[0]->has_inference_cache());
  Tensor fast = model_posterior(m, true, 1, phi, 1.5)(codes, 0.25);
  CHECK_ALLCLOSE(fast, plain, 1e-6, 1e-4);  // another GEMM path: last bits only
  m.train();
  CHECK_FALSE(m.layers[0]->has_inference_cache());
}

TEST_CASE("fixed positions keep their tokens and first_step skips the steps before it") {
  const int64_t B = 4, L = 8, Vin = 5, V = 7;
  IndexTensor fixed = IndexTensor::full({B, L}, -1);
  for (int64_t b = 0; b < B; ++b)
    for (int64_t l = 0; l < L / 2; ++l) fixed.data()[b * L + l] = static_cast<int32_t>((b + l) % V);
  // a posterior that puts all mass on token 6: every free position ends there
  PosteriorFn six = [V](const IndexTensor& x, double) {
    Tensor t = Tensor::zeros({x.size(0), x.size(1), V});
    for (int64_t i = 0; i < x.numel(); ++i) t.data()[i * V + 6] = 1.0f;
    return t;
  };
  for (bool sample : {false, true}) {
    INFO("sample " << sample);
    SamplerOptions o;
    o.steps = 16;
    o.first_step = 8;
    o.sample = sample;
    std::vector<double> frac;
    const IndexTensor out = euler_sample(six, input_tokens(B, L, Vin), Vin, V, o, &frac, &fixed);
    CHECK(frac.size() == 8);
    CHECK(frac.front() < 0.5);  // half the positions are held output tokens from the start
    for (int64_t i = 0; i < out.numel(); ++i) CHECK(out.data()[i] == (fixed.data()[i] >= 0 ? fixed.data()[i] : 6));
  }
  SamplerOptions o;
  o.first_step = 16;  // == steps
  CHECK_THROWS_WITH_AS(euler_sample(six, input_tokens(B, L, Vin), Vin, V, o), doctest::Contains("first_step"),
                       std::invalid_argument);
  o.first_step = 0;
  IndexTensor bad = IndexTensor::full({B, L}, V);  // outside [-1, V)
  CHECK_THROWS_WITH_AS(euler_sample(six, input_tokens(B, L, Vin), Vin, V, o, nullptr, &bad), doctest::Contains("fixed token"),
                       std::invalid_argument);
  IndexTensor narrow = IndexTensor::full({B, L - 1}, -1);
  CHECK_THROWS_AS(euler_sample(six, input_tokens(B, L, Vin), Vin, V, o, nullptr, &narrow), std::invalid_argument);
}
