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
#include "flow/retarget_stream.h"
#include "flow/trainer.h"
#include "kinematics/character/motion_jerk.h"
#include "kinematics/character/conditions.h"
#include "kinematics/character/motion_features.h"
#include "kinematics/character/spec.h"
#include "tests/kinematics/kin_test_motions.h"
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

// root-vel at guidance 2 with `steps` Euler steps.
RetargetOptions root_vel_options(int steps) {
  RetargetOptions o;
  o.condition = "root-vel";
  o.guidance = 2.0;
  o.steps = steps;
  return o;
}

using kin::test_motions::straight_walk;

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
  RetargetOptions o = root_vel_options(4);
  for (Stitching st : {Stitching::tokens, Stitching::crossfade})
    for (int frames : {1, 20, 32, 75}) {
      INFO("frames " << frames << " stitching " << stitching_name(st));
      o.stitching = st;
      const kin::Motion in = straight_walk(*run.pair.source_lc.character, frames);
      const kin::Motion out = retarget_motion(run, in, o);
      CHECK(out.frames.size() == in.frames.size());
      const kin::TrajectoryStart a = kin::trajectory_start(*run.pair.source_lc.character, in);
      const kin::TrajectoryStart b = kin::trajectory_start(*run.pair.target_lc.character, out);
      CHECK(b.x == doctest::Approx(a.x).epsilon(1e-6));
      CHECK(b.y == doctest::Approx(a.y).epsilon(1e-6));
    }
  o.stitching = Stitching::tokens;
  o.reverse = true;
  const kin::Motion back = retarget_motion(run, straight_walk(*run.pair.target_lc.character, 40), o);
  CHECK(back.frames.size() == 40);
  o.condition = "local-ee:left-arm";
  CHECK_THROWS_WITH_AS(retarget_motion(run, straight_walk(*run.pair.source_lc.character, 40), o),
                       doctest::Contains("not in the model's set"), std::invalid_argument);
  CHECK_THROWS_AS(retarget_motion(run, kin::Motion{}, RetargetOptions{}), std::invalid_argument);
}

TEST_CASE("candidates: every window keeps the proposal closest to the condition, never worse than the sampler's") {
  FlowRun run = random_run();
  const int64_t D = kin::make_feature_layout(*run.pair.source_lc.character).dim;
  const Tensor windows = random_windows(6, D, 17);
  RetargetOptions o = root_vel_options(4);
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

TEST_CASE("segment condition: the condition input is the window's Phi then its segments', in training and retargeting") {
  FlowRun run = random_run();
  const int64_t D = run.pair.source_tok.model->arch.input_dim;
  const Tensor w = random_windows(3, D, 5);
  const FlowSide plain = make_flow_side(run.pair, false, w, false, 4);
  CHECK(plain.input_features.empty());  // whole-window condition input: no copy
  run.pair.condition_segments = 4;
  const FlowSide side = make_flow_side(run.pair, false, w, false, 4);
  const int64_t dim = run.pair.conditions[1].source.dim();
  REQUIRE(side.input_features.size() == 3);
  REQUIRE(side.input_features[1].shape() == Shape{3, 5 * dim});
  CHECK(condition_input_dim(run.pair, 1) == 5 * dim);
  CHECK(condition_input_dim(run.pair, 0) == 0);
  for (int64_t i = 0; i < 3; ++i)
    for (int64_t j = 0; j < 5 * dim; ++j) {
      const float want = j < dim ? side.features[1].data()[i * dim + j] : side.segment_features[1].data()[i * 4 * dim + j - dim];
      CHECK(side.input_features[1].data()[i * 5 * dim + j] == want);
    }
  // retargeting measures the same input on the same windows
  const Tensor at_inference = condition_input_features(run.pair, false, w.transpose_last2().contiguous(), 1);
  CHECK_ALLCLOSE(at_inference, side.input_features[1], 0.0, 0.0);
  CHECK_THROWS_WITH_AS(make_flow_side(run.pair, false, w, false, 2), doctest::Contains("coupling's are 2"),
                       std::invalid_argument);

  // a model over the wider input: retargeting (also with candidates, ranked on the first dim columns) runs
  kin::FeatureStats st[2];
  for (int s = 0; s < 2; ++s) st[s] = s ? run.pair.target_stats : run.pair.source_stats;
  FlowRun wide = std::move(*test::random_flow_run("human", "half-human", st[0], st[1], {"null", "root-vel", "world-z"}, 5 * dim));
  wide.pair.condition_segments = 4;
  RetargetOptions o = root_vel_options(4);
  const EncodedWindows e = encode_windows(wide, w, o);
  CHECK(e.phi.shape() == Shape{3, 5 * dim});
  const WindowResult one = retarget_windows(wide, w, o);
  CHECK(one.output_codes.shape() == Shape{3, 8});
  o.candidates = 4;
  const WindowResult best = retarget_windows(wide, w, o);
  CHECK(best.output_codes.shape() == Shape{3, 8});
  // the model is told the segments: other segment features (same whole-window Phi) change its posterior
  Tensor phi2 = e.phi.clone();
  for (int64_t i = 0; i < 3; ++i) phi2.data()[i * 5 * dim + dim] += 1.0f;
  const Tensor p1 = model_posterior(*wide.model, false, 1, e.phi, 1.0)(e.codes, 0.0);
  const Tensor p2 = model_posterior(*wide.model, false, 1, phi2, 1.0)(e.codes, 0.0);
  double diff = 0;
  for (int64_t i = 0; i < p1.numel(); ++i) diff += std::fabs(p1.data()[i] - p2.data()[i]);
  CHECK(diff > 1e-4);
}

TEST_CASE("segment condition: the trainer's model takes the wider input, whose first columns keep the window's statistics") {
  FlowRun run = random_run();
  run.pair.condition_segments = 4;
  const int64_t Ds = run.pair.source_tok.model->arch.input_dim, Dt = run.pair.target_tok.model->arch.input_dim;
  FlowTrainData d;
  d.source = make_flow_side(run.pair, false, random_windows(40, Ds, 1), false, 4);
  d.target = make_flow_side(run.pair, true, random_windows(40, Dt, 2), false, 4);
  for (size_t c = 0; c < run.pair.conditions.size(); ++c) {
    d.condition_names.push_back(run.pair.conditions[c].name);
    d.condition_dims.push_back(run.pair.conditions[c].source.dim());
    d.condition_input_dims.push_back(condition_input_dim(run.pair, int64_t(c)));
  }
  FlowConfig cfg;
  cfg.arch.d_model = 32;
  cfg.arch.layers = 1;
  cfg.arch.heads = 2;
  cfg.arch.d_ff = 64;
  cfg.train.iterations = 3;
  cfg.train.batch = 16;
  cfg.train.coupling_k = 32;
  cfg.train.warmup = 0;
  cfg.train.coupling_segments = 4;
  cfg.train.segment_condition = true;
  FlowTrainer t(cfg, d);
  CHECK(t.model->arch.cond_max_dim == 5 * 6);  // root-vel's 6 features, whole window and 4 segments
  FlowTrainData whole = d;
  whole.condition_input_dims.clear();
  whole.source.input_features.clear();
  whole.target.input_features.clear();
  std::vector<std::vector<double>> m5, s5, m1, s1;
  flow_condition_stats(d, m5, s5);
  flow_condition_stats(whole, m1, s1);
  REQUIRE(m5[1].size() == 30);
  for (int64_t j = 0; j < 6; ++j) {
    CHECK(m5[1][j] == m1[1][j]);
    CHECK(s5[1][j] == s1[1][j]);
  }
  for (int64_t k = 0; k < 3; ++k) CHECK(std::isfinite(t.step(k).loss));
  FlowTrainData bad = d;
  bad.source.input_features[1] = Tensor::zeros({40, 3});
  CHECK_THROWS_WITH_AS(FlowTrainer(cfg, bad), doctest::Contains("condition inputs of 'root-vel'"), std::invalid_argument);
}

namespace {

// A walk that turns and changes speed, so that windows differ.
kin::Motion varied_walk(const kin::Character& c, int frames) {
  kin::Motion m;
  m.fps = 30;
  double x = 0, y = 0, yaw = 0;
  for (int f = 0; f < frames; ++f) {
    kin::Pose p = c.rest_pose();
    const double speed = 0.6 + 0.8 * std::sin(f / 23.0) * std::sin(f / 23.0), turn = 0.6 * std::sin(f / 41.0);
    x += std::cos(yaw) * speed / 30.0;
    y += std::sin(yaw) * speed / 30.0;
    yaw += turn / 30.0;
    p.root_position.x() = x;
    p.root_position.y() = y;
    p.root_rotation = Eigen::Quaterniond(Eigen::AngleAxisd(yaw, Eigen::Vector3d::UnitZ())) * p.root_rotation;
    m.frames.push_back(p);
  }
  return m;
}

IndexTensor output_tokens_of_windows(FlowRun& run, const kin::Motion& in, const RetargetOptions& o, int64_t n_windows) {
  const Tensor f = kin::normalize_features(kin::encode_motion(*run.pair.source_lc.character, in, run.pair.source_lc.contact),
                                           run.pair.source_stats);
  const int64_t D = f.size(1), W = 32;
  TokenChain chain(run, o);
  for (int64_t n = 0; n < n_windows; ++n) {
    Tensor w = Tensor::empty({1, D, W});
    for (int64_t t = 0; t < W; ++t)
      for (int64_t d = 0; d < D; ++d) w.data()[d * W + t] = f.data()[(n * chain.stride() + t) * D + d];
    const EncodedWindows e = encode_windows(run, w, o);
    chain.push(e.codes, e.phi);
  }
  return chain.tokens(chain.begin(), chain.end());
}

}  // namespace

TEST_CASE("token stitching: each window's new tokens follow the last window's, held where they overlap") {
  FlowRun run = random_run();
  RetargetOptions o = root_vel_options(8);
  const kin::Motion in = varied_walk(*run.pair.source_lc.character, 32 + 16 * 5);
  // 6 windows at stride 16 (4 tokens): 8 + 5 * 4 tokens
  const IndexTensor chained = output_tokens_of_windows(run, in, o, 6);
  REQUIRE(chained.shape() == Shape{1, 28});
  // window n alone, given the held tokens the chain had: the same new tokens (the chain is
  // nothing but the sampler with fixed positions)
  const Tensor f = kin::normalize_features(kin::encode_motion(*run.pair.source_lc.character, in, run.pair.source_lc.contact),
                                           run.pair.source_stats);
  const int64_t D = f.size(1);
  for (int64_t n = 1; n < 6; ++n) {
    Tensor w = Tensor::empty({1, D, 32});
    for (int64_t t = 0; t < 32; ++t)
      for (int64_t d = 0; d < D; ++d) w.data()[d * 32 + t] = f.data()[(n * 16 + t) * D + d];
    const EncodedWindows e = encode_windows(run, w, o);
    IndexTensor held = IndexTensor::full({1, 8}, -1);
    for (int64_t j = 0; j < 4; ++j) held.data()[j] = chained.data()[n * 4 + j];
    RetargetOptions wo = o;
    wo.seed = o.seed + 0x632be59bd9b4e019ull * static_cast<uint64_t>(n);
    const IndexTensor alone = retarget_tokens(run, e.codes, e.phi, wo, &held, 4);  // kappa = q: q0 = 1/2, step 4 of 8
    for (int64_t j = 0; j < 8; ++j) CHECK(alone.data()[j] == chained.data()[n * 4 + j]);
  }
  // tokens-one-pass: the clip is the one decode of the chained tokens; tokens: each window's 8
  // tokens decoded alone and cross-faded
  const kin::TrajectoryStart start = kin::trajectory_start(*run.pair.source_lc.character, in);
  const Tensor dec = run.pair.target_tok.model->decode(chained).transpose_last2().contiguous();
  IndexTensor per_window = IndexTensor::empty({6, 8});
  for (int64_t n = 0; n < 6; ++n) std::copy(chained.data() + 4 * n, chained.data() + 4 * n + 8, per_window.data() + 8 * n);
  const Tensor blended = crossfade_windows(run.pair.target_tok.model->decode(per_window), {0, 16, 32, 48, 64, 80}, 112);
  for (Stitching st : {Stitching::tokens_one_pass, Stitching::tokens}) {
    INFO(stitching_name(st));
    o.stitching = st;
    const kin::Motion out = retarget_motion(run, in, o);
    const Tensor rows = st == Stitching::tokens ? blended : Tensor::from(Shape{112, dec.size(2)}, dec.data());
    const kin::Motion direct =
        kin::decode_motion(*run.pair.target_lc.character, kin::denormalize_features(rows, run.pair.target_stats), 30.0, start);
    REQUIRE(out.frames.size() == direct.frames.size());
    double worst = 0;
    for (size_t t = 0; t < out.frames.size(); ++t)
      worst = std::max(worst, (out.frames[t].root_position - direct.frames[t].root_position).norm());
    CHECK(worst < 1e-9);
  }
  o.stitching = Stitching::tokens;
  // strides that are not whole tokens, or longer than the window, are refused
  for (int64_t bad : {6, 40}) {
    o.stride = bad;
    CHECK_THROWS_WITH_AS(TokenChain(run, o), doctest::Contains("multiple of 4"), std::invalid_argument);
  }
  o.stride = 32;  // no overlap: windows side by side, still one decode
  CHECK(output_tokens_of_windows(run, in, o, 3).size(1) == 24);
}

TEST_CASE("token stitching: window boundaries are no jerkier than window interiors") {
  FlowRun run = random_run();
  RetargetOptions o = root_vel_options(8);
  const int frames = 32 + 16 * 20;
  const kin::Motion in = varied_walk(*run.pair.source_lc.character, frames);
  // per-frame largest body jerk; boundary frames: within 2 of the first frame of a window's new tokens
  auto mean_jerk = [&](Stitching st, double& boundary, double& interior) {
    o.stitching = st;
    const kin::Motion out = retarget_motion(run, in, o);
    const kin::Character& tc = *run.pair.target_lc.character;
    const std::vector<double> j = kin::largest_body_jerk(kin::body_positions(tc, out), frames, tc.num_bodies(), 30.0);
    double sb = 0, si = 0;
    int nb = 0, ni = 0;
    for (int t = 0; t < frames; ++t) {
      if (!std::isfinite(j[t])) continue;
      const int r = (t - 32) % 16;  // new tokens of window n start at frame 32 + 16 (n - 1)
      const bool near = t >= 30 && (r <= 2 || r >= 14);
      (near ? sb : si) += j[t];
      (near ? nb : ni) += 1;
    }
    boundary = sb / nb;
    interior = si / ni;
  };
  double tb, ti, ob, oi, cb, ci;
  mean_jerk(Stitching::tokens, tb, ti);
  mean_jerk(Stitching::tokens_one_pass, ob, oi);
  mean_jerk(Stitching::crossfade, cb, ci);
  MESSAGE("mean jerk m/s^3 at boundaries / interiors: tokens " << tb << " / " << ti << ", tokens-one-pass " << ob << " / "
                                                               << oi << ", crossfade " << cb << " / " << ci);
  // (the independent windows of crossfade fail this bound here: 12,598 / 9,391 = 1.34)
  CHECK(tb <= 1.25 * ti);
  CHECK(ob <= 1.25 * oi);
}

TEST_CASE("stream: frame by frame gives retarget_motion's frames, at most W + 1 frames behind") {
  FlowRun run = random_run();
  RetargetOptions o = root_vel_options(8);
  for (Stitching st : {Stitching::tokens, Stitching::tokens_one_pass})
    for (int frames : {0, 1, 20, 32, 33, 48, 150}) {
      INFO("frames " << frames << " " << stitching_name(st));
      o.stitching = st;
      const kin::Motion in = varied_walk(*run.pair.source_lc.character, frames);
      StreamRetargeter s(run, o);
      kin::Motion got;
      for (int t = 0; t < frames; ++t) {
        kin::Motion m = s.push(in.frames[t]);
        got.frames.insert(got.frames.end(), m.frames.begin(), m.frames.end());
        CHECK(s.frames_out() == int64_t(got.frames.size()));
        CHECK(t + 1 - s.frames_out() <= 33);  // latency: at most W + 1 input frames
      }
      kin::Motion rest = s.finish();
      got.frames.insert(got.frames.end(), rest.frames.begin(), rest.frames.end());
      REQUIRE(got.frames.size() == size_t(frames));
      CHECK_THROWS_AS(s.push(run.pair.source_lc.character->rest_pose()), std::logic_error);  // the stream has ended
      if (frames == 0) continue;
      const kin::Motion offline = retarget_motion(run, in, o);
      double worst = 0, joints = 0;
      for (int t = 0; t < frames; ++t) {
        worst = std::max(worst, (got.frames[t].root_position - offline.frames[t].root_position).norm());
        for (size_t j = 0; j < got.frames[t].joint_values.size(); ++j)
          joints = std::max(joints, std::fabs(got.frames[t].joint_values[j] - offline.frames[t].joint_values[j]));
      }
      // tokens: the same decodes and sums, so the same frames (up to float rounding of the root
      // trajectory's piecewise integration); one pass: the decoder sees a slice of the tokens (16
      // before the frames emitted, to the end so far), exact here (a depth-1 decoder sees few neighbours)
      CHECK(worst <= 1e-6);
      CHECK(joints <= 1e-6);
    }
  RetargetOptions cf = o;
  cf.stitching = Stitching::crossfade;
  CHECK_THROWS_AS(StreamRetargeter(run, cf), std::invalid_argument);
}
