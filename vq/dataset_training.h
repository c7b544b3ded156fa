// What training a tokenizer on a dataset file needs besides the trainer (vq/trainer.h): the
// config for the dataset's character, the training and held-out windows, the position channels
// of the position loss and the run identity checked on resume. `moreflow train-vq` and the
// Python module's train_vq both build their run through this, so the two train the same model
// from the same arguments. Not here: running the trainer, reporting.
#pragma once
#include <cstdint>
#include <string>

#include <nlohmann/json.hpp>

#include "kinematics/dataset/dataset.h"
#include "vq/config.h"
#include "vq/trainer.h"

namespace mf::vq {

struct VqDatasetTraining {
  VqConfig cfg;            // arch.input_dim set to the dataset's feature width
  VqTrainData data;        // train: windows of the Train part every window_stride frames; eval: the Eval part
  nlohmann::json identity; // character, spec_hash, dim, fps, stats
};

// `config`: "paper", "cpu" or a .json file (load_vq_config); iterations > 0 overrides the
// config's count. Throws std::runtime_error naming `dataset_path` when the dataset has no
// training window, and for window_stride < 1.
VqDatasetTraining vq_training_from_dataset(const kin::Dataset& ds, const std::string& dataset_path,
                                           const std::string& config, int64_t iterations, int window_stride);

}  // namespace mf::vq
