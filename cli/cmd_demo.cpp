// `moreflow demo`: the main job on the embedded defaults.
//
// Until the retargeting pipeline (datasets -> tokenizers -> codebook flow) is complete, the demo
// runs the pieces that exist end to end: an autograd + AdamW fit of a small GELU MLP to a noisy
// sine (the engine core), and a coupling of two random feature batches by optimal transport and
// by nearest neighbour (the coupling module). It prints what it did and how long it took.
#include <chrono>
#include <cmath>
#include <cstdio>

#include "cli/command_registry.h"
#include "core/autograd.h"
#include "core/kernels/isa.h"
#include "core/ops/elementwise.h"
#include "core/ops/loss.h"
#include "core/parallel.h"
#include "core/rng.h"
#include "coupling/couple.h"
#include "nn/layers.h"
#include "nn/optim.h"

namespace {

double seconds_since(std::chrono::steady_clock::time_point t0) {
  return std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
}

// y = sin(3x) + noise, x in [-1, 1]: a 1 -> 64 -> 64 -> 1 GELU MLP trained with AdamW.
double autograd_demo(int steps, uint64_t seed) {
  using namespace mf;
  Rng rng(seed);
  const int64_t n = 256;
  Tensor x = Tensor::empty({n, 1}), y = Tensor::empty({n, 1});
  for (int64_t i = 0; i < n; ++i) {
    const float xi = -1.0f + 2.0f * static_cast<float>(i) / (n - 1);
    x.data()[i] = xi;
    y.data()[i] = std::sin(3.0f * xi) + 0.05f * static_cast<float>(rng.normal());
  }
  Sequential mlp;
  mlp.emplace_back<Linear>(rng, 1, 64);
  mlp.emplace_back<GELU>();
  mlp.emplace_back<Linear>(rng, 64, 64);
  mlp.emplace_back<GELU>();
  mlp.emplace_back<Linear>(rng, 64, 1);
  AdamWOptions opt;
  opt.lr = 1e-2;
  opt.weight_decay = 0.0;
  AdamW adam(mlp.named_parameters(), opt);
  double loss_value = 0;
  for (int step = 0; step <= steps; ++step) {
    adam.zero_grad();
    Tensor loss = mse_loss(mlp.forward(x), y);
    loss_value = loss.item();
    if (step % (steps / 5) == 0) std::printf("  step %4d  mse %.5f\n", step, loss_value);
    if (step == steps) break;
    backward(loss);
    adam.step();
  }
  return loss_value;
}

void run_demo(int steps, uint64_t seed) {
  using namespace mf;
  std::printf("moreflow demo (kernels %s, %d threads)\n", isa_name(active_isa()), num_threads());
  auto t0 = std::chrono::steady_clock::now();
  std::printf("[1/2] autograd: fitting a GELU MLP to sin(3x) with AdamW\n");
  const double final_mse = autograd_demo(steps, seed);
  std::printf("  final mse %.5f (noise floor 0.0025) in %.2f s\n", final_mse, seconds_since(t0));

  auto t1 = std::chrono::steady_clock::now();
  std::printf("[2/2] coupling: 256 source vs 256 target 6-D features\n");
  Rng rng(seed + 1);
  const int k = 256, d = 6;
  std::vector<float> src(k * d), tgt(k * d);
  for (auto& v : src) v = static_cast<float>(rng.normal());
  for (auto& v : tgt) v = static_cast<float>(rng.normal());
  auto ot = couple(src.data(), k, tgt.data(), k, d, CouplingMethod::OptimalTransport, CostMetric::SquaredEuclidean);
  auto nn = couple(src.data(), k, tgt.data(), k, d, CouplingMethod::NearestNeighbour, CostMetric::SquaredEuclidean);
  auto mean_cost = [&](const std::vector<int32_t>& pi) {
    double s = 0;
    for (int i = 0; i < k; ++i)
      for (int j = 0; j < d; ++j) {
        const double diff = src[i * d + j] - tgt[pi[i] * d + j];
        s += diff * diff;
      }
    return s / k;
  };
  int nn_distinct = 0;
  std::vector<char> used(k, 0);
  for (int i = 0; i < k; ++i) nn_distinct += !used[nn[i]]++;
  std::printf("  OT (Hungarian) mean pair cost %.3f, one-to-one\n", mean_cost(ot));
  std::printf("  NN mean pair cost %.3f, %d distinct targets (many-to-one allowed)\n", mean_cost(nn), nn_distinct);
  std::printf("  in %.3f s\n", seconds_since(t1));
  std::printf("done in %.2f s\n", seconds_since(t0));
}

void add_demo(CLI::App& app) {
  auto* cmd = app.add_subcommand("demo", "Run the main job on the embedded defaults");
  static int steps = 300;
  static uint64_t seed = 7;
  cmd->add_option("--steps", steps, "Training steps of the autograd demo")->check(CLI::Range(5, 100000));
  cmd->add_option("--seed", seed, "Random seed");
  cmd->callback([] { run_demo(steps, seed); });
}

}  // namespace

MF_REGISTER_COMMAND(add_demo);
