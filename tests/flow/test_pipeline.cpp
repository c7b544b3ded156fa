// The retargeting pipeline around the model, with randomly initialised tokenizers (human ->
// half-human, cpu-config width): tokens and condition features of training windows, the
// feature-loss decoder (gradients reach z, never the frozen decoder's weights), window
// retargeting and long/short clip stitching.
#include <doctest/doctest.h>

#include <cmath>
#include <utility>

#include "core/autograd.h"
#include "core/ops/reduce.h"
#include "flow/data.h"
#include "flow/retarget.h"
#include "kinematics/conditions.h"
#include "kinematics/motion_features.h"
#include "kinematics/spec.h"
#include "tests/support/check.h"
#include "tests/support/random_flow_run.h"
#include "vq/config.h"

using namespace mf;
using namespace mf::flow;

namespace {

// human -> half-human, statistics mean 0 / std 0.5, conditions null, root-vel, world-z.
FlowRun random_run() {
  kin::FeatureStats st[2];
  const char* names[2] = {"human", "half-human"};
  for (int side = 0; side < 2; ++side) {
    const int64_t D = kin::make_feature_layout(*kin::load_character_by_name(names[side]).character).dim;
    st[side].mean.assign(D, 0.0);
    st[side].std.assign(D, 0.5);
  }
  return std::move(*test::random_flow_run("human", "half-human", st[0], st[1], {"null", "root-vel", "world-z"}, 6));
}

Tensor random_windows(int64_t n, int64_t D, uint64_t seed) {
  Tensor w = Tensor::empty({n, D, 32});
  Rng r(seed);
  for (int64_t i = 0; i < w.numel(); ++i) w.data()[i] = 0.2f * r.uniform(-1, 1);
  return w;
}

kin::Motion walk(const kin::Character& c, int frames) {
  kin::Motion m;
  m.fps = 30;
  for (int f = 0; f < frames; ++f) {
    kin::Pose p = c.rest_pose();
    p.root_position.x() += 1.2 * f / 30.0;
    p.root_position.y() += 0.5;
    m.frames.push_back(p);
  }
  return m;
}

}  // namespace

TEST_CASE("make_flow_side gives tokens in range and the conditions' differentiable features") {
  FlowRun run = random_run();
  const int64_t D = run.pair.source_tok.model->arch.input_dim;
  Tensor w = random_windows(5, D, 3);
  FlowSide side = make_flow_side(run.pair, false, w);
  CHECK(side.tokens.shape() == Shape{5, 8});
  CHECK(side.vocab == 64);
  for (int64_t i = 0; i < side.tokens.numel(); ++i) CHECK((side.tokens.data()[i] >= 0 && side.tokens.data()[i] < 64));
  REQUIRE(side.features.size() == 3);
  CHECK_FALSE(side.features[0].defined());
  Tensor direct = kin::condition_features(w.transpose_last2().contiguous(), run.pair.source_stats,
                                          *run.pair.source_lc.character, run.pair.conditions[1].source, 30.0);
  CHECK_ALLCLOSE(side.features[1], direct, 0.0, 0.0);
  CHECK(side.features[2].shape() == Shape{5, 1});
  CHECK_THROWS_AS(make_flow_side(run.pair, true, random_windows(2, D + 1, 1)), std::invalid_argument);
}

TEST_CASE("the feature decoder passes gradients to z and none to the frozen decoder") {
  FlowRun run = random_run();
  FeatureDecoder dec = make_feature_decoder(run.pair, true);
  Tensor z = Tensor::empty({2, 16, 8});
  Rng r(4);
  for (int64_t i = 0; i < z.numel(); ++i) z.data()[i] = r.uniform(-1, 1);
  z.set_requires_grad(true);
  Tensor phi = dec(z, 1);
  CHECK(phi.shape() == Shape{2, 6});
  backward(sum_all(phi));
  REQUIRE(z.grad().defined());
  double norm = 0;
  for (int64_t i = 0; i < z.numel(); ++i) norm += std::fabs(z.grad().data()[i]);
  CHECK(norm > 0);
  for (const Tensor& p : run.pair.target_tok.model->parameters()) CHECK_FALSE(p.grad().defined());
}

TEST_CASE("retarget_motion keeps the clip length, starts on the input's trajectory, pads short clips") {
  FlowRun run = random_run();
  RetargetOptions o;
  o.condition = "root-vel";
  o.guidance = 2.0;
  o.steps = 4;
  for (int frames : {20, 32, 75}) {
    INFO("frames " << frames);
    const kin::Motion in = walk(*run.pair.source_lc.character, frames);
    const kin::Motion out = retarget_motion(run, in, o);
    CHECK(out.frames.size() == in.frames.size());
    const kin::TrajectoryStart a = kin::trajectory_start(*run.pair.source_lc.character, in);
    const kin::TrajectoryStart b = kin::trajectory_start(*run.pair.target_lc.character, out);
    CHECK(b.x == doctest::Approx(a.x).epsilon(1e-6));
    CHECK(b.y == doctest::Approx(a.y).epsilon(1e-6));
  }
  o.reverse = true;
  const kin::Motion back = retarget_motion(run, walk(*run.pair.target_lc.character, 40), o);
  CHECK(back.frames.size() == 40);
  o.condition = "local-ee:left-arm";
  CHECK_THROWS_WITH_AS(retarget_motion(run, walk(*run.pair.source_lc.character, 40), o),
                       doctest::Contains("not in the model's set"), std::invalid_argument);
  CHECK_THROWS_AS(retarget_motion(run, kin::Motion{}, RetargetOptions{}), std::invalid_argument);
}

TEST_CASE("candidates: every window keeps the proposal closest to the condition, never worse than the sampler's") {
  FlowRun run = random_run();
  const int64_t D = kin::make_feature_layout(*run.pair.source_lc.character).dim;
  const Tensor windows = random_windows(6, D, 17);
  RetargetOptions o;
  o.condition = "root-vel";
  o.guidance = 2.0;
  o.steps = 4;
  const WindowResult plain = retarget_windows(run, windows, o);
  o.candidates = 8;
  const WindowResult best = retarget_windows(run, windows, o);
  const WindowResult again = retarget_windows(run, windows, o);
  REQUIRE(best.output.shape() == plain.output.shape());
  CHECK(std::equal(best.output_codes.data(), best.output_codes.data() + best.output_codes.numel(), again.output_codes.data()));
  // the decoded features' normalised distance to the input's (what the candidates are ranked by)
  const int64_t c = condition_index(run, "root-vel");
  const kin::PairCondition& pc = run.pair.conditions[c];
  auto phi = [&](const Tensor& w, const kin::LoadedCharacter& lc, const kin::FeatureStats& st, const kin::ConditionTerm& t) {
    return kin::condition_features(w.transpose_last2().contiguous(), st, *lc.character, t, run.pair.fps).contiguous();
  };
  const Tensor f_in = phi(windows, run.pair.source_lc, run.pair.source_stats, pc.source);
  const Tensor f_plain = phi(plain.output, run.pair.target_lc, run.pair.target_stats, pc.target);
  const Tensor f_best = phi(best.output, run.pair.target_lc, run.pair.target_stats, pc.target);
  const int64_t dim = f_in.size(1);
  const std::vector<float> sd = run.model->condition_std(c, dim);
  auto err = [&](const Tensor& f, int64_t n) {
    double e = 0;
    for (int64_t j = 0; j < dim; ++j) e += std::pow((f.data()[n * dim + j] - f_in.data()[n * dim + j]) / sd[j], 2);
    return e;
  };
  int improved = 0;
  for (int64_t n = 0; n < windows.size(0); ++n) {
    CHECK(err(f_best, n) <= err(f_plain, n) + 1e-9);
    improved += err(f_best, n) < err(f_plain, n) - 1e-9;
  }
  CHECK(improved > 0);  // 7 random proposals per window: some beat the most likely one
  // the output is the decode of the kept tokens
  const Tensor redecoded = run.pair.target_tok.model->decode(best.output_codes).contiguous();
  for (int64_t i = 0; i < redecoded.numel(); ++i) REQUIRE(redecoded.data()[i] == doctest::Approx(best.output.data()[i]).epsilon(1e-5));
  // null has no features to rank by: the plain sampler's result
  o.condition = "null";
  const WindowResult nul = retarget_windows(run, windows, o);
  o.candidates = 1;
  const WindowResult nul1 = retarget_windows(run, windows, o);
  CHECK(std::equal(nul.output_codes.data(), nul.output_codes.data() + nul.output_codes.numel(), nul1.output_codes.data()));
}

TEST_CASE("make_flow_side with coupling segments: each segment's features are Phi of that quarter of the window") {
  FlowRun run = random_run();
  const int64_t D = run.pair.source_tok.model->arch.input_dim;
  const Tensor w = random_windows(3, D, 5);
  const FlowSide plain = make_flow_side(run.pair, false, w);
  CHECK(plain.segment_features.empty());
  const FlowSide side = make_flow_side(run.pair, false, w, false, 4);
  REQUIRE(side.segment_features.size() == 3);
  CHECK_ALLCLOSE(side.features[1], plain.features[1], 0.0, 0.0);  // the whole-window features are unchanged
  const kin::ConditionTerm& term = run.pair.conditions[1].source;
  const int64_t dim = term.dim();
  REQUIRE(side.segment_features[1].shape() == Shape{3, 4 * dim});
  const Tensor wt = w.transpose_last2().contiguous();  // [3, 32, D]
  for (int64_t g = 0; g < 4; ++g) {
    Tensor seg = Tensor::empty({3, 8, D});
    for (int64_t i = 0; i < 3; ++i)
      for (int64_t t = 0; t < 8; ++t)
        for (int64_t d = 0; d < D; ++d) seg.data()[(i * 8 + t) * D + d] = wt.data()[(i * 32 + g * 8 + t) * D + d];
    const Tensor phi = kin::condition_features(seg, run.pair.source_stats, *run.pair.source_lc.character, term, 30.0);
    for (int64_t i = 0; i < 3; ++i)
      for (int64_t j = 0; j < dim; ++j)
        CHECK(side.segment_features[1].data()[i * 4 * dim + g * dim + j] == phi.data()[i * dim + j]);
  }
  CHECK_THROWS_WITH_AS(make_flow_side(run.pair, false, w, false, 5), doctest::Contains("does not divide"), std::invalid_argument);
}
