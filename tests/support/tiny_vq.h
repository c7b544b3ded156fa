// A tiny tokenizer problem for trainer tests: 16 codes of 4 dims, width 8, 6 input channels,
// 8-frame windows, batch 4, and 20 training + 5 held-out windows of a noisy cosine. Used by the
// vq suite's run, accumulation, state and real-kill tests.
#pragma once
#include <cmath>
#include <cstdint>

#include <nlohmann/json.hpp>

#include "core/rng.h"
#include "vq/config.h"
#include "vq/trainer.h"

namespace mf::test {

inline vq::VqConfig tiny_vq_config(int64_t iterations, int64_t checkpoint_every = 2) {
  nlohmann::json j = {
      {"name", "tiny"},
      {"arch", {{"nb_code", 16}, {"code_dim", 4}, {"width", 8}, {"depth", 2}, {"down_t", 2}, {"stride_t", 2}}},
      {"train",
       {{"batch", 4}, {"iterations", iterations}, {"window", 8}, {"lr", 1e-3}, {"warmup", 2}, {"milestones", {4}},
        {"log_every", 1}, {"checkpoint_every", checkpoint_every}, {"seed", 5}}}};
  vq::VqConfig c = vq::parse_vq_config(j, "test", "tiny");
  c.arch.input_dim = 6;
  return c;
}

inline vq::VqTrainData tiny_vq_data() {
  vq::VqTrainData d;
  d.train = Tensor::empty({20, 6, 8});
  d.eval = Tensor::empty({5, 6, 8});
  Rng r(9);
  for (int64_t i = 0; i < d.train.numel(); ++i) d.train.data()[i] = std::cos(0.4f * float(i % 8)) + 0.3f * r.uniform(-1.0f, 1.0f);
  for (int64_t i = 0; i < d.eval.numel(); ++i) d.eval.data()[i] = std::cos(0.4f * float(i % 8)) + 0.3f * r.uniform(-1.0f, 1.0f);
  d.position_offset = 0;
  d.position_count = 3;
  d.position_std = {0.5, 0.5, 0.5};
  return d;
}

}  // namespace mf::test
