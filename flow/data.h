// From tokenizer runs and dataset files to what the flow trainer eats (FlowTrainData), and the
// character pair both training and retargeting need (FlowPair): the two tokenizers (frozen),
// their characters and normalisation statistics, and the named condition set.
//
// Training windows: every `window`-frame window (stride from the config) of the source
// dataset's source-split clips and of the target dataset's target-split clips (all training
// clips when the split has none), normalised with the tokenizer's statistics; tokens from
// each tokenizer (8 per window at the paper's downsampling), condition features Phi from the
// differentiable form on the same normalised windows (kinematics/character/conditions.h), computed once.
#pragma once
#include <cstdio>
#include <memory>
#include <string>
#include <vector>

#include "flow/config.h"
#include "flow/train_data.h"
#include "kinematics/character/conditions.h"
#include "kinematics/dataset/dataset.h"
#include "vq/load_tokenizer.h"

namespace mf::flow {

struct FlowPair {
  vq::LoadedTokenizer source_tok, target_tok;
  kin::LoadedCharacter source_lc, target_lc;
  kin::FeatureStats source_stats, target_stats;
  double fps = 30.0;
  int64_t window = 32;                          // frames per window (the tokenizers')
  std::vector<kin::PairCondition> conditions;   // "null" first
  // S > 1: the flow model's condition input holds Phi of the whole window and of its S equal
  // segments (train.segment_condition; set by load_flow_run and train-flow from the config)
  int64_t condition_segments = 1;
};

// Phi_c of each of S equal segments of windows xw [n, W, D] (normalised, frame-major) of one
// side: [n, S dim_c], segment-major. Throws std::invalid_argument when S does not divide W.
Tensor segment_condition_features(const Tensor& xw, const kin::FeatureStats& stats, const kin::Character& character,
                                  const kin::ConditionTerm& term, double fps, int64_t segments);
// What the flow model's condition input is given for condition c >= 1, from windows xw
// [n, W, D] of the input side (the target's when input_is_target): Phi_c of the whole window
// [n, dim_c] and, when pair.condition_segments S > 1, Phi_c of its S segments after it:
// [n, (1 + S) dim_c]. The first dim_c columns are always the whole window's Phi.
Tensor condition_input_features(const FlowPair& pair, bool input_is_target, const Tensor& xw, int64_t c);
// The width of condition_input_features for condition c (0 for null).
int64_t condition_input_dim(const FlowPair& pair, int64_t c);
// FlowPair::condition_segments for a recipe: coupling_segments with train.segment_condition, else 1.
int64_t condition_segments_of(const FlowTrainOptions& train);

// Loads both tokenizers (frozen, eval mode) and their characters, and builds the condition set
// (names empty: the target spec's list). Throws naming the tokenizer path when the two
// tokenizers disagree on fps or window length. The characters' files are searched in `search`
// then $MOREFLOW_MODELS_ROOT (vq::load_tokenizer_character).
FlowPair load_flow_pair(const std::string& source_tokenizer, const std::string& target_tokenizer,
                        const std::vector<std::string>& condition_names, const kin::SpecSearchPaths& search = {});

// Tokens and condition features of windows [N, D, W] (normalised, channel-first) of one side;
// with_latents: also the encoder's pre-quantisation latents [N, C_code, L] (continuous variant).
// segments S > 1: also segment_features (Phi of each of S equal segments of the window).
FlowSide make_flow_side(const FlowPair& pair, bool target_side, const Tensor& windows, bool with_latents = false,
                        int64_t segments = 1);

// The continuous variant's C_code: the two tokenizers' code_dim, which must be equal (throws
// std::invalid_argument naming both tokenizers and their code_dim otherwise).
int64_t continuous_code_dim(const FlowPair& pair);

// Normalised windows [N, D, W] of a dataset's clips in `part` (Train when that part is empty).
Tensor dataset_windows(const kin::Dataset& ds, const kin::FeatureStats& stats, kin::SplitPart part, int64_t window,
                       int64_t stride);

// The decoder closure of one side for the feature loss: z [B, C, L] -> Phi_c [B, dim_c].
FeatureDecoder make_feature_decoder(const FlowPair& pair, bool target_side);

// Everything train_flow needs. The pair must outlive the result (the decoders refer to it).
FlowTrainData build_flow_train_data(const FlowPair& pair, const kin::Dataset& source_ds, const kin::Dataset& target_ds,
                                    int64_t window_stride, std::FILE* log = stderr, bool with_latents = false,
                                    int64_t coupling_segments = 1);
// The same for a training recipe: its window_stride and coupling_segments, and the latents when
// train.latent is "continuous" (after checking continuous_code_dim).
FlowTrainData build_flow_train_data(const FlowPair& pair, const kin::Dataset& source_ds, const kin::Dataset& target_ds,
                                    const FlowTrainOptions& train, std::FILE* log = stderr);

}  // namespace mf::flow
