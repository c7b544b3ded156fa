// Real kills of a tokenizer training run (tests/support/real_kill.h): checkpoints every step, so
// many kills land inside a checkpoint write.
#include <doctest/doctest.h>

#include <filesystem>
#include <string>

#include "tests/support/real_kill.h"
#include "tests/support/temp_dir.h"
#include "tests/support/tiny_vq.h"
#include "vq/trainer.h"

using namespace mf;
using namespace mf::vq;

TEST_CASE("kill: SIGKILL at random moments, resume, the final checkpoint equals an uninterrupted run's") {
  mf::test::ScopedTempDir dir("mf_vq_kill", "t");
  const VqConfig cfg = test::tiny_vq_config(60, /*checkpoint_every=*/1);
  const VqTrainData data = test::tiny_vq_data();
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
