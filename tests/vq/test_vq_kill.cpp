// Real kills of a tokenizer training run (tests/support/real_kill.h): checkpoints every step, so
// many kills land inside a checkpoint write.
#include <doctest/doctest.h>

#include <cmath>
#include <filesystem>
#include <string>

#include "core/rng.h"
#include "tests/support/real_kill.h"
#include "tests/support/temp_dir.h"
#include "vq/config.h"
#include "vq/trainer.h"

using namespace mf;
using namespace mf::vq;
namespace fs = std::filesystem;

namespace {

VqConfig kill_test_config() {
  nlohmann::json j = {
      {"name", "kill"},
      {"arch", {{"nb_code", 16}, {"code_dim", 4}, {"width", 8}, {"depth", 2}, {"down_t", 2}, {"stride_t", 2}}},
      {"train",
       {{"batch", 4}, {"iterations", 60}, {"window", 8}, {"lr", 1e-3}, {"warmup", 2}, {"milestones", {30}},
        {"log_every", 1}, {"checkpoint_every", 1}, {"seed", 5}}}};
  VqConfig c = parse_vq_config(j, "test", "kill");
  c.arch.input_dim = 6;
  return c;
}

VqTrainData kill_test_data() {
  VqTrainData d;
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

}  // namespace

TEST_CASE("kill: SIGKILL at random moments, resume, the final checkpoint equals an uninterrupted run's") {
  mf::test::ScopedTempDir dir("mf_vq_kill", "t");
  const VqConfig cfg = kill_test_config();
  const VqTrainData data = kill_test_data();
  mf::test::check_real_kills(
      [&](const std::string& run_dir) {
        VqRunOptions o;
        o.progress_out = nullptr;
        o.evaluate = false;
        o.identity = {{"character", "test"}};
        o.run_dir = run_dir;
        o.resume = true;  // a fresh start when there is no checkpoint yet
        train_vq(cfg, data, o);
      },
      dir.path.string(), "checkpoints/latest.mfckpt");
}
