// What training the codebook flow on two datasets needs besides the trainer (flow/train_flow.h):
// the config with the command's overrides (iterations, condition set, draw weights), the two
// tokenizers and characters, the windows' tokens and condition features, and the run identity
// checked on resume. `moreflow train-flow` and the Python module's train_flow build their run
// through these, so the two train the same model from the same arguments. Not here: running the
// trainer, data parallel set-up, reporting.
#pragma once
#include <cstdint>
#include <map>
#include <memory>
#include <string>
#include <vector>

#include <nlohmann/json.hpp>

#include "flow/config.h"
#include "flow/data.h"
#include "flow/train_data.h"
#include "kinematics/dataset/dataset.h"

namespace mf::flow {

// "null,root-vel" -> {"null", "root-vel"} (empty items dropped).
std::vector<std::string> split_condition_list(const std::string& list);
// "root-vel=4,world-z=0.5" -> {{"root-vel", 4}, {"world-z", 0.5}}; throws std::invalid_argument
// ("--condition-weights: 'x' is not NAME=WEIGHT") for an item without a name or a number.
std::map<std::string, double> parse_condition_weights(const std::string& list);

// load_flow_config(config) with iterations > 0 overriding the count (and a warm-up that would
// reach it cut to a tenth of it), a non-empty `conditions` replacing the condition set and
// `weights` (when not null) replacing the draw weights (validated).
FlowConfig flow_training_config(const std::string& config, int64_t iterations, const std::vector<std::string>& conditions,
                                const std::map<std::string, double>* weights);

struct FlowDatasetTraining {
  // Tokenizers (absolute paths), characters, condition set. Held by pointer: `data`'s feature
  // decoders point into it, so it must not move when the struct does.
  std::unique_ptr<FlowPair> pair;
  FlowTrainData data;      // tokens (and latents for continuous runs) and condition features
  nlohmann::json identity; // source/target tokenizer and character, conditions
  std::vector<std::string> dropped_coupling_base;  // train.coupling_base names the pair lacks (left out of cfg)
};
// Loads the two tokenizers (their run directories made absolute: the run records where they
// are), drops from cfg.train.coupling_base the conditions the pair lacks
// (FlowTrainOptions::drop_missing_coupling_base; one config serves every target), then loads
// the two dataset files and builds the training data.
FlowDatasetTraining flow_training_from_datasets(FlowConfig& cfg, const std::string& source_tokenizer,
                                                const std::string& target_tokenizer, const std::string& source_data,
                                                const std::string& target_data);

}  // namespace mf::flow
