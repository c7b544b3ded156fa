// The retargeting pipeline around the model, with randomly initialised tokenizers (human ->
// half-human, cpu-config width): tokens and condition features of training windows, the
// feature-loss decoder (gradients reach z, never the frozen decoder's weights), window
// retargeting and long/short clip stitching.
#include <doctest/doctest.h>

#include <cmath>

#include "core/autograd.h"
#include "core/ops/reduce.h"
#include "flow/data.h"
#include "flow/retarget.h"
#include "kinematics/conditions.h"
#include "kinematics/motion_features.h"
#include "kinematics/spec.h"
#include "tests/support/check.h"
#include "vq/config.h"

using namespace mf;
using namespace mf::flow;

namespace {

vq::LoadedTokenizer random_tokenizer(const kin::LoadedCharacter& lc, uint64_t seed) {
  vq::VqArch arch;
  arch.input_dim = kin::make_feature_layout(*lc.character).dim;
  arch.nb_code = 64;
  arch.code_dim = 16;
  arch.width = 16;
  arch.depth = 1;
  vq::LoadedTokenizer t;
  t.model = std::make_shared<vq::VqVae>(arch, seed);
  Tensor cb = Tensor::empty({arch.nb_code, arch.code_dim});
  Rng r(seed + 1);
  for (int64_t i = 0; i < cb.numel(); ++i) cb.data()[i] = r.uniform(-1, 1);
  t.model->quantizer->set_codebook(cb);
  t.model->eval();
  t.model->freeze();
  t.path = "random-" + lc.character->name();
  return t;
}

FlowRun random_run() {
  FlowRun run;
  run.pair.source_lc = kin::load_character_by_name("human");
  run.pair.target_lc = kin::load_character_by_name("half-human");
  run.pair.source_tok = random_tokenizer(run.pair.source_lc, 1);
  run.pair.target_tok = random_tokenizer(run.pair.target_lc, 2);
  for (int side = 0; side < 2; ++side) {
    const auto& lc = side ? run.pair.target_lc : run.pair.source_lc;
    kin::FeatureStats& st = side ? run.pair.target_stats : run.pair.source_stats;
    const int64_t D = kin::make_feature_layout(*lc.character).dim;
    st.mean.assign(D, 0.0);
    st.std.assign(D, 0.5);
  }
  run.pair.conditions = kin::build_condition_set(run.pair.source_lc, run.pair.target_lc, {"null", "root-vel", "world-z"});
  FlowArch a;
  a.d_model = 32;
  a.layers = 1;
  a.heads = 4;
  a.d_ff = 64;
  a.source_vocab = 64;
  a.target_vocab = 64;
  a.num_conditions = 3;
  a.cond_max_dim = 6;
  run.model = std::make_shared<FlowModel>(a, 9);
  run.model->eval();
  run.model->prepare_inference();
  run.path = "random";
  return run;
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
