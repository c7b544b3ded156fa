// Tokenizer configs: the VQ-VAE architecture and its training settings, read from JSON files
// (assets/configs/vq-paper.json, vq-cpu.json; docs/vq.md lists every field).
//
//   {"name": "cpu", "arch": {...}, "overrides": [{"characters": ["spot"], "arch": {...}}], "train": {...}}
//
// `overrides` replace arch fields for the characters they name (the paper's Spot tokenizer is
// 256 wide where the humanoids' is 512). Unknown fields throw, so a typo is not silently ignored.
// Not here: the model (vq/model.h) or the loop (vq/trainer.h).
#pragma once
#include <cstdint>
#include <string>
#include <vector>

#include <nlohmann/json.hpp>

namespace mf::vq {

struct VqArch {
  int64_t input_dim = 0;       // D, the character's feature width (from the dataset, not the file)
  int64_t nb_code = 512;       // K codes
  int64_t code_dim = 512;      // C
  int64_t width = 512;         // conv channels
  int64_t depth = 3;           // ResNet1D blocks per stage
  int64_t down_t = 2;          // temporal downsampling stages (x stride_t each)
  int64_t stride_t = 2;
  int64_t dilation_growth = 3;
  int64_t downsample_factor() const;  // stride_t ^ down_t
  nlohmann::json to_json() const;     // every field, input_dim included
  // Throws std::invalid_argument naming `origin` and the field.
  void validate(const std::string& origin) const;
};

struct VqTrainOptions {
  int64_t batch = 128;
  int64_t iterations = 100000;
  int64_t window = 32;               // frames per training window
  double lr = 2e-4;
  int64_t warmup = 1000;             // linear warm-up steps
  std::vector<int64_t> milestones = {50000, 100000};  // counted from the end of the warm-up (T2M-GPT)
  double gamma = 0.05;
  double beta1 = 0.9, beta2 = 0.99;
  double weight_decay = 0.0;
  double grad_clip = 0.0;            // <= 0: no clipping
  double commit_beta = 0.02;         // beta in beta * mean((z - sg[e])^2)
  double ema_mu = 0.99;
  double position_loss_weight = 0.5; // smooth-L1 on the joint-position channels (T2M-GPT's loss_vel)
  // smooth-L1 between the second time differences of reconstruction and input, every channel
  // (normalised units): penalises the decoder's frame-to-frame jitter (docs/vq.md). 0: off (the
  // paper's loss); written to JSON only when set.
  double acceleration_loss_weight = 0.0;
  uint64_t seed = 123;
  // "fp32" or "bf16": the arithmetic of the conv1d GEMMs (core/precision.h; bf16 operands, fp32
  // accumulation, weights / optimizer state / reductions fp32). Written to JSON only when bf16.
  std::string precision = "fp32";
  int64_t log_every = 100;
  int64_t checkpoint_every = 5000;
  int64_t eval_stride = 32;          // window stride of the held-out evaluation
  nlohmann::json to_json() const;
  void validate(const std::string& origin) const;
};

struct VqConfig {
  std::string name;
  VqArch arch;
  VqTrainOptions train;
  nlohmann::json document;  // the file as read (overrides included), for the run directory
};

// Parses a config document; `character` selects the overrides; `origin` names it in errors.
VqConfig parse_vq_config(const nlohmann::json& j, const std::string& character, const std::string& origin);
// "paper" / "cpu" (built in: assets/configs/vq-<name>.json, embedded when the kinematics
// library embeds assets/configs, else read from the source tree) or a path to a .json file.
VqConfig load_vq_config(const std::string& name_or_path, const std::string& character);
// The text of a built-in config, or empty when there is none of that name.
std::string builtin_vq_config_text(const std::string& name);

}  // namespace mf::vq
