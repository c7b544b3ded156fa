// The continuous-latent variant's trainer (issue #8's ablation "no quantisation"): rectified flow /
// conditional optimal-transport flow matching (Lipman et al. 2023; Liu et al. 2023) between the
// source and target tokenizers' pre-quantisation latents, with the codebook flow's coupling,
// guidance dropout, feature loss and run-directory machinery (flow/trainer.h). Each step:
//   1-2. FlowPairDraw: condition c, k source and k target windows, coupling (exactly the discrete
//        trainer's draws, in the same order);
//   3.   for the first `batch` pairs: x0 = standardised source latent [L, C], x1 = its coupled
//        target latent, t ~ U[0, 1), dropped = (c = null or u < p_mask) (drawn in that order per
//        row), x_t = (1 - t) x0 + t x1; the reverse rows the same with roles swapped;
//   4.   L_FM = MSE(v_target, x1 - x0) + MSE(v_source, x0 - x1) (means over B L C each);
//        L_feat (Eq. 12) on x1_hat = x_t + (1 - t) v_pred, de-standardised with the output side's
//        statistics and decoded by its frozen decoder: mean over kept rows of
//        |(Phi(D(x1_hat), c) - Phi(x_in, c)) / std_c|^2 / dim_c, both directions;
//        L = L_FM + alpha L_feat;
//   5.   AdamW, cosine schedule, gradient clipping (as the discrete trainer).
// Determinism as the discrete trainer: the "data" stream is checkpointed, so resume is
// bit-identical, and the ops are bit-identical for any thread count. Not supported: data
// parallel (--accumulate, mpirun): train_continuous_flow refuses it.
#pragma once
#include <cstdint>
#include <memory>
#include <vector>

#include "flow/config.h"
#include "flow/continuous_model.h"
#include "flow/trainer.h"

namespace mf::flow {

class ContinuousFlowTrainer {
 public:
  // Completes cfg.arch from the data (seq_len and code_dim from the latents, condition set) and
  // sets the model's condition and latent statistics. Throws std::invalid_argument when the data
  // has no latents or the two sides' code_dim differ.
  ContinuousFlowTrainer(const FlowConfig& cfg, const FlowTrainData& data);
  // One update at 0-based `step`.
  FlowStepStats step(int64_t step);
  FlowArch arch() const { return model->arch; }
  // x = (z - mean_side) / std_side of both sides' training latents with the model's current
  // latent statistics (the constructor's, or a resumed checkpoint's: train_continuous_flow).
  void standardize_latents();

  FlowConfig cfg;
  const FlowTrainData& data;
  std::shared_ptr<ContinuousFlowModel> model;
  std::unique_ptr<AdamW> optimizer;
  CosineWithWarmup schedule;
  Rng data_rng;

 private:
  std::vector<NamedTensor> params_;
  FlowPairDraw draw_;
  FlowRowDraws row_draws_;  // step 3's draws (flow/train_rows.h)
  Tensor xs_, xt_;  // [N_s, L, C], [N_t, L, C] standardised latents of the two sides
};

// The feature loss's endpoint estimate of direction `dir` (0 forward, 1 reverse):
// z1_hat = destandardize_out(x_t + (1 - t) v), x_t and v [B, L, C], one_minus_t [B, 1, 1], in the
// output side's raw latent units (target forward, source reverse) -> [B, C, L]; differentiable.
// With v = x1 - x0 it returns the raw latent of the output side.
Tensor continuous_x1_hat(const ContinuousFlowModel& model, const Tensor& x_t, const Tensor& v,
                         const Tensor& one_minus_t, int64_t dir);

// Throws std::invalid_argument when a continuous-latent config is asked to run data parallel
// (ranks > 1 or accumulate > 1); a no-op for discrete configs. Commands call it before loading data.
void check_continuous_single_process(const FlowConfig& cfg, int64_t ranks, int64_t accumulate);

// train_flow for cfg.train.latent = "continuous" (train_flow dispatches here). Throws
// std::invalid_argument for data parallel options (comm of more than one rank, accumulate > 1).
FlowTrainResult train_continuous_flow(const FlowConfig& cfg, const FlowTrainData& data, const FlowRunOptions& options);

}  // namespace mf::flow
