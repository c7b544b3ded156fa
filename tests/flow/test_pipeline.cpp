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
