// Test helpers: randomly initialised tokenizers and flow runs (no training), for tests of the
// pipeline around the models (flow/retarget.h, eval/evaluate.h) rather than of their quality.
#pragma once
#include <memory>
#include <string>
#include <vector>

#include "core/rng.h"
#include "flow/retarget.h"
#include "kinematics/character/conditions.h"
#include "kinematics/character/motion_features.h"
#include "kinematics/character/spec.h"
#include "vq/config.h"
#include "vq/load_tokenizer.h"

namespace mf::test {

// A frozen tokenizer of 64 codes x 16 dims (width 16, depth 1) with a uniform(-1, 1) codebook.
inline vq::LoadedTokenizer random_tokenizer(const kin::LoadedCharacter& lc, uint64_t seed) {
  vq::VqArch arch;
  arch.input_dim = kin::make_feature_layout(*lc.character).dim;
  arch.nb_code = 64;
  arch.code_dim = 16;
  arch.width = 16;
  arch.depth = 1;
  return vq::random_tokenizer(arch, seed, seed + 1, lc.character->name());
}

// source -> target with random tokenizers (seeds 1, 2) and a random 1-layer flow (d 32, seed 9)
// in eval mode, over the given conditions ("null" first) whose widest feature has cond_max_dim.
inline std::shared_ptr<flow::FlowRun> random_flow_run(const std::string& source, const std::string& target,
                                                      const kin::FeatureStats& source_stats,
                                                      const kin::FeatureStats& target_stats,
                                                      const std::vector<std::string>& conditions,
                                                      int64_t cond_max_dim) {
  auto run = std::make_shared<flow::FlowRun>();
  run->pair.source_lc = kin::load_character_by_name(source);
  run->pair.target_lc = kin::load_character_by_name(target);
  run->pair.source_tok = random_tokenizer(run->pair.source_lc, 1);
  run->pair.target_tok = random_tokenizer(run->pair.target_lc, 2);
  run->pair.source_stats = source_stats;
  run->pair.target_stats = target_stats;
  run->pair.conditions = kin::build_condition_set(run->pair.source_lc, run->pair.target_lc, conditions);
  flow::FlowArch a;
  a.d_model = 32;
  a.layers = 1;
  a.heads = 4;
  a.d_ff = 64;
  a.source_vocab = 64;
  a.target_vocab = 64;
  a.num_conditions = static_cast<int64_t>(run->pair.conditions.size());
  a.cond_max_dim = cond_max_dim;
  run->model = std::make_shared<flow::FlowModel>(a, 9);
  run->model->eval();
  run->model->prepare_inference();
  run->path = "random";
  return run;
}

}  // namespace mf::test
