// Codebook-flow benchmarks.
//   flow-train [--config cpu|paper] [--batch B] [--phases]: one training step of the flow transformer (draw a
//     condition, couple k windows per side, both directions' mixture-path batch, forward, L_FM
//     cross-entropy, backward, clipping, AdamW) on synthetic tokens and a 6-D condition feature,
//     per thread count, and the process's peak resident memory. The decoder feature loss is not
//     part of it (it needs trained tokenizers; bench/flow_torch_peer.py times the same
//     transformer step in PyTorch). --phases: then the step's phases and autograd ops
//     (core/profile.h; bench/phases.h prints the table, docs/training.md has it).
//   retarget [--config cpu|paper] [--frames T]: latency of retargeting one 32-frame window, batch
//     1, 1 thread (encode, 16 guided Euler steps with gamma = 2, i.e. 2 rows per step, decode) with
//     randomly initialised cpu-config tokenizers (human -> half-human); then frames per second of
//     a long synthetic clip (T frames, windows every 16 frames, stitched, decoded to a motion);
//     both with the graph sampler and with the graph-free one `moreflow retarget` uses
//     (flow/fast_sampler.h), whose codes are checked equal first.
// Results are validated (finite, decreasing loss; valid codes) before timing.
#include <time.h>

#include <algorithm>
#include <vector>

#include <cmath>
#include <cstdio>
#include <stdexcept>
#include <string>

#include "bench/phases.h"
#include "bench/precision_option.h"
#include "bench/suite_registry.h"
#include "bench/timing.h"
#include "core/parallel.h"
#include "core/precision.h"
#include "flow/config.h"
#include "flow/retarget.h"
#include "flow/trainer.h"
#include "infer/fast_sampler.h"
#include "kinematics/character/conditions.h"
#include "kinematics/character/motion_features.h"
#include "kinematics/character/spec.h"
#include "vq/config.h"
#include "vq/load_tokenizer.h"

namespace {

using namespace mf;
using namespace mf::flow;

// Random tokens and features; segments S > 1 (the config's coupling_segments) adds random
// segment features [n, S dim] for the coupling.
FlowTrainData synthetic_data(int64_t n, int64_t vocab, int64_t L, int64_t dim, uint64_t seed, int64_t segments) {
  FlowTrainData d;
  d.condition_names = {"null", "feature"};
  d.condition_dims = {0, dim};
  Rng r(seed);
  for (FlowSide* s : {&d.source, &d.target}) {
    s->vocab = vocab;
    s->tokens = IndexTensor::empty({n, L});
    for (int64_t i = 0; i < s->tokens.numel(); ++i) s->tokens.data()[i] = static_cast<int32_t>(r.below(uint64_t(vocab)));
    s->features.resize(2);
    s->features[1] = Tensor::empty({n, dim});
    for (int64_t i = 0; i < n * dim; ++i) s->features[1].data()[i] = r.uniform(-1, 1);
    if (segments > 1) {
      s->segment_features.resize(2);
      s->segment_features[1] = Tensor::empty({n, segments * dim});
      for (int64_t i = 0; i < n * segments * dim; ++i) s->segment_features[1].data()[i] = r.uniform(-1, 1);
    }
  }
  return d;
}

// Median time of the coupling step of one training step: features of both batches (k x 6)
// -> cost matrix -> assignment, as FlowTrainer::step runs it.
double coupling_ms(CouplingMethod method, int64_t k, int repeats) {
  std::vector<float> fs(static_cast<size_t>(k * 6)), ft(fs.size());
  Rng r(17);
  return bench::time_repeats(repeats, [&] {
           for (auto& v : fs) v = r.uniform(-1, 1);
           for (auto& v : ft) v = r.uniform(-1, 1);
           (void)couple(fs.data(), k, ft.data(), k, 6, method);
         }, 1).median_ms;
}

int run_flow_train(const bench::Args& a) {
  const std::string config = a.get("--config", "cpu");
  FlowConfig cfg = load_flow_config(config);
  const int64_t b = std::stoll(a.get("--batch", "0"));
  if (b > 0) cfg.train.batch = cfg.train.coupling_k = b;
  const FlowTrainData data = synthetic_data(4096, 512, 8, 6, 1, cfg.train.coupling_segments);
  const std::vector<Precision> precisions = bench::precisions_option(a, "flow-train");
  for (int threads : a.threads)
  for (Precision prec : precisions) {
    const PrecisionScope precision_scope(prec);
    set_num_threads(threads);
    FlowTrainer tr(cfg, data);
    // validate: finite losses, and the loss goes down on a fixed repeated step
    double first = 0, last = 0;
    {
      FlowTrainer v(cfg, data);
      for (int s = 0; s < 6; ++s) {
        v.data_rng = Rng(cfg.train.seed, 2);  // the same batch every time
        const FlowStepStats st = v.step(cfg.train.warmup + s);
        if (!std::isfinite(st.loss)) throw std::runtime_error("flow-train: non-finite loss");
        if (s == 0) first = st.loss;
        last = st.loss;
      }
      if (!(last < first)) throw std::runtime_error("flow-train: the loss did not decrease on a repeated batch");
    }
    int64_t step = 0;
    const bench::Timing t = bench::time_repeats(a.repeats, [&] { tr.step(step++); }, 2);
    const double nn512 = coupling_ms(CouplingMethod::NearestNeighbour, 512, a.repeats);
    const double ot256 = coupling_ms(CouplingMethod::OptimalTransport, 256, a.repeats);
    if (a.json)
      std::printf("{\"suite\":\"flow-train\",\"config\":\"%s\",\"threads\":%d,\"precision\":\"%s\",\"batch\":%lld,"
                  "\"ours_ms\":%.3f,\"min_ms\":%.3f,\"peak_rss_mb\":%.1f,\"coupling_nn512_ms\":%.3f,\"coupling_ot256_ms\":%.3f}\n",
                  config.c_str(), threads, precision_name(prec), (long long)cfg.train.batch, t.median_ms, t.min_ms,
                  bench::peak_rss_mb(), nn512, ot256);
    else
      std::printf("flow-train %-6s threads %d %s batch %lld: %.2f ms/step (min %.2f), peak RSS %.0f MB; coupling nn k=512 "
                  "%.3f ms, ot k=256 %.3f ms\n", config.c_str(), threads, precision_name(prec), (long long)cfg.train.batch,
                  t.median_ms, t.min_ms, bench::peak_rss_mb(), nn512, ot256);
    if (bench::wants_phases(a))
      bench::profile_steps(a, "flow-train " + config + " " + precision_name(prec), threads, std::max(3, a.repeats),
                           [&] { tr.step(step++); });
  }
  return 0;
}

vq::LoadedTokenizer random_tokenizer(const kin::LoadedCharacter& lc, uint64_t seed) {
  vq::VqConfig vc = vq::load_vq_config("cpu", lc.character->name());
  vc.arch.input_dim = kin::make_feature_layout(*lc.character).dim;
  return vq::random_tokenizer(vc.arch, seed, seed + 1, lc.character->name());
}

int run_retarget(const bench::Args& a) {
  FlowRun run;
  run.pair.source_lc = kin::load_character_by_name("human");
  run.pair.target_lc = kin::load_character_by_name("half-human");
  run.pair.source_tok = random_tokenizer(run.pair.source_lc, 1);
  run.pair.target_tok = random_tokenizer(run.pair.target_lc, 2);
  for (auto* lc : {&run.pair.source_lc, &run.pair.target_lc}) {
    const int64_t D = kin::make_feature_layout(*lc->character).dim;
    kin::FeatureStats& st = lc == &run.pair.source_lc ? run.pair.source_stats : run.pair.target_stats;
    st.mean.assign(D, 0.0);
    st.std.assign(D, 1.0);
  }
  run.pair.conditions = kin::build_condition_set(run.pair.source_lc, run.pair.target_lc, {"null", "root-vel"});
  run.path = "random";
  FlowConfig cfg = load_flow_config(a.get("--config", "cpu"));
  FlowArch arch = cfg.arch;
  arch.source_vocab = run.pair.source_tok.model->arch.nb_code;
  arch.target_vocab = run.pair.target_tok.model->arch.nb_code;
  arch.num_conditions = 2;
  arch.cond_max_dim = run.pair.conditions[1].source.dim();
  run.model = std::make_shared<FlowModel>(arch, 3);
  run.model->eval();
  run.model->prepare_inference();
  const int64_t D = run.pair.source_tok.model->arch.input_dim;
  Tensor window = Tensor::empty({1, D, 32});
  Rng r(5);
  for (int64_t i = 0; i < window.numel(); ++i) window.data()[i] = 0.3f * r.uniform(-1, 1);
  RetargetOptions o;
  o.condition = "root-vel";
  o.guidance = 2.0;
  set_num_threads(1);
  // long clip: rest pose walking forward at 1 m/s
  const int64_t T = std::stoll(a.get("--frames", "900"));
  kin::Motion m;
  m.fps = 30;
  const kin::Pose rest = run.pair.source_lc.character->rest_pose();
  for (int64_t f = 0; f < T; ++f) {
    kin::Pose p = rest;
    p.root_position.x() += double(f) / 30.0;
    m.frames.push_back(p);
  }
  // the graph sampler, then the graph-free one of `moreflow retarget` (flow/fast_sampler.h); the
  // same codes are checked first
  infer::attach_fast_sampler(run);
  const std::shared_ptr<FastTokenSampler> fast = run.fast;
  run.fast = nullptr;
  const WindowResult ref = retarget_windows(run, window, o);
  for (int64_t i = 0; i < ref.output_codes.numel(); ++i)
    if (ref.output_codes.data()[i] < 0 || ref.output_codes.data()[i] >= arch.target_vocab)
      throw std::runtime_error("retarget: invalid output code");
  run.fast = fast;
  const WindowResult got = retarget_windows(run, window, o);
  for (int64_t i = 0; i < ref.output_codes.numel(); ++i)
    if (got.output_codes.data()[i] != ref.output_codes.data()[i])
      throw std::runtime_error("retarget: the graph-free sampler's codes differ from the graph's");
  for (const char* sampler : {"graph", "fast"}) {
    run.fast = std::string(sampler) == "fast" ? fast : nullptr;
    const bench::Timing t = bench::time_repeats(a.repeats, [&] { retarget_windows(run, window, o); }, 2);
    // CPU time of this (only) thread per window: on a shared, loaded machine the wall time counts
    // the time other processes held the core; the thread's CPU time does not.
    std::vector<double> cpu_ms;
    for (int i = 0; i < a.repeats; ++i) {
      timespec c0{}, c1{};
      clock_gettime(CLOCK_THREAD_CPUTIME_ID, &c0);
      retarget_windows(run, window, o);
      clock_gettime(CLOCK_THREAD_CPUTIME_ID, &c1);
      cpu_ms.push_back((c1.tv_sec - c0.tv_sec) * 1e3 + (c1.tv_nsec - c0.tv_nsec) * 1e-6);
    }
    std::sort(cpu_ms.begin(), cpu_ms.end());
    const double cpu_median = cpu_ms[cpu_ms.size() / 2];
    const bench::Timing tl = bench::time_repeats(std::max(1, a.repeats / 3), [&] { retarget_motion(run, m, o); }, 1);
    const double fps = double(T) / (tl.median_ms / 1000.0);
    if (a.json)
      std::printf("{\"suite\":\"retarget\",\"config\":\"%s\",\"sampler\":\"%s\",\"threads\":1,\"window_ms\":%.3f,"
                  "\"window_min_ms\":%.3f,\"window_cpu_ms\":%.3f,\"clip_frames\":%lld,\"clip_ms\":%.1f,\"frames_per_s\":%.0f}\n",
                  cfg.name.c_str(), sampler, t.median_ms, t.min_ms, cpu_median, (long long)T, tl.median_ms, fps);
    else
      std::printf("retarget %s, %s sampler, 1 thread: one 32-frame window %.2f ms (min %.2f, thread CPU %.2f); %lld-frame "
                  "clip %.1f ms = %.0f frames/s\n",
                  cfg.name.c_str(), sampler, t.median_ms, t.min_ms, cpu_median, (long long)T, tl.median_ms, fps);
  }
  return 0;
}

}  // namespace

MF_REGISTER_SUITE("flow-train", "one codebook-flow training step (--config cpu|paper)", run_flow_train);
MF_REGISTER_SUITE("retarget", "retarget latency of one window and frames/s of a long clip (--config cpu|paper)",
                  run_retarget);
