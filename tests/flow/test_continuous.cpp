// The continuous-latent variant (issue #8's ablation, no quantisation; flow/continuous_*.h):
// config validation, the Euler ODE, guidance, a toy pair whose coupled targets are a known
// affine map of the source latents (the trained flow must transport the source latents onto
// them), resume and thread-count bit-identity (feature loss on), x1_hat, the sampler's checks, the
// code_dim checks (config, discrete checkpoints), encode_latent, and the whole pipeline on
// random tokenizers written as run directories: train_flow -> load_flow_run -> retarget_motion.
#include <doctest/doctest.h>

#include <cmath>
#include <cstring>
#include <filesystem>
#include <unistd.h>
#include <vector>

#include "core/ops/reduce.h"
#include "core/parallel.h"
#include "flow/train_flow.h"
#include "flow/trainer.h"
#include "flow/continuous_sampler.h"
#include "flow/continuous_trainer.h"
#include "flow/data.h"
#include "flow/retarget.h"
#include "kinematics/character/conditions.h"
#include "kinematics/character/motion_features.h"
#include "nn/checkpoint.h"
#include "nn/training_utils.h"
#include "core/autograd.h"
#include "tests/kinematics/kin_test_motions.h"
#include "tests/support/check.h"
#include "tests/support/fixture.h"
#include "tests/support/flow_resume.h"
#include "tests/support/random_flow_run.h"
#include "tests/support/toy_flow.h"
#include "vq/trainer.h"

using namespace mf;
using namespace mf::flow;
namespace fs = std::filesystem;

namespace {

constexpr int64_t kC = 4, kLen = 8, kPatterns = 16, kPool = 256;

// The toy pair: kPatterns source latents z_p [C, L] (each row of the pool is one of them); the
// target pool holds the mapped copies y = A z + b, channel by channel (y[c] = a_c z[perm c] + b_c),
// shuffled (unpaired). The condition "pattern" is z[0, :] on both sides (so coupling finds the
// exact partner whenever the target batch holds it).
struct ContinuousToy {
  std::vector<int32_t> perm{2, 0, 3, 1};
  std::vector<float> a{1.5f, -0.8f, 2.0f, 0.6f}, b{0.5f, -1.0f, 0.2f, 3.0f};
  Tensor patterns;  // [P, C, L]
  FlowTrainData data;
  void map(const float* z, float* y) const {  // z, y [C, L]
    for (int64_t c = 0; c < kC; ++c)
      for (int64_t l = 0; l < kLen; ++l) y[c * kLen + l] = a[c] * z[perm[c] * kLen + l] + b[c];
  }
};

ContinuousToy make_continuous_toy(uint64_t seed) {
  ContinuousToy t;
  Rng rng(seed);
  t.patterns = Tensor::empty({kPatterns, kC, kLen});
  for (int64_t i = 0; i < t.patterns.numel(); ++i) t.patterns.data()[i] = static_cast<float>(rng.uniform(-2, 2));
  t.data.condition_names = {"null", "pattern"};
  t.data.condition_dims = {0, kLen};
  for (FlowSide* side : {&t.data.source, &t.data.target}) {
    side->latents = Tensor::empty({kPool, kC, kLen});
    side->features.resize(2);
    side->features[1] = Tensor::empty({kPool, kLen});
  }
  for (int64_t i = 0; i < kPool; ++i) {
    const int64_t ps = static_cast<int64_t>(rng.below(kPatterns)), pt = static_cast<int64_t>(rng.below(kPatterns));
    const float* zs = t.patterns.data() + ps * kC * kLen;
    const float* zt = t.patterns.data() + pt * kC * kLen;
    std::copy(zs, zs + kC * kLen, t.data.source.latents.data() + i * kC * kLen);
    t.map(zt, t.data.target.latents.data() + i * kC * kLen);
    std::copy(zs, zs + kLen, t.data.source.features[1].data() + i * kLen);
    std::copy(zt, zt + kLen, t.data.target.features[1].data() + i * kLen);
  }
  return t;
}

FlowConfig continuous_toy_config(int64_t iterations) {
  FlowConfig c = test::toy_pair_config(iterations);
  c.name = "toy-continuous";
  c.train.latent = "continuous";
  c.train.warmup = std::min<int64_t>(20, iterations / 4);
  return c;
}

std::string temp_dir(const std::string& name) {
  fs::path p = fs::temp_directory_path() / ("mf_cflow_test_" + name + "_" + std::to_string(::getpid()));
  fs::remove_all(p);
  return p.string();
}

std::vector<float> params_of(const Module& m) {
  std::vector<float> v;
  for (const Tensor& p : m.parameters()) v.insert(v.end(), p.data(), p.data() + p.numel());
  return v;
}

// A random (untrained) continuous model with set statistics: 2 conditions, 8 features.
std::shared_ptr<ContinuousFlowModel> random_continuous_model() {
  FlowArch a;
  a.d_model = 32;
  a.layers = 1;
  a.heads = 4;
  a.d_ff = 64;
  a.dropout = 0.0;
  a.seq_len = kLen;
  a.code_dim = kC;
  a.num_conditions = 2;
  a.cond_max_dim = kLen;
  auto m = std::make_shared<ContinuousFlowModel>(a, 5);
  m->set_latent_stats(false, {0.1, -0.2, 0.3, 0.0}, {1.0, 2.0, 0.5, 1.5});
  m->set_latent_stats(true, {1.0, 0.0, -1.0, 2.0}, {0.5, 1.0, 2.0, 1.0});
  m->eval();
  m->prepare_inference();
  return m;
}

Tensor uniform_tensor(const Shape& s, uint64_t seed, float lo = -1, float hi = 1) {
  Tensor t = Tensor::empty(s);
  Rng r(seed);
  for (int64_t i = 0; i < t.numel(); ++i) t.data()[i] = static_cast<float>(r.uniform(lo, hi));
  return t;
}

// Writes a random tokenizer as a train-vq run directory (what load_tokenizer reads).
std::string write_tokenizer_run(const vq::LoadedTokenizer& tok, const kin::LoadedCharacter& lc,
                                const kin::FeatureStats& stats, const std::string& name) {
  vq::VqConfig cfg;
  cfg.name = "random";
  cfg.arch = tok.model->arch;
  cfg.train.window = 32;
  const nlohmann::json identity = {{"character", lc.character->name()}, {"stats", stats.to_json()}, {"fps", 30.0}};
  const std::string dir = temp_dir(name);
  RunDir run(dir);
  save_checkpoint(run.latest_checkpoint(), make_checkpoint(*tok.model, nullptr, vq::vq_checkpoint_config(cfg, identity), 1));
  return dir;
}

kin::FeatureStats unit_stats(const kin::LoadedCharacter& lc) {
  kin::FeatureStats st;
  const int64_t D = kin::make_feature_layout(*lc.character).dim;
  st.mean.assign(D, 0.0);
  st.std.assign(D, 0.5);
  return st;
}

using kin::test_motions::straight_walk;

}  // namespace

TEST_CASE("continuous flow config: latent defaults to discrete and bad values name the field") {
  CHECK(load_flow_config("cpu").train.latent == "discrete");
  CHECK_FALSE(load_flow_config("paper").train.continuous());
  const FlowConfig cc = load_flow_config("cpu-continuous");
  CHECK(cc.train.continuous());
  // the same recipe as cpu otherwise
  const FlowConfig cpu = load_flow_config("cpu");
  CHECK(cc.arch.to_json() == cpu.arch.to_json());
  nlohmann::json a = cc.train.to_json(), b = cpu.train.to_json();
  CHECK(a.at("latent") == "continuous");
  a.erase("latent");
  CHECK(a == b);
  // discrete configs (and so discrete checkpoints' configs) carry neither field
  CHECK_FALSE(b.contains("latent"));
  CHECK_FALSE(cpu.arch.to_json().contains("code_dim"));
  nlohmann::json j = {{"train", {{"latent", "quantised"}}}};
  CHECK_THROWS_WITH_AS(parse_flow_config(j, "x.json"), doctest::Contains("'latent'"), std::invalid_argument);
  j = {{"train", {{"latent", 3}}}};
  CHECK_THROWS_WITH_AS(parse_flow_config(j, "x.json"), doctest::Contains("latent"), std::invalid_argument);
  FlowArch arch;
  arch.code_dim = 16;
  CHECK(flow_arch_from_json(arch.to_json(), "t").code_dim == 16);  // checkpoints read it back
  // ...but a config file may not set it (it is derived from the tokenizers)
  j = {{"arch", {{"d_model", 64}, {"code_dim", 16}}}};
  CHECK_THROWS_WITH_AS(parse_flow_config(j, "x.json"), doctest::Contains("x.json: arch field 'code_dim'"),
                       std::invalid_argument);
}

TEST_CASE("euler_integrate: constant velocity lands exactly and v = -x gives (1 - h)^steps") {
  const Tensor x0 = uniform_tensor({3, kLen, kC}, 1);
  const Tensor shift = uniform_tensor({3, kLen, kC}, 2);
  const Tensor x1 = euler_integrate([&](const Tensor&, double) { return shift; }, x0, 4);
  for (int64_t i = 0; i < x0.numel(); ++i) CHECK(x1.data()[i] == doctest::Approx(x0.data()[i] + shift.data()[i]).epsilon(1e-6));
  const Tensor xd = euler_integrate(
      [](const Tensor& x, double) {
        Tensor v = x.clone();
        for (int64_t i = 0; i < v.numel(); ++i) v.data()[i] = -v.data()[i];
        return v;
      },
      x0, 8);
  for (int64_t i = 0; i < x0.numel(); ++i) CHECK(xd.data()[i] == doctest::Approx(x0.data()[i] * std::pow(1.0 - 1.0 / 8, 8)).epsilon(1e-5));
  CHECK_THROWS_AS(euler_integrate([&](const Tensor&, double) { return shift; }, x0, 0), std::invalid_argument);
  CHECK_THROWS_AS(euler_integrate([&](const Tensor&, double) { return Tensor::zeros({1, 2}); }, x0, 2), ShapeError);
}

TEST_CASE("continuous sampler: guidance 0 ignores the condition and guidance 1 does not") {
  auto m = random_continuous_model();
  const Tensor z = uniform_tensor({5, kC, kLen}, 3);
  const Tensor phi_a = uniform_tensor({5, kLen}, 4, -2, 2), phi_b = uniform_tensor({5, kLen}, 5, -2, 2);
  const Tensor null_out = transport_latents(*m, z, 0, Tensor(), false, 1.0, 6);
  CHECK(null_out.shape() == Shape{5, kC, kLen});
  const Tensor g0a = transport_latents(*m, z, 1, phi_a, false, 0.0, 6);
  const Tensor g0b = transport_latents(*m, z, 1, phi_b, false, 0.0, 6);
  CHECK_ALLCLOSE(g0a, null_out, 0.0, 0.0);
  CHECK_ALLCLOSE(g0b, null_out, 0.0, 0.0);
  const Tensor g1a = transport_latents(*m, z, 1, phi_a, false, 1.0, 6);
  const Tensor g1b = transport_latents(*m, z, 1, phi_b, false, 1.0, 6);
  double diff = 0, diff_g = 0;
  const Tensor g2a = transport_latents(*m, z, 1, phi_a, false, 2.0, 6);
  for (int64_t i = 0; i < g1a.numel(); ++i) {
    diff += std::fabs(g1a.data()[i] - g1b.data()[i]);
    diff_g += std::fabs(g2a.data()[i] - g1a.data()[i]);
  }
  CHECK(diff > 1e-3);
  CHECK(diff_g > 1e-3);
  // deterministic: the same call gives the same latents
  CHECK_ALLCLOSE(transport_latents(*m, z, 1, phi_a, false, 2.0, 6), g2a, 0.0, 0.0);
  // The guidance-0 checks above cover the shortcut (only the null copy is evaluated); the mixing
  // v = v(null) + g (v(c) - v(null)) is checked here: one Euler step is affine in v and so is
  // destandardize, so the guided one-step result is the two one-step results mixed. g = 0.5 and
  // g = 2 catch swapped or sign-flipped mixing (they differ unless v(c) = v(null), checked first).
  const Tensor s_null = transport_latents(*m, z, 0, Tensor(), true, 1.0, 1);
  const Tensor s_c = transport_latents(*m, z, 1, phi_a, true, 1.0, 1);
  double gap = 0;
  for (int64_t i = 0; i < s_c.numel(); ++i) gap = std::max(gap, double(std::fabs(s_c.data()[i] - s_null.data()[i])));
  REQUIRE(gap > 1e-3);
  for (double g : {0.5, 2.0}) {
    INFO("guidance " << g);
    const Tensor s_g = transport_latents(*m, z, 1, phi_a, true, g, 1);
    Tensor want = Tensor::empty(s_g.shape());
    for (int64_t i = 0; i < s_g.numel(); ++i)
      want.data()[i] = static_cast<float>(s_null.data()[i] + g * (s_c.data()[i] - s_null.data()[i]));
    CHECK_ALLCLOSE(s_g, want, 1e-5, 1e-4);
  }
}

TEST_CASE("model_velocity refuses missing or misshapen features and states naming the function") {
  auto m = random_continuous_model();
  const Tensor phi = uniform_tensor({5, kLen}, 4);
  CHECK_THROWS_WITH_AS(model_velocity(*m, false, 1, Tensor(), 2.0, 5), doctest::Contains("model_velocity: condition 1"),
                       std::invalid_argument);
  CHECK_THROWS_WITH_AS(model_velocity(*m, false, 1, phi, 2.0, 4), doctest::Contains("phi must be [N = 4"),
                       std::invalid_argument);
  CHECK_THROWS_WITH_AS(model_velocity(*m, false, 1, uniform_tensor({5, kLen + 1}, 4), 1.0, 5),
                       doctest::Contains("dim_c <= 8"), std::invalid_argument);
  CHECK_THROWS_AS(model_velocity(*m, false, 1, uniform_tensor({5 * kLen}, 4), 1.0, 5), std::invalid_argument);
  const VelocityFn v = model_velocity(*m, false, 1, phi, 2.0, 5);
  CHECK(v(uniform_tensor({5, kLen, kC}, 6), 0.5).shape() == Shape{5, kLen, kC});
  CHECK_THROWS_WITH_AS(v(uniform_tensor({3, kLen, kC}, 6), 0.5), doctest::Contains("state must be [N = 5"),
                       std::invalid_argument);
  model_velocity(*m, false, 0, Tensor(), 1.0, 5);  // null needs no features
}

TEST_CASE("continuous x1_hat with v = u is the raw coupled latent of the output side in both directions") {
  auto m = random_continuous_model();  // the two sides' latent statistics differ
  const int64_t N = 6;
  const Tensor z_src = uniform_tensor({N, kC, kLen}, 11, -3, 3), z_tgt = uniform_tensor({N, kC, kLen}, 12, -3, 3);
  const Tensor x_src = m->standardize(z_src, false), x_tgt = m->standardize(z_tgt, true);  // [N, L, C]
  Rng r(13);
  for (int64_t dir : {0, 1}) {
    INFO("direction " << dir);
    // the trainer's path: x0 = input side, x1 = output side, x_t = (1 - t) x0 + t x1, u = x1 - x0
    const Tensor& x0 = dir == 0 ? x_src : x_tgt;
    const Tensor& x1 = dir == 0 ? x_tgt : x_src;
    Tensor xt = Tensor::empty(x0.shape()), u = Tensor::empty(x0.shape()), omt = Tensor::empty({N, 1, 1});
    const int64_t LC = kLen * kC;
    for (int64_t n = 0; n < N; ++n) {
      const float t = static_cast<float>(r.uniform(0, 1));
      omt.data()[n] = 1.0f - t;
      for (int64_t j = 0; j < LC; ++j) {
        const int64_t i = n * LC + j;
        xt.data()[i] = (1.0f - t) * x0.data()[i] + t * x1.data()[i];
        u.data()[i] = x1.data()[i] - x0.data()[i];
      }
    }
    const Tensor z1_hat = continuous_x1_hat(*m, xt, u, omt, dir);
    // float rounding of the path and the standardisation only; latents up to |3|, std down to 0.5
    CHECK_ALLCLOSE(z1_hat, dir == 0 ? z_tgt : z_src, 1e-5, 1e-5);
  }
}

TEST_CASE("continuous toy pair: the trained flow transports source latents onto their coupled targets") {
  ContinuousToy toy = make_continuous_toy(21);
  // 500 steps (was 800; CI time, issue #19): measured forward / reverse-of-forward relative
  // squared errors 0.050 / 0.025 (800 steps: 0.044 / 0.026; 400: 0.074 / 0.033) against the
  // bounds 0.1 / 0.15 below; L_FM 4.15 -> 1.41
  FlowConfig cfg = continuous_toy_config(500);
  ContinuousFlowTrainer tr(cfg, toy.data);
  CHECK(tr.arch().code_dim == kC);
  CHECK(tr.arch().seq_len == kLen);
  double first_fm = 0, last_fm = 0;
  for (int64_t s = 0; s < cfg.train.iterations; ++s) {
    const FlowStepStats st = tr.step(s);
    if (s < 20) first_fm += st.fm / 20;
    if (s >= cfg.train.iterations - 20) last_fm += st.fm / 20;
  }
  MESSAGE("continuous toy: L_FM " << first_fm << " -> " << last_fm);
  CHECK(last_fm < 0.5 * first_fm);
  ContinuousFlowModel& m = *tr.model;
  m.eval();
  m.prepare_inference();
  // every pattern, conditioned on its own feature: forward must land on A z + b
  const Tensor& z = toy.patterns;
  Tensor phi = Tensor::empty({kPatterns, kLen});
  for (int64_t p = 0; p < kPatterns; ++p)
    std::copy(z.data() + p * kC * kLen, z.data() + p * kC * kLen + kLen, phi.data() + p * kLen);
  const Tensor out = transport_latents(m, z, 1, phi, false, 1.0, 16);
  Tensor want = Tensor::empty({kPatterns, kC, kLen});
  for (int64_t p = 0; p < kPatterns; ++p) toy.map(z.data() + p * kC * kLen, want.data() + p * kC * kLen);
  // error relative to the targets' spread, per channel
  double err = 0, spread = 0;
  for (int64_t c = 0; c < kC; ++c) {
    double mean = 0;
    for (int64_t p = 0; p < kPatterns; ++p)
      for (int64_t l = 0; l < kLen; ++l) mean += want.data()[(p * kC + c) * kLen + l] / double(kPatterns * kLen);
    for (int64_t p = 0; p < kPatterns; ++p)
      for (int64_t l = 0; l < kLen; ++l) {
        const int64_t i = (p * kC + c) * kLen + l;
        err += std::pow(out.data()[i] - want.data()[i], 2);
        spread += std::pow(want.data()[i] - mean, 2);
      }
  }
  const double rel = err / spread;
  MESSAGE("continuous toy: forward relative squared error " << rel);
  CHECK(rel < 0.1);
  // reverse of forward returns near the input
  const Tensor back = transport_latents(m, out, 1, phi, true, 1.0, 16);
  double err_b = 0, spread_b = 0;
  for (int64_t i = 0; i < z.numel(); ++i) {
    err_b += std::pow(back.data()[i] - z.data()[i], 2);
    spread_b += std::pow(z.data()[i], 2);
  }
  MESSAGE("continuous toy: reverse-of-forward relative squared error " << err_b / spread_b);
  CHECK(err_b / spread_b < 0.15);
}

TEST_CASE("continuous train_flow resumed at step k ends bit-identical and 1 and 2 threads agree") {
  ContinuousToy toy = make_continuous_toy(3);
  // the feature loss on: a linear "decoder" Phi [B, L] = sum over channels of z [B, C, L]
  // (as tests/flow/test_flow_accumulate.cpp's toy), differentiable in z
  toy.data.decode_target = [](const Tensor& z, int64_t) { return sum(z, 1); };
  toy.data.decode_source = toy.data.decode_target;
  FlowConfig cfg = continuous_toy_config(8);
  cfg.train.warmup = 2;
  cfg.train.alpha = 0.5;
  cfg.arch.dropout = 0.1;  // the dropout streams are restored too
  {
    ContinuousFlowTrainer tr(cfg, toy.data);
    int feat_steps = 0;
    for (int64_t s = 0; s < cfg.train.iterations; ++s) feat_steps += tr.step(s).feat > 0;
    REQUIRE(feat_steps > 0);  // the run below trains through the feature loss
  }
  auto params_of_run = [](const FlowTrainResult& r) {
    REQUIRE(r.continuous);
    CHECK_FALSE(r.model);
    return params_of(*r.continuous);
  };
  test::check_resume_bit_identical(cfg, toy.data, temp_dir("full"), temp_dir("resumed"), params_of_run,
                                   [](const FlowTrainResult&, const std::string&, const std::string& b) {
    const Checkpoint ck = load_checkpoint(RunDir(b, false).latest_checkpoint());
    CHECK(ck.config.at("train").at("latent") == "continuous");
    CHECK(ck.config.at("arch").at("code_dim") == kC);
  });
}

TEST_CASE("continuous trainer stops on a non-finite loss naming the step and the tensor") {
  ContinuousToy toy = make_continuous_toy(5);
  FlowConfig cfg = continuous_toy_config(6);
  ContinuousFlowTrainer tr(cfg, toy.data);
  tr.step(0);
  // a NaN in the forward head makes every forward velocity, so the loss of step 2 (1-based), NaN
  tr.model->head_velocity_target->weight.data()[0] = std::nanf("");
  CHECK_THROWS_WITH_AS(tr.step(1), doctest::Contains("step 2: non-finite values in loss"), std::runtime_error);
}

TEST_CASE("continuous trainer refuses data parallel, missing latents and unequal code_dim") {
  ContinuousToy toy = make_continuous_toy(4);
  FlowConfig cfg = continuous_toy_config(4);
  FlowRunOptions o;
  o.progress_out = nullptr;
  o.run_dir = temp_dir("dp");
  o.accumulate = 2;
  CHECK_THROWS_WITH_AS(train_flow(cfg, toy.data, o), doctest::Contains("does not support data parallel"),
                       std::invalid_argument);
  CHECK_THROWS_AS(check_continuous_single_process(cfg, 2, 1), std::invalid_argument);
  FlowConfig discrete = cfg;
  discrete.train.latent = "discrete";
  check_continuous_single_process(discrete, 2, 4);  // the discrete flow runs data parallel
  fs::remove_all(o.run_dir);
  FlowTrainData no_latents = toy.data;
  no_latents.target.latents = Tensor();
  CHECK_THROWS_WITH_AS(ContinuousFlowTrainer(cfg, no_latents), doctest::Contains("needs target latents"),
                       std::invalid_argument);
  FlowTrainData wide = toy.data;
  wide.target.latents = Tensor::zeros({kPool, kC + 1, kLen});
  CHECK_THROWS_WITH_AS(ContinuousFlowTrainer(cfg, wide), doctest::Contains("code_dim"), std::invalid_argument);
  // the tokenizer pair's check names both tokenizers and their widths
  FlowPair pair;
  pair.source_lc = kin::load_character_by_name("human");
  pair.target_lc = kin::load_character_by_name("half-human");
  pair.source_tok = test::random_tokenizer(pair.source_lc, 1);
  vq::VqArch narrow = pair.source_tok.model->arch;
  narrow.input_dim = kin::make_feature_layout(*pair.target_lc.character).dim;
  narrow.code_dim = 8;
  pair.target_tok.model = std::make_shared<vq::VqVae>(narrow, 2);
  pair.target_tok.path = "narrow-tokenizer";
  CHECK_THROWS_WITH_AS(continuous_code_dim(pair),
                       doctest::Contains("random-human has code_dim 16 but the target tokenizer narrow-tokenizer has code_dim 8"),
                       std::invalid_argument);
}

TEST_CASE("discrete runs record no code_dim and load_flow_run decides the variant from train.latent alone") {
  // the discrete trainer clears a stray arch.code_dim (as from a checkpoint's arch)
  ContinuousToy toy = make_continuous_toy(6);
  FlowTrainData d = toy.data;
  for (FlowSide* side : {&d.source, &d.target}) {
    side->tokens = IndexTensor::empty({kPool, kLen});
    for (int64_t i = 0; i < side->tokens.numel(); ++i) side->tokens.data()[i] = static_cast<int32_t>(i % 5);
    side->vocab = 5;
    side->latents = Tensor();
  }
  FlowConfig cfg = continuous_toy_config(4);
  cfg.train.latent = "discrete";
  cfg.arch.code_dim = 16;
  FlowTrainer tr(cfg, d);
  CHECK(tr.arch().code_dim == 0);
  CHECK_FALSE(flow_checkpoint_config(tr.cfg, tr.arch(), {}).at("arch").contains("code_dim"));
  // discrete data without tokens reports the tokens first (not its features' row count)
  FlowTrainData no_tokens = toy.data;
  no_tokens.source.latents = Tensor();
  no_tokens.target.latents = Tensor();
  CHECK_THROWS_WITH_AS(FlowTrainer(cfg, no_tokens), doctest::Contains("source tokens must be [N >= 1, L]"),
                       std::invalid_argument);

  // a discrete checkpoint that carries code_dim (written by d56085e's trainer) still loads as discrete
  const kin::LoadedCharacter human = kin::load_character_by_name("human"), half = kin::load_character_by_name("half-human");
  const std::string src_dir =
      write_tokenizer_run(test::random_tokenizer(human, 1), human, unit_stats(human), "dtok_src");
  const std::string tgt_dir = write_tokenizer_run(test::random_tokenizer(half, 2), half, unit_stats(half), "dtok_tgt");
  const std::vector<std::string> names{"null", "root-vel"};
  const FlowPair pair = load_flow_pair(src_dir, tgt_dir, names);
  FlowArch a;
  a.d_model = 16;
  a.layers = 1;
  a.heads = 2;
  a.d_ff = 32;
  a.seq_len = 8;
  a.source_vocab = a.target_vocab = 64;
  a.num_conditions = static_cast<int64_t>(pair.conditions.size());
  for (const kin::PairCondition& pc : pair.conditions)
    a.cond_max_dim = std::max<int64_t>(a.cond_max_dim, pc.source.dim());
  FlowModel discrete(a, 3);
  FlowArch stray = a;
  stray.code_dim = 16;
  const nlohmann::json identity = {{"source_tokenizer", src_dir}, {"target_tokenizer", tgt_dir}, {"conditions", names}};
  const std::string run_dir = temp_dir("stray_code_dim");
  {
    RunDir run(run_dir);
    save_checkpoint(run.latest_checkpoint(),
                    make_checkpoint(discrete, nullptr, flow_checkpoint_config(cfg, stray, identity), 1));
  }
  const FlowRun run = load_flow_run(run_dir);
  CHECK_FALSE(run.is_continuous());
  CHECK(run.model);
  fs::remove_all(run_dir);
  fs::remove_all(src_dir);
  fs::remove_all(tgt_dir);
}

TEST_CASE("VqVae encode_latent checks its input and its quantised latent is encode bit for bit") {
  const kin::LoadedCharacter human = kin::load_character_by_name("human");
  vq::LoadedTokenizer tok = test::random_tokenizer(human, 1);
  const int64_t D = tok.model->arch.input_dim;
  const Tensor x = uniform_tensor({3, D, 32}, 9, -0.5f, 0.5f);
  const Tensor z = tok.model->encode_latent(x);
  CHECK(z.shape() == Shape{3, tok.model->arch.code_dim, 8});
  const IndexTensor a = tok.model->encode(x), b = tok.model->quantize_latent(z);
  REQUIRE(a.shape() == b.shape());
  CHECK(std::memcmp(a.data(), b.data(), a.numel() * sizeof(int32_t)) == 0);
  CHECK_THROWS_WITH_AS(tok.model->encode_latent(uniform_tensor({3, D + 1, 32}, 9)),
                       doctest::Contains("VqVae::encode_latent"), ShapeError);
  CHECK_THROWS_WITH_AS(tok.model->quantize_latent(uniform_tensor({3, 5, 8}, 9)),
                       doctest::Contains("VqVae::quantize_latent"), ShapeError);
}

TEST_CASE("continuous run end to end: train_flow, load_flow_run and retarget_motion give the target's motion") {
  // random tokenizers (code_dim 16) written as train-vq run directories
  const kin::LoadedCharacter human = kin::load_character_by_name("human"), half = kin::load_character_by_name("half-human");
  const std::string src_dir = write_tokenizer_run(test::random_tokenizer(human, 1), human, unit_stats(human), "tok_src");
  const std::string tgt_dir = write_tokenizer_run(test::random_tokenizer(half, 2), half, unit_stats(half), "tok_tgt");
  const std::vector<std::string> names{"null", "root-vel"};
  FlowPair pair = load_flow_pair(src_dir, tgt_dir, names);
  REQUIRE(continuous_code_dim(pair) == 16);
  // training data straight from random normalised windows (what build_flow_train_data makes from datasets)
  const int64_t Ds = pair.source_tok.model->arch.input_dim, Dt = pair.target_tok.model->arch.input_dim;
  FlowTrainData data;
  data.source = make_flow_side(pair, false, uniform_tensor({24, Ds, 32}, 6, -0.2f, 0.2f), true);
  data.target = make_flow_side(pair, true, uniform_tensor({24, Dt, 32}, 7, -0.2f, 0.2f), true);
  REQUIRE(data.source.latents.shape() == Shape{24, 16, 8});
  for (const kin::PairCondition& pc : pair.conditions) {
    data.condition_names.push_back(pc.name);
    data.condition_dims.push_back(pc.source.dim());
  }
  data.decode_target = make_feature_decoder(pair, true);
  data.decode_source = make_feature_decoder(pair, false);
  FlowConfig cfg = continuous_toy_config(6);
  cfg.train.batch = 8;
  cfg.train.coupling_k = 8;
  cfg.train.warmup = 1;
  cfg.train.p_mask = 0.0;
  // the feature loss (Eq. 12 through the frozen decoder) runs on condition steps
  {
    ContinuousFlowTrainer tr(cfg, data);
    bool saw_feat = false;
    for (int64_t s = 0; s < 6; ++s) {
      const FlowStepStats st = tr.step(s);
      if (st.condition == 1) {
        saw_feat = true;
        CHECK(st.feat > 0);
        CHECK(st.loss == doctest::Approx(st.fm + cfg.train.alpha * st.feat).epsilon(1e-5));
      }
    }
    CHECK(saw_feat);
    for (const Tensor& p : pair.target_tok.model->parameters()) CHECK_FALSE(p.grad().defined());
  }
  FlowRunOptions o;
  o.progress_out = nullptr;
  o.run_dir = temp_dir("run");
  o.identity = {{"source_tokenizer", src_dir}, {"target_tokenizer", tgt_dir}, {"source_character", "human"},
                {"target_character", "half-human"}, {"conditions", names}};
  train_flow(cfg, data, o);
  FlowRun run = load_flow_run(o.run_dir);
  REQUIRE(run.is_continuous());
  CHECK_FALSE(run.model);
  CHECK(run.continuous->code_dim() == 16);
  RetargetOptions ro;
  ro.condition = "root-vel";
  ro.guidance = 2.0;
  ro.steps = 4;
  for (int frames : {20, 75}) {
    INFO("frames " << frames);
    const kin::Motion in = straight_walk(*human.character, frames);
    const kin::Motion out = retarget_motion(run, in, ro);
    REQUIRE(out.frames.size() == in.frames.size());
    // a motion of the target character: its pose has the target's joint count
    CHECK(out.frames[0].joint_values.size() == half.character->rest_pose().joint_values.size());
    const kin::TrajectoryStart a = kin::trajectory_start(*human.character, in);
    const kin::TrajectoryStart b = kin::trajectory_start(*half.character, out);
    CHECK(b.x == doctest::Approx(a.x).epsilon(1e-6));
  }
  const WindowResult wr = retarget_windows(run, uniform_tensor({2, Ds, 32}, 8, -0.2f, 0.2f), ro);
  CHECK(wr.output.shape() == Shape{2, Dt, 32});
  CHECK_FALSE(wr.output_codes.defined());
  ro.reverse = true;
  CHECK(retarget_motion(run, straight_walk(*half.character, 40), ro).frames.size() == 40);
  CHECK_THROWS_WITH_AS(retarget_tokens(run, IndexTensor::zeros({1, 8}), Tensor(), ro), doctest::Contains("continuous"),
                       std::invalid_argument);
  fs::remove_all(o.run_dir);
  fs::remove_all(src_dir);
  fs::remove_all(tgt_dir);
}

TEST_CASE("continuous flow model forward matches the PyTorch reference (flow_continuous.mfx)") {
  // tests/fixtures/gen_flow_continuous.py: d 16, 2 layers, 4 heads, d_ff 32, C 4, L 8, 3 conditions, maxdim 2
  test::Fixture fx("flow_continuous.mfx");
  FlowArch a;
  a.d_model = 16;
  a.layers = 2;
  a.heads = 4;
  a.d_ff = 32;
  a.dropout = 0.0;
  a.seq_len = 8;
  a.code_dim = 4;
  a.num_conditions = 3;
  a.cond_max_dim = 2;
  ContinuousFlowModel m(a, 1);
  int copied = 0;
  for (const NamedTensor& p : m.named_parameters()) {
    INFO(p.name);
    REQUIRE(p.tensor.shape() == fx[p.name].shape);
    Tensor dst = p.tensor;
    dst.copy_from_(fx[p.name].as_float());
    ++copied;
  }
  CHECK(copied == 40);  // every PyTorch parameter has its C++ namesake
  m.eval();
  ContinuousFlowInput in;
  in.x = fx["x"].as_float();
  const Tensor t = fx["t"].as_float();
  in.t.assign(t.data(), t.data() + t.numel());
  in.cond = fx["cond"].as_float();
  in.null_mask = fx["null_mask"].as_float();
  const Tensor dir = fx["direction"].as_float();
  in.direction = IndexTensor::empty({dir.numel()});
  for (int64_t i = 0; i < dir.numel(); ++i) in.direction.data()[i] = static_cast<int32_t>(dir.data()[i]);
  for (bool prepared : {false, true}) {
    INFO("prepare_inference " << prepared);
    if (prepared) m.prepare_inference();
    NoGradGuard ng;
    const Tensor h = m.encode(in);
    CHECK_ALLCLOSE(h, fx["hidden"].as_float(), 1e-5, 1e-4);
    CHECK_ALLCLOSE(m.velocity_target(h), fx["v_target"].as_float(), 1e-5, 1e-4);
    CHECK_ALLCLOSE(m.velocity_source(h), fx["v_source"].as_float(), 1e-5, 1e-4);
  }
}
