// The codebook-flow transformer (MoReFlow §3.2, Table 3): a post-norm Transformer encoder over
// the 8 tokens of a window whose positions hold source or target codes (a mixture-path state),
// predicting the posterior over the other character's codes at every position.
//
//   h_l = E_tok[x_l] + P_l + MLP_time(sin(q)) + e_cond + E_dir[direction]      (l = 0..L-1)
//   e_cond = MLP_cond([onehot(c) ; (phi - mean_c) / std_c])  or the learned null embedding
//   logits_target = head_target(encoder(h)) [B, L, V_t]   (forward: source -> target)
//   logits_source = head_source(encoder(h)) [B, L, V_s]   (reverse: target -> source)
// Token ids are unified: [0, V_s) are source codes, [V_s, V_s + V_t) target codes. P is the
// sinusoidal position table (Vaswani et al.), sin(q) the sinusoidal embedding of 1000 q; both
// MLPs are Linear(., d) SiLU Linear(d, d). The condition statistics (mean_c, std_c) are module
// buffers, set by the trainer from the training features, so checkpoints carry them. The
// conditioning, positions and encoder stack are FlowBackbone's (flow/backbone.h), shared with the
// continuous-latent variant (flow/continuous_model.h).
// Not here: the path, losses and sampling (flow/path.h, flow/trainer.h, flow/sampler.h).
#pragma once
#include <cstdint>
#include <memory>
#include <vector>

#include "core/tensor.h"
#include "flow/backbone.h"
#include "flow/config.h"
#include "flow/transformer.h"
#include "nn/layers.h"
#include "nn/module.h"

namespace mf::flow {

enum class Direction : int32_t { Forward = 0, Reverse = 1 };

// One batch of model inputs (B rows): the state and times, and cond, null_mask, direction.
struct FlowInput : FlowConditioning {
  IndexTensor tokens;     // [B, L] unified ids
  std::vector<float> q;   // [B] times in [0, 1]
};

class FlowModel : public FlowBackbone {
 public:
  // Parameters drawn from Rng(seed) in construction order; dropout streams Rng(seed, 10 + i).
  FlowModel(const FlowArch& arch, uint64_t seed);
  // -> hidden [B, L, d_model]
  Tensor encode(const FlowInput& in);
  Tensor logits_target(const Tensor& hidden);
  Tensor logits_source(const Tensor& hidden);
  // Inference: builds W^T copies of the encoder projections and heads (transformer.h), used in
  // eval mode without grad; dropped when the model goes back to training mode. Call again after
  // the weights change (load_flow_run calls it).
  void prepare_inference();

  // (condition_input, normalize_condition, set_condition_stats, condition_std, arch, the
  // conditioning modules, layers and buffers: FlowBackbone)
  std::shared_ptr<Embedding> token_embedding;  // [V_s + V_t, d]
  std::shared_ptr<Linear> head_target, head_source;

 protected:
  void on_mode_change() override;

 private:
  Tensor head_target_t_, head_source_t_;  // W^T inference copies, undefined when not prepared
};

}  // namespace mf::flow
