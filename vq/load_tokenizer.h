// A trained tokenizer read back from its train-vq run: the model side of vq that retargeting,
// evaluation, export and the CLI use. It reads checkpoints (nn/checkpoint.h) and nothing of the
// trainer: no optimizer, no data parallel code (the trainer writes what this reads: vq/trainer.h).
#pragma once
#include <cstdint>
#include <memory>
#include <string>

#include <nlohmann/json.hpp>

#include "vq/model.h"

namespace mf::vq {

// A trained tokenizer loaded from a run directory (its latest checkpoint) or a checkpoint file.
struct LoadedTokenizer {
  std::shared_ptr<VqVae> model;  // eval mode
  nlohmann::json config;         // vq_checkpoint_config (vq/trainer.h)
  int64_t step = 0;
  std::string path;              // the checkpoint read
};
// Throws std::runtime_error naming the path when there is no checkpoint or it is not a tokenizer's.
LoadedTokenizer load_tokenizer(const std::string& run_dir_or_checkpoint);

// An untrained stand-in for tests, benchmarks and the export check: VqVae(arch, model_seed)
// frozen in eval mode, its codebook uniform in [-1, 1) from Rng(codebook_seed), path
// "random-<character>"; no config, step 0.
LoadedTokenizer random_tokenizer(const VqArch& arch, uint64_t model_seed, uint64_t codebook_seed,
                                 const std::string& character);

}  // namespace mf::vq
