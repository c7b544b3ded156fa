// End-to-end flow training on a toy pair whose correct mapping is known: the "target character"
// is a relabelled copy of the source (every code c becomes perm[c], position by position, as a
// mirrored or scaled copy of a character maps its tokens). The two pools are unpaired (the
// target pool is the mapped source pool shuffled); a per-position condition feature g(code)
// lets the coupling find partners. The trained model must recover the mapping on new random
// sequences (token accuracy >= 90 %), and reverse of forward must return the input. The mapping
// test trains the CPU-SIZE model (issue #7): the architecture of the built-in cpu config
// (assets/configs/flow-cpu.json: d_model 128, 3 layers, 4 heads, d_ff 512); under MF_SANITIZED=1
// (the ASan/UBSan CI, where it would be too slow) it keeps the smaller d_model 32, 2-layer model. Also: exact
// resume, the feature-loss path, and bad data errors (on the small model).
#include <doctest/doctest.h>

#include <algorithm>
#include <fstream>
#include <sstream>
#include <cmath>
#include <cstdlib>
#include <cstring>
#include <filesystem>
#include <unistd.h>
#include <vector>

#include "core/autograd.h"
#include "core/ops/elementwise.h"
#include "core/ops/reduce.h"
#include "core/parallel.h"
#include "flow/data.h"
#include "flow/retarget.h"
#include "flow/train_flow.h"
#include "flow/trainer.h"
#include "nn/checkpoint.h"
#include "tests/support/check.h"
#include "tests/support/flow_resume.h"
#include "tests/support/toy_flow.h"

using namespace mf;
using namespace mf::flow;
namespace fs = std::filesystem;

namespace {

constexpr int64_t kVocab = 16, kLen = 8, kPool = 256;

struct Toy {
  std::vector<int32_t> perm;   // source code -> target code
  std::vector<float> g;        // per source code feature value
  FlowTrainData data;
};

// Features of a source sequence: g(x[l]) per position; of a target sequence: g(perm^-1(y[l])).
void features_of(const Toy& toy, const int32_t* x, bool target, float* out) {
  for (int64_t l = 0; l < kLen; ++l) {
    int32_t c = x[l];
    if (target) c = static_cast<int32_t>(std::find(toy.perm.begin(), toy.perm.end(), c) - toy.perm.begin());
    out[l] = toy.g[c];
  }
}

Toy make_toy(uint64_t seed) {
  Toy t;
  Rng rng(seed);
  t.perm.resize(kVocab);
  for (int64_t i = 0; i < kVocab; ++i) t.perm[i] = static_cast<int32_t>(i);
  for (int64_t i = kVocab - 1; i > 0; --i) std::swap(t.perm[i], t.perm[rng.below(uint64_t(i + 1))]);
  for (int64_t i = 0; i < kVocab; ++i) t.g.push_back(static_cast<float>(rng.uniform(-2, 2)));
  IndexTensor src = IndexTensor::empty({kPool, kLen}), tgt = IndexTensor::empty({kPool, kLen});
  for (int64_t i = 0; i < src.numel(); ++i) src.data()[i] = static_cast<int32_t>(rng.below(kVocab));
  std::vector<int64_t> order(kPool);
  for (int64_t i = 0; i < kPool; ++i) order[i] = i;
  for (int64_t i = kPool - 1; i > 0; --i) std::swap(order[i], order[rng.below(uint64_t(i + 1))]);
  for (int64_t i = 0; i < kPool; ++i)
    for (int64_t l = 0; l < kLen; ++l) tgt.data()[i * kLen + l] = t.perm[src.data()[order[i] * kLen + l]];
  t.data.condition_names = {"null", "per-position"};
  t.data.condition_dims = {0, kLen};
  for (FlowSide* side : {&t.data.source, &t.data.target}) {
    const bool is_t = side == &t.data.target;
    side->tokens = is_t ? tgt : src;
    side->vocab = kVocab;
    side->features.resize(2);
    side->features[1] = Tensor::empty({kPool, kLen});
    for (int64_t i = 0; i < kPool; ++i)
      features_of(t, side->tokens.data() + i * kLen, is_t, side->features[1].data() + i * kLen);
  }
  return t;
}

using test::toy_pair_config;

bool sanitized() {
  const char* v = std::getenv("MF_SANITIZED");
  return v != nullptr && std::strcmp(v, "") != 0 && std::strcmp(v, "0") != 0;
}

// The toy recipe on the cpu config's architecture (its dropout 0.1 included); the learning rate
// lowered for the 4x wider model. 300 steps: measured 99.0 % forward and 98.2 % reverse-of-forward
// accuracy (200 steps already gave 97.7 % / 95.9 %), about 19 s of CPU.
FlowConfig toy_cpu_size_config(int64_t iterations) {
  FlowConfig c = toy_pair_config(iterations);
  c.arch = load_flow_config("cpu").arch;
  c.name = "toy-cpu-size";
  c.train.lr = 1e-3;
  return c;
}

std::string temp_dir(const std::string& name) {
  fs::path p = fs::temp_directory_path() / ("mf_flow_test_" + name + "_" + std::to_string(::getpid()));
  fs::remove_all(p);
  return p.string();
}

double accuracy(const IndexTensor& got, const IndexTensor& want) {
  int64_t ok = 0;
  for (int64_t i = 0; i < got.numel(); ++i) ok += got.data()[i] == want.data()[i];
  return double(ok) / double(got.numel());
}

}  // namespace

TEST_CASE("toy pair: the trained cpu-size flow recovers a known token mapping and reverse returns the input") {
  Toy toy = make_toy(21);
  const bool small = sanitized();
  FlowConfig cfg = small ? toy_pair_config(400) : toy_cpu_size_config(300);
  if (!small) {
    // the architecture really is the cpu config's (flow-cpu.json)
    CHECK(cfg.arch.d_model == 128);
    CHECK(cfg.arch.layers == 3);
    CHECK(cfg.arch.heads == 4);
    CHECK(cfg.arch.d_ff == 512);
  }
  MESSAGE("toy model: d_model " << cfg.arch.d_model << ", " << cfg.arch.layers << " layers, " << cfg.arch.heads
                                << " heads, d_ff " << cfg.arch.d_ff << ", " << cfg.train.iterations << " steps");
  FlowTrainer tr(cfg, toy.data);
  for (int64_t s = 0; s < cfg.train.iterations; ++s) tr.step(s);
  FlowModel& m = *tr.model;
  m.eval();
  // new random sequences (not in the pool)
  const int64_t N = 64;
  Rng rng(99);
  IndexTensor x = IndexTensor::empty({N, kLen}), want = IndexTensor::empty({N, kLen});
  Tensor phi = Tensor::empty({N, kLen});
  for (int64_t i = 0; i < x.numel(); ++i) {
    x.data()[i] = static_cast<int32_t>(rng.below(kVocab));
    want.data()[i] = toy.perm[x.data()[i]];
  }
  for (int64_t i = 0; i < N; ++i) features_of(toy, x.data() + i * kLen, false, phi.data() + i * kLen);
  SamplerOptions so;
  IndexTensor y = sample_codes(m, x, 1, phi, false, 1.0, so);
  const double acc = accuracy(y, want);
  MESSAGE("toy forward token accuracy " << acc);
  CHECK(acc >= 0.9);
  // reverse of forward, conditioned on the features measured on the forward output
  Tensor phi_y = Tensor::empty({N, kLen});
  for (int64_t i = 0; i < N; ++i) features_of(toy, y.data() + i * kLen, true, phi_y.data() + i * kLen);
  IndexTensor back = sample_codes(m, y, 1, phi_y, true, 1.0, so);
  const double acc_back = accuracy(back, x);
  MESSAGE("toy reverse-of-forward token accuracy " << acc_back);
  CHECK(acc_back >= 0.9);
  // sampled variations follow the mapping far above chance (1/16) and differ between seeds
  so.sample = true;
  so.seed = 4;
  IndexTensor v = sample_codes(m, x, 1, phi, false, 1.0, so);
  so.seed = 5;
  IndexTensor v2 = sample_codes(m, x, 1, phi, false, 1.0, so);
  MESSAGE("toy sampled token accuracy " << accuracy(v, want));
  CHECK(accuracy(v, want) >= 0.2);
  CHECK(accuracy(v, v2) < 1.0);
  // guidance 0 is the unconditional (null) model: the per-position features no longer matter
  so.sample = false;
  Tensor phi_other = Tensor::empty({N, kLen});
  for (int64_t i = 0; i < phi_other.numel(); ++i) phi_other.data()[i] = static_cast<float>(rng.uniform(-2, 2));
  IndexTensor u = sample_codes(m, x, 1, phi, false, 0.0, so);
  IndexTensor u2 = sample_codes(m, x, 1, phi_other, false, 0.0, so);
  MESSAGE("toy guidance-0 token accuracy " << accuracy(u, want));
  CHECK(accuracy(u, u2) == 1.0);
}

TEST_CASE("train_flow resumed at step k ends bit-identical to an uninterrupted run (1 and 2 threads)") {
  Toy toy = make_toy(5);
  FlowConfig cfg = toy_pair_config(8);
  cfg.arch.dropout = 0.1;  // dropout streams are part of the state
  cfg.train.batch = 32;
  cfg.train.coupling_k = 48;
  cfg.train.coupling = "ot";
  cfg.train.checkpoint_every = 3;
  cfg.train.warmup = 2;
  auto params_of = [](const FlowTrainResult& r) {
    std::vector<float> v;
    for (const Tensor& p : r.model->parameters()) v.insert(v.end(), p.data(), p.data() + p.numel());
    return v;
  };
  test::check_resume_bit_identical(cfg, toy.data, temp_dir("full"), temp_dir("resumed"), params_of,
                                   [](const FlowTrainResult&, const std::string& a, const std::string& b) {
    // per-condition L_FM beside it: one row per log row (the resumed run's first part stopped at
    // step 4 and logged there), the last at step 8
    auto read_all = [](const fs::path& p) {
      std::ifstream in(p);
      std::stringstream ss;
      ss << in.rdbuf();
      return ss.str();
    };
    const std::string cond_full = read_all(fs::path(a) / "log_conditions.csv");
    CHECK(cond_full.rfind("step,l_fm:null,", 0) == 0);
    const std::string cond_resumed = read_all(fs::path(b) / "log_conditions.csv");
    CHECK(std::count(cond_full.begin(), cond_full.end(), '\n') == 2);
    CHECK(std::count(cond_resumed.begin(), cond_resumed.end(), '\n') == 3);
    CHECK(cond_resumed.find("\n8,") != std::string::npos);
  });
}

TEST_CASE("feature loss flows through a frozen decoder into the transformer, not into the decoder") {
  Toy toy = make_toy(8);
  // "decoder": Phi = mean over the L positions of the first kLen code channels of z [B, C, L]
  const int64_t C = kLen;
  Tensor dec_w = Tensor::full({1, C, 1}, 0.5f);  // frozen weight: no grad
  toy.data.target_codebook = Tensor::empty({kVocab, C});
  toy.data.source_codebook = Tensor::empty({kVocab, C});
  Rng r(3);
  for (int64_t i = 0; i < kVocab * C; ++i) {
    toy.data.target_codebook.data()[i] = r.uniform(-1, 1);
    toy.data.source_codebook.data()[i] = r.uniform(-1, 1);
  }
  toy.data.decode_target = [dec_w](const Tensor& z, int64_t) { return mean(mul(z, dec_w), 2); };
  toy.data.decode_source = toy.data.decode_target;
  FlowConfig cfg = toy_pair_config(4);
  cfg.train.warmup = 1;
  cfg.train.batch = 16;
  cfg.train.coupling_k = 16;
  cfg.train.alpha = 0.2;
  cfg.train.p_mask = 0.0;
  FlowTrainer tr(cfg, toy.data);
  bool saw_feat = false;
  for (int64_t s = 0; s < 12; ++s) {
    FlowStepStats st = tr.step(s % 4);
    if (st.condition == 1) {
      saw_feat = true;
      CHECK(st.feat > 0);
      CHECK(st.loss == doctest::Approx(st.fm + 0.2 * st.feat).epsilon(1e-5));
      CHECK(st.coupling_cost >= 0);
    } else {
      CHECK(st.feat == 0);
    }
  }
  CHECK(saw_feat);
  CHECK_FALSE(dec_w.grad().defined());
}

TEST_CASE("flow trainer rejects inconsistent data with a clear message") {
  Toy toy = make_toy(1);
  toy.data.target.tokens.data()[3] = 99;
  CHECK_THROWS_WITH_AS(FlowTrainer(toy_pair_config(2), toy.data), doctest::Contains("outside the vocabulary"),
                       std::invalid_argument);
  Toy toy2 = make_toy(1);
  toy2.data.condition_names[0] = "root-vel";
  CHECK_THROWS_WITH_AS(FlowTrainer(toy_pair_config(2), toy2.data), doctest::Contains("must start with null"),
                       std::invalid_argument);
  FlowConfig bad = toy_pair_config(2);
  bad.train.batch = 1000;
  CHECK_THROWS_WITH_AS(bad.train.validate("cfg"), doctest::Contains("batch"), std::invalid_argument);
  CHECK_THROWS_WITH_AS(parse_flow_config(nlohmann::json{{"train", {{"lr_typo", 1}}}}, "x.json"),
                       doctest::Contains("unknown field 'lr_typo'"), std::invalid_argument);
  // The float-to-integer cast fuzz_vq_config found in the tokenizer config, here too.
  CHECK_THROWS_WITH_AS(parse_flow_config(nlohmann::json{{"train", {{"batch", 1e88}}}}, "x.json"),
                       doctest::Contains("field 'batch' expected an integer, found 1e+88"), std::invalid_argument);
  CHECK(parse_flow_config(nlohmann::json{{"train", {{"batch", 16.0}}}}, "x.json").train.batch == 16);
  // Found by tests/fuzz/fuzz_flow_config: a "name" that is not a string escaped as nlohmann's
  // type_error 302 instead of the reader's invalid_argument.
  CHECK_THROWS_WITH_AS(parse_flow_config(nlohmann::json{{"name", {{"a", 1}}}}, "x.json"),
                       doctest::Contains("x.json: field 'name' has the wrong type"), std::invalid_argument);
}

TEST_CASE("the built-in flow configs load: paper is Table 3, cpu is smaller") {
  const FlowConfig paper = load_flow_config("paper"), cpu = load_flow_config("cpu");
  CHECK(paper.arch.d_model == 512);
  CHECK(paper.arch.layers == 6);
  CHECK(paper.arch.heads == 8);
  CHECK(paper.arch.d_ff == 2048);
  CHECK(paper.arch.dropout == doctest::Approx(0.1));
  CHECK(paper.train.iterations == 200000);
  CHECK(paper.train.lr == doctest::Approx(1e-4));
  CHECK(paper.train.weight_decay == doctest::Approx(1e-2));
  CHECK(paper.train.warmup == 1000);
  CHECK(paper.train.alpha == doctest::Approx(0.2));
  CHECK(cpu.arch.d_model < paper.arch.d_model);
  CHECK(cpu.train.iterations < paper.train.iterations);
  // the cpu recipe's two departures from Table 3, measured on the real capture (docs/results.md)
  CHECK(cpu.train.alpha == doctest::Approx(1.0));
  CHECK(cpu.train.coupling_segments == 4);
  CHECK(paper.train.coupling_segments == 1);
  CHECK_FALSE(paper.train.to_json().contains("coupling_segments"));  // unsegmented configs (and checkpoints) keep their form
  CHECK_THROWS_WITH_AS(load_flow_config("tiny"), doctest::Contains("no built-in config"), std::invalid_argument);
}

TEST_CASE("flow config: coupling random and coupling_metric cosine parse and bad values name the field") {
  nlohmann::json j = load_flow_config("demo").document;
  j["train"]["coupling"] = "random";
  j["train"]["coupling_metric"] = "cosine";
  const FlowConfig c = parse_flow_config(j, "test.json");
  CHECK(c.train.coupling == "random");
  CHECK(c.train.coupling_metric == "cosine");
  CHECK(c.train.to_json().at("coupling_metric") == "cosine");
  j["train"]["coupling_metric"] = "manhattan";
  CHECK_THROWS_WITH_AS(parse_flow_config(j, "test.json"), doctest::Contains("coupling_metric"), std::invalid_argument);
  j["train"]["coupling_metric"] = "sqeuclidean";
  j["train"]["coupling"] = "hungarian";
  CHECK_THROWS_WITH_AS(parse_flow_config(j, "test.json"), doctest::Contains("'coupling'"), std::invalid_argument);
  j["train"]["coupling"] = "paired";  // the oracle
  CHECK(parse_flow_config(j, "test.json").train.coupling == "paired");
  j["train"]["coupling_segments"] = 2;
  const FlowConfig seg = parse_flow_config(j, "test.json");
  CHECK(seg.train.coupling_segments == 2);
  CHECK(parse_flow_config(nlohmann::json{{"train", seg.train.to_json()}}, "rt.json").train.coupling_segments == 2);
  j["train"]["coupling_segments"] = 0;
  CHECK_THROWS_WITH_AS(parse_flow_config(j, "test.json"), doctest::Contains("coupling_segments"), std::invalid_argument);
  // segment_condition: off by default and then absent from the saved config; needs segments; discrete only
  CHECK_FALSE(seg.train.segment_condition);
  CHECK_FALSE(seg.train.to_json().contains("segment_condition"));
  j["train"]["coupling_segments"] = 4;
  j["train"]["segment_condition"] = true;
  const FlowConfig sc = parse_flow_config(j, "test.json");
  CHECK(sc.train.segment_condition);
  CHECK(parse_flow_config(nlohmann::json{{"train", sc.train.to_json()}}, "rt.json").train.segment_condition);
  CHECK(condition_segments_of(sc.train) == 4);
  CHECK(condition_segments_of(seg.train) == 1);
  j["train"]["coupling_segments"] = 1;
  CHECK_THROWS_WITH_AS(parse_flow_config(j, "test.json"), doctest::Contains("'segment_condition' needs coupling_segments"),
                       std::invalid_argument);
  j["train"]["coupling_segments"] = 4;
  j["train"]["latent"] = "continuous";
  CHECK_THROWS_WITH_AS(parse_flow_config(j, "test.json"), doctest::Contains("discrete flow only"), std::invalid_argument);
  j["train"]["latent"] = "discrete";
  j["train"]["segment_condition"] = false;
  // coupling_base: absent from unbased configs; saved with its weight; the weight must be >= 0
  CHECK_FALSE(sc.train.to_json().contains("coupling_base"));
  j["train"]["coupling_base"] = {"local-ee:legs"};
  j["train"]["coupling_base_weight"] = 0.5;
  const FlowConfig cb = parse_flow_config(j, "test.json");
  const FlowConfig cb2 = parse_flow_config(nlohmann::json{{"train", cb.train.to_json()}}, "rt.json");
  CHECK(cb2.train.coupling_base == std::vector<std::string>{"local-ee:legs"});
  CHECK(cb2.train.coupling_base_weight == 0.5);
  // names the pair lacks are dropped and returned (one config for every target); none left throws
  FlowTrainOptions both = cb2.train;
  both.coupling_base = {"local-ee:both-arms", "local-ee:legs"};
  const std::vector<std::string> spot_like = {"null", "root-vel", "local-ee:legs", "local-ee:right-arm"};
  CHECK(both.drop_missing_coupling_base(spot_like, "cpu") == std::vector<std::string>{"local-ee:both-arms"});
  CHECK(both.coupling_base == std::vector<std::string>{"local-ee:legs"});
  CHECK(both.drop_missing_coupling_base(spot_like, "cpu").empty());  // nothing more to drop
  FlowTrainOptions none = cb2.train;
  none.coupling_base = {"local-ee:both-arms", "null"};
  CHECK_THROWS_WITH_AS(none.drop_missing_coupling_base(spot_like, "cpu"),
                       doctest::Contains("cpu: train.coupling_base: none of its conditions is in the pair's set (root-vel, "
                                         "local-ee:legs, local-ee:right-arm)"),
                       std::invalid_argument);
  FlowTrainOptions unbased = cb2.train;
  unbased.coupling_base.clear();
  CHECK(unbased.drop_missing_coupling_base(spot_like, "cpu").empty());
  CHECK(unbased.coupling_base.empty());
  j["train"]["coupling_base_weight"] = -1;
  CHECK_THROWS_WITH_AS(parse_flow_config(j, "test.json"), doctest::Contains("coupling_base_weight"), std::invalid_argument);
  j["train"]["coupling_base_weight"] = 1;
  j["train"]["segment_condition"] = "yes";
  CHECK_THROWS_WITH_AS(parse_flow_config(j, "test.json"), doctest::Contains("segment_condition"), std::invalid_argument);
}
