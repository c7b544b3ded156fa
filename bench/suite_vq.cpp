// Tokenizer benchmarks.
//   vq-train [--config cpu|paper] [--character human] [--batch B] [--phases] [--precision fp32,bf16]:
//     one training step (forward, backward, AdamW) of the VQ-VAE at the config's batch on random
//     windows of the character's feature width, per thread count and layer precision (default
//     fp32; bf16 only where bf16_gemm_available()); and the process's peak resident memory.
//   vq-infer [--config cpu|paper] [--character human]: encode + quantize + decode of one 32-frame
//     window, batch 1, per thread count (the target is quoted at 1 thread): the graph-free path
//     (vq/fast_infer.h, "ours_ms") and the model's autograd-op path ("graph_ms").
// bench/vq_torch_peer.py runs the same architecture in PyTorch, alternating with vq-train.
// Results are validated (finite loss that decreases over the warm-up steps) before timing.

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <stdexcept>
#include <string>

#include "bench/phases.h"
#include "bench/precision_option.h"
#include "bench/suite_registry.h"
#include "bench/timing.h"
#include "core/autograd.h"
#include "core/parallel.h"
#include "core/precision.h"
#include "kinematics/character/motion_features.h"
#include "kinematics/character/spec.h"
#include "nn/optim.h"
#include "vq/config.h"
#include "vq/fast_infer.h"
#include "vq/model.h"
#include "vq/trainer.h"

namespace {

using namespace mf;
using namespace mf::vq;

VqConfig bench_config(const bench::Args& a, int64_t* input_dim) {
  const std::string character = a.get("--character", "human");
  VqConfig cfg = load_vq_config(a.get("--config", "cpu"), character);
  int64_t d = std::stoll(a.get("--input-dim", "0"));
  if (d <= 0) {
    const kin::LoadedCharacter lc = kin::load_character_by_name(character);
    d = kin::make_feature_layout(*lc.character).dim;
  }
  cfg.arch.input_dim = d;
  *input_dim = d;
  const int64_t b = std::stoll(a.get("--batch", "0"));
  if (b > 0) cfg.train.batch = b;
  return cfg;
}

Tensor random_windows(int64_t n, int64_t d, int64_t t, uint64_t seed) {
  Tensor x = Tensor::empty({n, d, t});
  Rng r(seed);
  for (int64_t i = 0; i < x.numel(); ++i) x.data()[i] = r.uniform(-1.0f, 1.0f);
  return x;
}

int run_vq_train(const bench::Args& a) {
  int64_t D = 0;
  const VqConfig cfg = bench_config(a, &D);
  const int64_t B = cfg.train.batch, W = cfg.train.window;
  const Tensor x = random_windows(B, D, W, 1);
  const std::vector<Precision> precisions = bench::precisions_option(a, "vq-train");
  for (int threads : a.threads)
  for (Precision prec : precisions) {
    const PrecisionScope precision_scope(prec);
    set_num_threads(threads);
    VqVae model(cfg.arch, cfg.train.seed);
    model.train();
    AdamWOptions ao;
    ao.lr = cfg.train.lr;
    ao.beta1 = cfg.train.beta1;
    ao.beta2 = cfg.train.beta2;
    ao.weight_decay = cfg.train.weight_decay;
    const auto params = model.named_parameters();
    AdamW opt(params, ao);
    double loss_value = 0;
    // vq/trainer.cpp's plain step, with core/profile.h scopes (nothing unless --phases)
    auto step = [&] {
      VqForward fwd;
      {
        const prof::Scope timed("encoder forward");
        prof::forward_start();
        fwd.latent = model.encoder->forward(x);
      }
      {
        const prof::Scope timed("quantizer (nearest code, EMA)");
        fwd.q = model.quantizer->quantize(fwd.latent);
      }
      {
        const prof::Scope timed("decoder forward");
        fwd.reconstruction = model.decoder->forward(fwd.q.quantized);
      }
      VqLoss loss = [&] {
        const prof::Scope timed("loss");
        return vq_loss(fwd, x, cfg.train, 0, 0);
      }();
      {
        const prof::Scope timed("backward");
        opt.zero_grad();
        backward(loss.total);
      }
      const prof::Scope timed("optimizer (AdamW)");
      opt.step();
      loss_value = loss.total.item();
    };
    // validate: finite losses that go down over a few steps on a fixed batch
    step();
    const double first = loss_value;
    for (int i = 0; i < 3; ++i) step();
    if (!std::isfinite(loss_value) || !(loss_value < first)) {
      std::fprintf(stderr, "vq-train: validation failed: loss %g after 4 steps (first %g)\n", loss_value, first);
      return 1;
    }
    const bench::Timing t = bench::time_repeats(a.repeats, step, 1);
    if (a.json)
      std::printf("{\"suite\": \"vq-train\", \"config\": \"%s\", \"threads\": %d, \"precision\": \"%s\", \"batch\": %lld, "
                  "\"input_dim\": %lld, \"width\": %lld, \"ours_ms\": %.3f, \"ours_min_ms\": %.3f, \"peak_rss_mb\": %.1f}\n",
                  cfg.name.c_str(), threads, precision_name(prec), (long long)B, (long long)D, (long long)cfg.arch.width,
                  t.median_ms, t.min_ms, bench::peak_rss_mb());
    else
      std::printf("vq-train %-6s threads %d %s batch %lld D %lld width %lld: %.2f ms/step (min %.2f), peak RSS %.1f MB\n",
                  cfg.name.c_str(), threads, precision_name(prec), (long long)B, (long long)D, (long long)cfg.arch.width,
                  t.median_ms, t.min_ms, bench::peak_rss_mb());
    std::fflush(stdout);
    if (bench::wants_phases(a)) bench::profile_steps(a, "vq-train " + cfg.name + " " + precision_name(prec), threads, std::max(3, a.repeats), step);
  }
  return 0;
}

int run_vq_infer(const bench::Args& a) {
  int64_t D = 0;
  const VqConfig cfg = bench_config(a, &D);
  const int64_t W = cfg.train.window;
  const Tensor x = random_windows(1, D, W, 2);
  VqVae model(cfg.arch, cfg.train.seed);
  {  // initialise the codebook from encoder outputs of a batch, as training would
    model.train();
    model.forward_vq(random_windows(64, D, W, 3));
  }
  model.eval();
  FastTokenizer fast(model);
  for (int threads : a.threads) {
    set_num_threads(threads);
    Tensor y, yf;
    auto run_graph = [&] { y = model.decode(model.encode(x)); };
    auto run_fast = [&] { yf = fast.decode(fast.encode(x)); };
    run_graph();
    run_fast();
    // validate: the fast path reproduces the model's reconstruction (float rounding only)
    double worst = 0;
    if (y.shape() == x.shape() && yf.shape() == x.shape())
      for (int64_t i = 0; i < y.numel(); ++i) worst = std::max(worst, double(std::fabs(y.data()[i] - yf.data()[i])));
    if (y.shape() != x.shape() || yf.shape() != x.shape() || !(worst < 1e-3)) {
      std::fprintf(stderr, "vq-infer: validation failed: output %s / %s for input %s, max difference %g\n",
                   y.shape().str().c_str(), yf.shape().str().c_str(), x.shape().str().c_str(), worst);
      return 1;
    }
    const int reps = std::max(a.repeats, 50);
    const bench::Timing tg = bench::time_repeats(reps, run_graph, 5);
    const bench::Timing t = bench::time_repeats(reps, run_fast, 5);
    if (a.json)
      std::printf("{\"suite\": \"vq-infer\", \"config\": \"%s\", \"threads\": %d, \"input_dim\": %lld, \"width\": %lld, "
                  "\"ours_ms\": %.4f, \"ours_min_ms\": %.4f, \"graph_ms\": %.4f, \"graph_min_ms\": %.4f}\n",
                  cfg.name.c_str(), threads, (long long)D, (long long)cfg.arch.width, t.median_ms, t.min_ms, tg.median_ms,
                  tg.min_ms);
    else
      std::printf("vq-infer %-6s threads %d D %lld width %lld: %.3f ms per window (min %.3f) fast path, %.3f (min %.3f) "
                  "through the graph\n",
                  cfg.name.c_str(), threads, (long long)D, (long long)cfg.arch.width, t.median_ms, t.min_ms, tg.median_ms,
                  tg.min_ms);
    std::fflush(stdout);
  }
  return 0;
}

}  // namespace

MF_REGISTER_SUITE("vq-train", "VQ-VAE training step (fwd+bwd+AdamW): --config cpu|paper [--character human] [--batch B]",
                  run_vq_train);
MF_REGISTER_SUITE("vq-infer", "VQ-VAE encode+quantize+decode of one 32-frame window: --config cpu|paper", run_vq_infer);
