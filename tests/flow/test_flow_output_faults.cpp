// Output faults of a flow training run (tests/support/output_faults.h) on the toy flow problem
// (tests/support/toy_flow.h): the disk fills up or the checkpoint folder becomes read-only after
// the first checkpoint; the run must stop with an error naming the checkpoint file and leave the
// last good checkpoint intact.
#include <doctest/doctest.h>

#include <string>

#include "flow/train_flow.h"
#include "tests/support/output_faults.h"
#include "tests/support/toy_flow.h"

using namespace mf;
using namespace mf::flow;

namespace {

// 6 steps of the toy problem, a checkpoint every 2, into run_dir (fresh run).
void train_toy(const std::string& run_dir) {
  FlowConfig cfg = test::toy_flow_config(6);
  cfg.train.checkpoint_every = 2;
  FlowRunOptions o;
  o.progress_out = nullptr;
  o.run_dir = run_dir;
  train_flow(cfg, test::toy_flow_data(), o);
}

constexpr rlim_t kFileSizeLimit = 4096;  // above log.csv (6 rows), below a checkpoint

}  // namespace

TEST_CASE("output faults: a flow run whose disk fills up stops naming the checkpoint, the last good one intact") {
  test::check_disk_full_run(train_toy, "mf_flow_fault", kFileSizeLimit);
}

TEST_CASE("output faults: a flow run whose checkpoint folder becomes read-only stops naming the file") {
  test::check_read_only_run(train_toy, "mf_flow_fault");
}
