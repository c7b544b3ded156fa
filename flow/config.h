// Flow configs: the transformer's architecture and the training recipe, read from JSON files
// (assets/configs/flow-paper.json, flow-cpu.json; docs/flow.md lists every field).
//
//   {"name": "cpu", "arch": {"d_model", "layers", "heads", "d_ff", "dropout"},
//    "train": {"iterations", "batch", "coupling", "coupling_k", "lr", ..., "latent"}}
//
// train.latent: "discrete" (the default: the codebook flow over tokens) or "continuous" (the
// continuous-latent variant over the encoders' pre-quantisation latents, flow/continuous_trainer.h;
// docs/flow.md "Continuous-latent variant"). It is written to checkpoints only when continuous,
// so discrete checkpoints and their resume checks are unchanged.
//
// Vocabulary sizes, sequence length and the condition set come from the tokenizers and the
// character pair at training time, not from the file (a file may state them; the trainers
// overwrite them), except arch.code_dim, which a config file may not hold (it would mark the run
// continuous; flow_arch_from_json reads it back from checkpoints). Unknown fields throw (a typo is not
// silently ignored). Not here: the model (flow/model.h) or the loop (flow/trainer.h).
#pragma once
#include <cstdint>
#include <map>
#include <string>
#include <vector>

#include <nlohmann/json.hpp>

namespace mf::flow {

struct FlowArch {
  int64_t d_model = 512;
  int64_t layers = 6;
  int64_t heads = 8;
  int64_t d_ff = 2048;
  double dropout = 0.1;
  // Set from the tokenizers / condition set (saved in checkpoints, not read from config files):
  int64_t seq_len = 8;          // tokens per window
  int64_t source_vocab = 512;   // source tokenizer's nb_code
  int64_t target_vocab = 512;   // target tokenizer's nb_code
  int64_t num_conditions = 1;   // the condition set, null included (index 0)
  int64_t cond_max_dim = 0;     // widest condition feature vector
  int64_t code_dim = 0;         // continuous variant: latent channels C_code (0: discrete; written only when > 0)
  nlohmann::json to_json() const;
  void validate(const std::string& origin) const;  // throws std::invalid_argument naming origin and field
};

struct FlowTrainOptions {
  int64_t iterations = 200000;
  int64_t batch = 512;            // coupled pairs trained on per step (<= coupling_k)
  // "nn" | "ot" | "random" (the ablation: no condition coupling) | "paired" (the oracle: source
  // and target datasets hold the same clips, e.g. the target made by IK from the source part, and
  // window i of one is window i of the other; no coupling, the true pairs)
  std::string coupling = "nn";
  std::string coupling_metric = "sqeuclidean";  // "sqeuclidean" (Eq. 14) | "cosine" (the window-64 ablation)
  int64_t coupling_k = 512;       // independently drawn windows per side per step
  double lr = 1e-4, min_lr = 0.0;
  int64_t warmup = 1000;          // linear warm-up, then cosine to min_lr at `iterations`
  double beta1 = 0.9, beta2 = 0.999;
  double weight_decay = 1e-2;
  double grad_clip = 1.0;         // <= 0: none
  double alpha = 0.2;             // L_total = L_FM + alpha L_feat
  double p_mask = 0.1;            // classifier-free guidance: condition dropped to null
  double kappa_exponent = 1.0;    // kappa(q) = q^exponent
  bool reverse = true;            // also train the target -> source head
  int64_t window_stride = 4;      // frames between training window starts
  // S: the coupling compares a condition's features measured on S equal segments of the window
  // (S * dim_c columns) instead of the whole window (S = 1, Eq. 14). S > 1 also pairs the timing
  // inside the window (under root-vel: the gait phase), so that a source window's tokens say
  // more about its coupled target's (docs/flow.md "Coupling segments"). The condition input and
  // L_feat stay whole-window. Must divide the window length.
  int64_t coupling_segments = 1;
  // true (coupling_segments S > 1 only): the condition input also holds Phi_c of those S segments,
  // [Phi(window) ; Phi(segment 1) ; ... ; Phi(segment S)], (1 + S) dim_c values, so that the model
  // sees what the coupled pairs agree on (docs/flow.md "Segment condition"). L_feat, the candidates'
  // ranking and guidance stay whole-window. Discrete flows only.
  bool segment_condition = false;
  // Conditions whose whole-window Phi is added to every step's coupling cost, whatever c is drawn
  // (c = null included, which then pairs on these alone instead of at random), each normalised
  // column weighted by coupling_base_weight: the pairs then also agree on the motion these
  // describe (e.g. local-ee:both-arms and local-ee:legs: the limbs' pose), so that the source
  // window says more about its coupled target (docs/flow.md "Coupling base"). Names must be in
  // the run's condition set (a condition_weights entry of 0 keeps one from being drawn itself).
  // Empty (the default): the paper's coupling on c alone.
  std::vector<std::string> coupling_base;
  double coupling_base_weight = 1.0;
  std::vector<std::string> conditions;  // empty: the target spec's list
  // Relative frequency of each condition in the per-step draw (name -> weight >= 0; a condition
  // not named has weight 1). Empty: uniform (the paper). Names must be in the run's condition set.
  std::map<std::string, double> condition_weights;
  uint64_t seed = 1234;
  // "fp32" or "bf16": the arithmetic of the linear / conv1d GEMMs (core/precision.h; bf16
  // operands, fp32 accumulation; weights, optimizer state, reductions and attention stay fp32).
  // Written to JSON only when bf16.
  std::string precision = "fp32";
  std::string latent = "discrete";  // "discrete" | "continuous" (the no-quantisation ablation)
  bool continuous() const { return latent == "continuous"; }
  int64_t log_every = 100;
  int64_t checkpoint_every = 5000;
  nlohmann::json to_json() const;
  void validate(const std::string& origin) const;
  // Drops the coupling_base names that are not conditions of the pair (condition_names, null
  // first), so that one config serves targets with different condition lists (Spot has no
  // local-ee:both-arms), and returns them; throws std::invalid_argument naming origin when
  // coupling_base names conditions and none of them is in the set (a typo, or nothing left).
  std::vector<std::string> drop_missing_coupling_base(const std::vector<std::string>& condition_names,
                                                      const std::string& origin);
};

struct FlowConfig {
  std::string name;
  FlowArch arch;
  FlowTrainOptions train;
  nlohmann::json document;
};

FlowConfig parse_flow_config(const nlohmann::json& j, const std::string& origin);
// "paper" / "cpu" (assets/configs/flow-<name>.json: embedded when the kinematics library embeds
// assets/configs, else read from the source tree) or a path to a .json file. Throws naming it.
FlowConfig load_flow_config(const std::string& name_or_path);
std::string builtin_flow_config_text(const std::string& name);  // empty when there is none
FlowArch flow_arch_from_json(const nlohmann::json& j, const std::string& origin);

}  // namespace mf::flow
