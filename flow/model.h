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
// buffers, set by the trainer from the training features, so checkpoints carry them.
// Not here: the path, losses and sampling (flow/path.h, flow/trainer.h, flow/sampler.h).
#pragma once
#include <cstdint>
#include <memory>
#include <vector>

#include "core/tensor.h"
#include "flow/config.h"
#include "flow/transformer.h"
#include "nn/layers.h"
#include "nn/module.h"

namespace mf::flow {

enum class Direction : int32_t { Forward = 0, Reverse = 1 };

// One batch of model inputs (B rows).
struct FlowInput {
  IndexTensor tokens;     // [B, L] unified ids
  std::vector<float> q;   // [B] times in [0, 1]
  Tensor cond;            // [B, num_conditions + cond_max_dim] from FlowModel::condition_input
  Tensor null_mask;       // [B, 1]: 1 where the condition is null (dropped or c = null), else 0
  IndexTensor direction;  // [B] 0 forward, 1 reverse
};

class FlowModel : public Module {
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

  // Row b of the condition input for condition `c` with raw features phi[b, dim_c] (row-major;
  // ignored for c = 0, null): [onehot(c) ; (phi - mean_c) / std_c ; zeros]. Writes `rows` rows
  // of out [rows, num_conditions + cond_max_dim] starting at row `first`.
  void condition_input(float* out, int64_t first, int64_t rows, int64_t c, const float* phi, int64_t dim) const;
  int64_t cond_input_dim() const { return arch.num_conditions + arch.cond_max_dim; }
  // (phi - mean_c) / std_c for one row of `dim` values.
  void normalize_condition(float* out, const float* phi, int64_t c, int64_t dim) const;
  // Sets the condition statistics (mean, std per condition and dim; std floored at 1e-3).
  void set_condition_stats(const std::vector<std::vector<double>>& mean, const std::vector<std::vector<double>>& std);
  // Per-condition std (for the feature loss), dim values.
  std::vector<float> condition_std(int64_t c, int64_t dim) const;

  FlowArch arch;
  std::shared_ptr<Embedding> token_embedding;  // [V_s + V_t, d]
  std::shared_ptr<Sequential> time_mlp;        // Linear(d, d), SiLU, Linear(d, d)
  std::shared_ptr<Sequential> cond_mlp;        // Linear(C + maxdim, d), SiLU, Linear(d, d)
  Tensor null_condition;                       // [d]
  std::shared_ptr<Embedding> direction_embedding;  // [2, d]
  std::vector<std::shared_ptr<TransformerEncoderLayer>> layers;
  std::shared_ptr<Linear> head_target, head_source;
  Tensor positions;   // [L, d] buffer (sinusoidal)
  Tensor cond_mean;   // [C, max(1, maxdim)] buffer
  Tensor cond_std;    // [C, max(1, maxdim)] buffer

 protected:
  void on_mode_change() override;

 private:
  Tensor head_target_t_, head_source_t_;  // W^T inference copies, undefined when not prepared
};

// Sinusoidal embedding of scalar times: out[b, 2j] = sin(s t_b w_j), out[b, 2j+1] = cos(s t_b w_j),
// w_j = 10000^(-2j/d). t [B] -> [B, d] (d even).
Tensor sinusoidal_embedding(const std::vector<float>& t, int64_t d, double scale);

}  // namespace mf::flow
