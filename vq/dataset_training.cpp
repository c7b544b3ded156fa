// vq_training_from_dataset: a dataset file's windows and identity as a tokenizer run's input.
#include "vq/dataset_training.h"

#include <cstdio>
#include <stdexcept>

namespace mf::vq {

namespace {

std::string hex64(uint64_t v) {
  char buf[32];
  std::snprintf(buf, sizeof buf, "0x%016llx", static_cast<unsigned long long>(v));
  return buf;
}

}  // namespace

VqDatasetTraining vq_training_from_dataset(const kin::Dataset& ds, const std::string& dataset_path,
                                           const std::string& config, int64_t iterations, int window_stride) {
  VqDatasetTraining t;
  t.cfg = load_vq_config(config, ds.character());
  if (iterations > 0) t.cfg.train.iterations = iterations;
  const kin::FeatureLayout& layout = ds.layout();
  t.cfg.arch.input_dim = layout.dim;
  if (window_stride < 1) throw std::runtime_error("--window-stride must be >= 1");
  const int window = static_cast<int>(t.cfg.train.window);
  t.data.train = ds.windows(kin::SplitPart::Train, window, window_stride).data;
  if (t.data.train.size(0) == 0)
    throw std::runtime_error(dataset_path + ": no training windows of " + std::to_string(t.cfg.train.window) + " frames");
  t.data.eval = ds.windows(kin::SplitPart::Eval, window, static_cast<int>(t.cfg.train.eval_stride)).data;
  t.data.position_offset = layout.position_offset;
  t.data.position_count = 3 * (layout.num_bodies - 1);
  for (int64_t c = 0; c < t.data.position_count; ++c) t.data.position_std.push_back(ds.stats().std[t.data.position_offset + c]);
  const double fps = ds.clips().empty() ? 30.0 : ds.clips()[0].fps;
  t.identity = {{"character", ds.character()}, {"spec_hash", hex64(ds.spec_hash())}, {"dim", layout.dim},
                {"fps", fps}, {"stats", ds.stats().to_json()}};
  return t;
}

}  // namespace mf::vq
