// Pair quality on forward speed (flow/trainer.h, FlowPairDraw's pair_vx_* statistics): the
// batch means are the drawn rows' own vx, nearest-neighbour coupling on a root-vel condition
// pairs speeds that correlate, random pairing does not, and other conditions report NaN; the
// paired oracle trains on window i of both sides for every condition.
#include <doctest/doctest.h>

#include <cmath>

#include "core/rng.h"
#include "flow/trainer.h"

using namespace mf;
using namespace mf::flow;

namespace {

constexpr int64_t kPool = 256, kLen = 8, kDim = 6;

// Windows with vx spread over 0..2.5 m/s; the other five columns follow vx (times 0.1, plus
// noise), so every standardised column carries the speed. (With five pure-noise columns the
// coupling's standardisation weights them like vx and NN pairs only reach a correlation of about
// 0.8: each feature counts equally, whatever it says about speed.)
FlowTrainData speed_data() {
  FlowTrainData d;
  d.condition_names = {"null", "root-vel", "other"};
  d.condition_dims = {0, kDim, kDim};
  Rng rng(11);
  for (FlowSide* side : {&d.source, &d.target}) {
    side->vocab = 16;
    side->tokens = IndexTensor::empty({kPool, kLen});
    for (int64_t i = 0; i < side->tokens.numel(); ++i) side->tokens.data()[i] = static_cast<int32_t>(rng.below(16));
    side->features.resize(3);
    for (int c : {1, 2}) {
      side->features[c] = Tensor::empty({kPool, kDim});
      for (int64_t i = 0; i < kPool; ++i)
        for (int64_t j = 0; j < kDim; ++j)
          side->features[c].data()[i * kDim + j] = static_cast<float>(j == 0 ? rng.uniform(0, 2.5) : 0.0);
      for (int64_t i = 0; i < kPool; ++i)
        for (int64_t j = 1; j < kDim; ++j)
          side->features[c].data()[i * kDim + j] =
              static_cast<float>(0.1 * side->features[c].data()[i * kDim] + rng.uniform(-0.02, 0.02));
    }
  }
  return d;
}

FlowConfig speed_config(const char* coupling) {
  FlowConfig c;
  c.name = "pair-draw";
  c.arch.d_model = 16, c.arch.layers = 1, c.arch.heads = 2, c.arch.d_ff = 32;
  c.train.batch = 64, c.train.coupling_k = 128, c.train.coupling = coupling;
  return c;
}

// Draws until the stream picks condition `want`; returns that step's stats.
FlowStepStats draw_condition(const FlowConfig& cfg, const FlowTrainData& d, int64_t want, FlowPairDraw& draw) {
  FlowTrainer tr(cfg, d);
  Rng rng(5);
  FlowStepStats st;
  for (int tries = 0; tries < 200; ++tries) {
    st = FlowStepStats{};
    if (draw.draw(rng, d, *tr.model, st) == want) return st;
  }
  FAIL("condition never drawn");
  return st;
}

}  // namespace

TEST_CASE("flow pair draw: forward-speed pair statistics follow the coupling") {
  const FlowTrainData d = speed_data();
  const FlowConfig nn = speed_config("nn");
  FlowPairDraw draw(nn.train, d);
  const FlowStepStats st = draw_condition(nn, d, 1, draw);
  double ms = 0, mt = 0;
  for (int64_t i = 0; i < nn.train.batch; ++i) {
    ms += d.source.features[1].data()[int64_t(draw.rows_s[i]) * kDim];
    mt += d.target.features[1].data()[int64_t(draw.rows_t[draw.pi[i]]) * kDim];
  }
  CHECK(st.pair_vx_source == doctest::Approx(ms / nn.train.batch).epsilon(1e-12));
  CHECK(st.pair_vx_target == doctest::Approx(mt / nn.train.batch).epsilon(1e-12));
  CHECK(st.pair_vx_corr > 0.95);  // the features say speed: nearest neighbours keep it

  const FlowConfig rnd = speed_config("random");
  FlowPairDraw random_draw(rnd.train, d);
  const FlowStepStats sr = draw_condition(rnd, d, 1, random_draw);
  CHECK(std::fabs(sr.pair_vx_corr) < 0.4);  // 64 independent pairs

  FlowPairDraw other_draw(nn.train, d);
  CHECK(std::isnan(draw_condition(nn, d, 2, other_draw).pair_vx_corr));  // not a root-vel condition
  FlowPairDraw null_draw(nn.train, d);
  CHECK(std::isnan(draw_condition(nn, d, 0, null_draw).pair_vx_source));
}

TEST_CASE("flow pair draw: the paired oracle pairs window i with window i for every condition") {
  const FlowTrainData d = speed_data();
  const FlowConfig paired = speed_config("paired");
  for (int64_t c : {0, 1, 2}) {
    FlowPairDraw draw(paired.train, d);
    const FlowStepStats st = draw_condition(paired, d, c, draw);
    for (int64_t i = 0; i < paired.train.coupling_k; ++i) {
      CHECK(draw.rows_t[i] == draw.rows_s[i]);
      CHECK(draw.pi[i] == i);
    }
    if (c == 1) CHECK(st.pair_vx_corr < 0.5);  // the two sides' features are unrelated here: the pairs are not coupled
  }
  // a target side with another window count cannot be paired
  FlowTrainData uneven = speed_data();
  uneven.target.tokens = uneven.target.tokens.narrow0(0, kPool - 1).contiguous();
  for (int c : {1, 2}) uneven.target.features[c] = uneven.target.features[c].narrow0(0, kPool - 1).contiguous();
  CHECK_THROWS_WITH_AS(FlowPairDraw(paired.train, uneven), doctest::Contains("same clips"), std::invalid_argument);
}

TEST_CASE("flow pair draw: coupling segments couple on the segment features and need them") {
  FlowTrainData d = speed_data();
  FlowConfig seg = speed_config("nn");
  seg.train.coupling_segments = 2;
  CHECK_THROWS_WITH_AS(FlowPairDraw(seg.train, d), doctest::Contains("segment features"), std::invalid_argument);
  // segment features: segment 0 = the window's features, segment 1 = a copy with vx reversed in
  // order on the target side, so the coupling must differ from the unsegmented one
  for (FlowSide* side : {&d.source, &d.target}) {
    side->segment_features.resize(3);
    for (int c : {1, 2}) {
      side->segment_features[c] = Tensor::empty({kPool, 2 * kDim});
      for (int64_t i = 0; i < kPool; ++i)
        for (int64_t j = 0; j < kDim; ++j) {
          const float v = side->features[c].data()[i * kDim + j];
          side->segment_features[c].data()[i * 2 * kDim + j] = v;
          side->segment_features[c].data()[i * 2 * kDim + kDim + j] = side == &d.source ? v : 2.5f - v;
        }
    }
  }
  FlowPairDraw segmented(seg.train, d);
  const FlowStepStats st = draw_condition(seg, d, 1, segmented);
  const FlowConfig nn = speed_config("nn");
  FlowPairDraw whole(nn.train, d);
  draw_condition(nn, d, 1, whole);
  REQUIRE(segmented.rows_s == whole.rows_s);  // the same draws
  CHECK(segmented.pi != whole.pi);            // a different coupling
  CHECK(std::isfinite(st.coupling_cost));
  CHECK(std::isfinite(st.pair_vx_corr));      // still measured on the whole-window features
}

TEST_CASE("flow pair draw: condition weights set how often each condition is drawn") {
  const FlowTrainData d = speed_data();
  FlowConfig cfg = speed_config("nn");  // NN coupling draws nothing after the rows
  FlowTrainer tr(cfg, d);
  // no weights: the uniform draw below(C), as before
  {
    FlowPairDraw draw(cfg.train, d);
    CHECK(draw.condition_probabilities() == std::vector<double>{1.0 / 3, 1.0 / 3, 1.0 / 3});
    Rng a(9), b(9);
    for (int i = 0; i < 50; ++i) {
      FlowStepStats st;
      const int64_t c = draw.draw(a, d, *tr.model, st);
      CHECK(c == int64_t(b.below(3)));
      for (int64_t k = 0; k < 2 * cfg.train.coupling_k; ++k) b.below(kPool);  // the rows drawn after c
    }
  }
  cfg.train.condition_weights = {{"null", 0.0}, {"root-vel", 3.0}};  // "other" keeps weight 1
  FlowPairDraw draw(cfg.train, d);
  const std::vector<double> p = draw.condition_probabilities();
  CHECK(p[0] == 0.0);
  CHECK(p[1] == doctest::Approx(0.75));
  CHECK(p[2] == doctest::Approx(0.25));
  Rng rng(3);
  int counts[3] = {0, 0, 0};
  const int n = 2000;
  for (int i = 0; i < n; ++i) {
    FlowStepStats st;
    ++counts[draw.draw(rng, d, *tr.model, st)];
  }
  CHECK(counts[0] == 0);
  CHECK(std::fabs(counts[1] / double(n) - 0.75) < 0.04);  // binomial sd 0.0097
  cfg.train.condition_weights = {{"root-vell", 1.0}};
  CHECK_THROWS_WITH_AS(FlowPairDraw(cfg.train, d), doctest::Contains("'root-vell' is not in the run's condition set"),
                       std::invalid_argument);
  cfg.train.condition_weights = {{"null", 0.0}, {"root-vel", 0.0}, {"other", 0.0}};
  CHECK_THROWS_WITH_AS(FlowPairDraw(cfg.train, d), doctest::Contains("weight 0"), std::invalid_argument);
  cfg.train.condition_weights = {{"null", -1.0}};
  CHECK_THROWS_WITH_AS(cfg.train.validate("cfg"), doctest::Contains("condition_weights"), std::invalid_argument);
  // written to the run's config only when set
  cfg.train.condition_weights.clear();
  CHECK_FALSE(cfg.train.to_json().contains("condition_weights"));
  cfg.train.condition_weights = {{"root-vel", 2.0}};
  const nlohmann::json j = cfg.train.to_json();
  CHECK(j.at("condition_weights").at("root-vel") == 2.0);
  nlohmann::json doc = {{"name", "w"}, {"train", j}};
  CHECK(parse_flow_config(doc, "w.json").train.condition_weights == cfg.train.condition_weights);
}

TEST_CASE("flow pair draw: a coupling base adds its conditions' features to every coupling, null included") {
  FlowTrainData d = speed_data();
  Rng rng(23);  // condition 2 ("other") becomes a descriptor unrelated to the speed
  for (FlowSide* side : {&d.source, &d.target})
    for (int64_t i = 0; i < side->features[2].numel(); ++i) side->features[2].data()[i] = static_cast<float>(rng.uniform(-1, 1));
  // mean squared distance of the first `batch` pairs on a condition's raw features
  auto pair_distance = [&](const FlowPairDraw& draw, int c, int64_t B) {
    double s = 0;
    for (int64_t i = 0; i < B; ++i)
      for (int64_t j = 0; j < kDim; ++j) {
        const double a = d.source.features[c].data()[int64_t(draw.rows_s[i]) * kDim + j];
        const double b = d.target.features[c].data()[int64_t(draw.rows_t[draw.pi[i]]) * kDim + j];
        s += (a - b) * (a - b);
      }
    return s / double(B);
  };
  const FlowConfig nn = speed_config("nn");
  FlowConfig based = nn;
  based.train.coupling_base = {"other"};
  based.train.coupling_base_weight = 100.0;  // the base dominates the cost
  const int64_t B = nn.train.batch;
  FlowPairDraw plain_draw(nn.train, d), base_draw(based.train, d);
  const FlowStepStats sp = draw_condition(nn, d, 1, plain_draw);
  const FlowStepStats sb = draw_condition(based, d, 1, base_draw);
  REQUIRE(base_draw.rows_s == plain_draw.rows_s);  // the same draws, another coupling
  CHECK(pair_distance(base_draw, 2, B) < 0.5 * pair_distance(plain_draw, 2, B));  // pairs agree on the base
  CHECK(sb.pair_vx_corr < sp.pair_vx_corr);                                        // and less on speed
  CHECK(sb.coupling_cost > sp.coupling_cost);                                      // the cost counts the base columns
  // null: paired on the base instead of at random
  FlowPairDraw null_plain(nn.train, d), null_base(based.train, d);
  draw_condition(nn, d, 0, null_plain);
  draw_condition(based, d, 0, null_base);
  for (int64_t i = 0; i < nn.train.coupling_k; ++i) CHECK(null_plain.pi[i] == i);
  CHECK(pair_distance(null_base, 2, B) < 0.5 * pair_distance(null_plain, 2, B));
  // weight 0: the plain coupling
  FlowConfig zero = based;
  zero.train.coupling_base_weight = 0.0;
  FlowPairDraw zero_draw(zero.train, d);
  draw_condition(zero, d, 1, zero_draw);
  CHECK(zero_draw.pi == plain_draw.pi);
  // names must be conditions of the run (not null)
  FlowConfig bad = nn;
  bad.train.coupling_base = {"local-ee:legs"};
  CHECK_THROWS_WITH_AS(FlowPairDraw(bad.train, d), doctest::Contains("'local-ee:legs' is not a condition of the run's set"),
                       std::invalid_argument);
  bad.train.coupling_base = {"null"};
  CHECK_THROWS_WITH_AS(FlowPairDraw(bad.train, d), doctest::Contains("coupling_base"), std::invalid_argument);
}
