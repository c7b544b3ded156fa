// The conditioning and encoder stack the two flow models share (the discrete codebook flow,
// flow/model.h, and the continuous-latent variant, flow/continuous_model.h): the time MLP, the
// condition MLP with its learned null embedding, the direction embedding, the sinusoidal
// position table, the post-norm encoder layers and the condition statistics.
//
//   h_l = in_l + P_l + MLP_time(sin(q)) + e_cond + E_dir[direction]      (l = 0..L-1)
//   e_cond = (1 - m) MLP_cond([onehot(c) ; (phi - mean_c) / std_c]) + m null    (m: null mask)
// then h = encoder(h). `in` is the model's own per-position input (token embedding or a linear
// map of the latent). Both MLPs are Linear(., d) SiLU Linear(d, d).
// Not a module of its own: a derived model registers these pieces on itself, in its own order
// (build_conditioning, build_layers, build_buffers), so parameter names stay flat
// ("time_mlp.0.weight") and FlowModel's checkpoints are unchanged.
#pragma once
#include <cstdint>
#include <memory>
#include <string>
#include <vector>

#include "core/tensor.h"
#include "flow/config.h"
#include "flow/transformer.h"
#include "nn/layers.h"
#include "nn/module.h"

namespace mf::flow {

// The conditioning inputs of one batch (B rows) that both flow models take (FlowInput,
// ContinuousFlowInput add their state and times).
struct FlowConditioning {
  Tensor cond;            // [B, num_conditions + cond_max_dim] from condition_input
  Tensor null_mask;       // [B, 1]: 1 where the condition is null (dropped or c = null), else 0
  IndexTensor direction;  // [B] 0 forward, 1 reverse
};

class FlowBackbone : public Module {
 public:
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
  std::shared_ptr<Sequential> time_mlp;        // Linear(d, d), SiLU, Linear(d, d)
  std::shared_ptr<Sequential> cond_mlp;        // Linear(C + maxdim, d), SiLU, Linear(d, d)
  Tensor null_condition;                       // [d]
  std::shared_ptr<Embedding> direction_embedding;  // [2, d]
  std::vector<std::shared_ptr<TransformerEncoderLayer>> layers;
  Tensor positions;   // [L, d] buffer (sinusoidal)
  Tensor cond_mean;   // [C, max(1, maxdim)] buffer
  Tensor cond_std;    // [C, max(1, maxdim)] buffer

 protected:
  FlowBackbone(std::string type_name, const FlowArch& arch);
  // Registers time_mlp, cond_mlp, null_condition, direction_embedding (drawn from rng in that order).
  void build_conditioning(Rng& rng);
  // Registers "layers": arch.layers encoder layers from rng, dropout streams Rng(seed, 10 + i).
  void build_layers(Rng& rng, uint64_t seed);
  // Registers the buffers positions, cond_mean, cond_std.
  void build_buffers();
  // in [B, L, d] per-position inputs -> hidden [B, L, d] (the equation above).
  Tensor encode_inputs(const Tensor& in, const std::vector<float>& q, const FlowConditioning& c);
  // Turns the encoder layers' W^T inference copies on or off (transformer.h).
  void set_layers_inference_cache(bool on);
};

// Sinusoidal embedding of scalar times: out[b, 2j] = sin(s t_b w_j), out[b, 2j+1] = cos(s t_b w_j),
// w_j = 10000^(-2j/d). t [B] -> [B, d] (d even).
Tensor sinusoidal_embedding(const std::vector<float>& t, int64_t d, double scale);

}  // namespace mf::flow
