// The continuous-latent variant of the codebook flow (issue #8's ablation "no quantisation"): a
// flow-matching transformer over the tokenizers' pre-quantisation latents z [C_code, L] instead
// of their codes. Same conditioning and encoder stack as FlowModel (flow/backbone.h); the token
// embedding becomes a linear map of the (standardised) latent and the heads predict velocities:
//
//   h_l = W_in x_l + P_l + MLP_time(sin(t)) + e_cond + E_dir[direction]     (l = 0..L-1)
//   v_target = velocity_target(encoder(h)) [B, L, C]   (forward: source -> target)
//   v_source = velocity_source(encoder(h)) [B, L, C]   (reverse: target -> source)
//
// x is position-major [B, L, C] and standardised per channel with the training latents' mean and
// std of the side it belongs to: x = (z - mean_side) / std_side. Those statistics are module
// buffers (set by the trainer), so checkpoints carry them.
// Not here: the path and loss (flow/continuous_trainer.h) or the ODE sampler
// (flow/continuous_sampler.h).
#pragma once
#include <cstdint>
#include <memory>
#include <vector>

#include "core/tensor.h"
#include "flow/backbone.h"
#include "flow/config.h"
#include "nn/layers.h"

namespace mf::flow {

// One batch of model inputs (B rows): the state and times, and cond, null_mask, direction.
struct ContinuousFlowInput : FlowConditioning {
  Tensor x;               // [B, L, C] standardised state x_t
  std::vector<float> t;   // [B] times in [0, 1]
};

class ContinuousFlowModel : public FlowBackbone {
 public:
  // arch.code_dim = C_code (> 0). Parameters drawn from Rng(seed) in construction order
  // (input_projection, conditioning, layers, heads); dropout streams Rng(seed, 10 + i).
  ContinuousFlowModel(const FlowArch& arch, uint64_t seed);
  // -> hidden [B, L, d_model]
  Tensor encode(const ContinuousFlowInput& in);
  // hidden [B, L, d] -> velocity [B, L, C] (standardised units of the output side)
  Tensor velocity_target(const Tensor& hidden);
  Tensor velocity_source(const Tensor& hidden);
  // Eval mode without grad: W^T copies of the encoder projections (transformer.h).
  void prepare_inference();

  // Sets the per-channel latent statistics of one side (std floored at 1e-3). C values each.
  void set_latent_stats(bool target_side, const std::vector<double>& mean, const std::vector<double>& std);
  // z [N, C, L] raw latents of a side -> x [N, L, C] standardised (no grad; a new tensor).
  Tensor standardize(const Tensor& z, bool target_side) const;
  // x [N, L, C] standardised -> z [N, C, L] raw latents of a side; differentiable in x.
  Tensor destandardize(const Tensor& x, bool target_side) const;
  int64_t code_dim() const { return arch.code_dim; }

  std::shared_ptr<Linear> input_projection;                // Linear(C, d)
  std::shared_ptr<Linear> head_velocity_target, head_velocity_source;  // Linear(d, C)
  Tensor latent_mean_source, latent_std_source;            // [C] buffers
  Tensor latent_mean_target, latent_std_target;            // [C] buffers

 protected:
  void on_mode_change() override;
};

}  // namespace mf::flow
