// Real kills of a flow training run (tests/support/real_kill.h) on the toy flow problem
// (tests/support/toy_flow.h: OT coupling, dropout, the feature loss), checkpointing every step.
#include <doctest/doctest.h>

#include <string>

#include "flow/train_flow.h"
#include "tests/support/real_kill.h"
#include "tests/support/temp_dir.h"
#include "tests/support/toy_flow.h"

using namespace mf;
using namespace mf::flow;

TEST_CASE("kill: a flow run SIGKILLed at random moments and resumed ends with an uninterrupted run's checkpoint") {
  mf::test::ScopedTempDir dir("mf_flow_kill", "t");
  FlowConfig cfg = test::toy_flow_config(40);
  cfg.train.checkpoint_every = 1;
  const FlowTrainData data = test::toy_flow_data();
  mf::test::check_real_kills(
      [&](const std::string& run_dir) {
        FlowRunOptions o;
        o.progress_out = nullptr;
        o.run_dir = run_dir;
        o.resume = true;  // a fresh start when there is no checkpoint yet
        train_flow(cfg, data, o);
      },
      dir.path.string(), "checkpoints/latest.mfckpt");
}
