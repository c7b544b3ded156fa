// The configuration and data of a flow training run on two dataset files (dataset_training.h).
#include "flow/dataset_training.h"

#include <cstdlib>
#include <filesystem>
#include <sstream>
#include <stdexcept>

namespace mf::flow {

std::vector<std::string> split_condition_list(const std::string& s) {
  std::vector<std::string> out;
  std::stringstream ss(s);
  std::string item;
  while (std::getline(ss, item, ','))
    if (!item.empty()) out.push_back(item);
  return out;
}

std::map<std::string, double> parse_condition_weights(const std::string& list) {
  std::map<std::string, double> weights;
  for (const std::string& item : split_condition_list(list)) {
    const size_t eq = item.find('=');
    char* end = nullptr;
    const double w = eq == std::string::npos ? 0.0 : std::strtod(item.c_str() + eq + 1, &end);
    if (eq == std::string::npos || eq == 0 || end == item.c_str() + eq + 1 || *end != '\0')
      throw std::invalid_argument("--condition-weights: '" + item + "' is not NAME=WEIGHT");
    weights[item.substr(0, eq)] = w;
  }
  return weights;
}

FlowConfig flow_training_config(const std::string& config, int64_t iterations, const std::vector<std::string>& conditions,
                                const std::map<std::string, double>* weights) {
  FlowConfig cfg = load_flow_config(config);
  if (iterations > 0) {
    cfg.train.iterations = iterations;
    if (cfg.train.warmup >= iterations) cfg.train.warmup = iterations / 10;
  }
  if (!conditions.empty()) cfg.train.conditions = conditions;
  if (weights) {
    cfg.train.condition_weights = *weights;
    cfg.train.validate("--condition-weights");
  }
  return cfg;
}

FlowDatasetTraining flow_training_from_datasets(FlowConfig& cfg, const std::string& source_tokenizer,
                                                const std::string& target_tokenizer, const std::string& source_data,
                                                const std::string& target_data) {
  namespace fs = std::filesystem;
  const std::string src_abs = fs::absolute(source_tokenizer).lexically_normal().string();
  const std::string tgt_abs = fs::absolute(target_tokenizer).lexically_normal().string();
  FlowDatasetTraining t;
  t.pair = std::make_unique<FlowPair>(load_flow_pair(src_abs, tgt_abs, cfg.train.conditions));
  t.pair->condition_segments = condition_segments_of(cfg.train);
  std::vector<std::string> names;
  for (const auto& c : t.pair->conditions) names.push_back(c.name);
  t.dropped_coupling_base = cfg.train.drop_missing_coupling_base(names, cfg.name);
  const kin::Dataset source_ds = kin::Dataset::load(source_data);
  const kin::Dataset target_ds = kin::Dataset::load(target_data);
  t.data = build_flow_train_data(*t.pair, source_ds, target_ds, cfg.train);  // latents too when train.latent is continuous
  t.identity = {{"source_tokenizer", src_abs}, {"target_tokenizer", tgt_abs},
                {"source_character", t.pair->source_lc.character->name()},
                {"target_character", t.pair->target_lc.character->name()}, {"conditions", names}};
  return t;
}

}  // namespace mf::flow
