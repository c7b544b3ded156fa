// The data the flow trainers eat: per side the window tokens, condition features and (continuous
// variant) latents, the condition set, the codebooks and the frozen decoders of the feature loss.
// Plain tensors and closures: flow/data.h builds them from tokenizers and datasets, the trainers
// (flow/trainer.h, flow/continuous_trainer.h) read them; nothing here trains.
#pragma once
#include <cstdint>
#include <functional>
#include <string>
#include <vector>

#include "core/tensor.h"

namespace mf::flow {

struct FlowSide {
  IndexTensor tokens;            // [N, L] codes in [0, vocab)
  std::vector<Tensor> features;  // per condition c: [N, dim_c] raw Phi (undefined for c = 0, null)
  // coupling_segments S > 1 only: per condition c, [N, S * dim_c] raw Phi of the window's S equal
  // segments (segment-major); empty when S = 1 (the coupling then uses `features`)
  std::vector<Tensor> segment_features;
  // train.segment_condition only: per condition c, [N, (1 + S) dim_c] the model's condition input
  // features, [features ; segment_features] (flow/data.h condition_input_features); empty: the
  // condition input is `features`
  std::vector<Tensor> input_features;
  int64_t vocab = 0;
  Tensor latents;                // [N, C_code, L] pre-quantisation encoder output (continuous variant only)
  // N: the window count (tokens' rows, else latents' rows)
  int64_t rows() const { return tokens.defined() ? tokens.size(0) : (latents.defined() ? latents.size(0) : 0); }
};

// Decodes an expected code embedding z [B, C_code, L] with a frozen decoder and returns
// Phi_c [B, dim_c] of the decoded motion, differentiable in z.
using FeatureDecoder = std::function<Tensor(const Tensor& z, int64_t condition)>;

struct FlowTrainData {
  FlowSide source, target;
  std::vector<std::string> condition_names;  // [C], "null" first
  std::vector<int64_t> condition_dims;       // [C], 0 for null
  // [C] width of the condition input's features (input_features); empty: condition_dims
  std::vector<int64_t> condition_input_dims;
  int64_t condition_input_dim(size_t c) const {
    return condition_input_dims.empty() ? condition_dims[c] : condition_input_dims[c];
  }
  // The condition input's raw features of condition c >= 1 on one side, [N, condition_input_dim(c)].
  static const Tensor& input_features_of(const FlowSide& side, size_t c) {
    return side.input_features.empty() ? side.features[c] : side.input_features[c];
  }
  Tensor source_codebook, target_codebook;   // [V, C_code] (feature loss only)
  FeatureDecoder decode_target;              // forward rows' feature loss; empty: none
  FeatureDecoder decode_source;              // reverse rows' feature loss; empty: none
  // Direction dir's output side (0 forward: the target, 1 reverse: the source): its codebook and decoder.
  const Tensor& codebook_of_output(int64_t dir) const { return dir == 0 ? target_codebook : source_codebook; }
  const FeatureDecoder& decoder_of_output(int64_t dir) const { return dir == 0 ? decode_target : decode_source; }
};

}  // namespace mf::flow
