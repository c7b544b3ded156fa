// Output faults of a tokenizer training run (tests/support/output_faults.h): the disk fills up
// or the checkpoint folder becomes read-only after the first checkpoint; the run must stop with
// an error naming the checkpoint file and leave the last good checkpoint intact.
#include <doctest/doctest.h>

#include <string>

#include "tests/support/output_faults.h"
#include "tests/support/tiny_vq.h"
#include "vq/trainer.h"

using namespace mf;
using namespace mf::vq;

namespace {

// Trains the tiny problem for 6 steps, a checkpoint every 2, into run_dir (fresh run).
void train_tiny(const std::string& run_dir) {
  VqRunOptions o;
  o.progress_out = nullptr;
  o.evaluate = false;
  o.identity = {{"character", "test"}};
  o.run_dir = run_dir;
  train_vq(test::tiny_vq_config(6, /*checkpoint_every=*/2), test::tiny_vq_data(), o);
}

constexpr rlim_t kFileSizeLimit = 4096;  // above log.csv (6 rows), below a checkpoint

}  // namespace

TEST_CASE("output faults: a tokenizer run whose disk fills up stops naming the checkpoint, the last good one intact") {
  test::check_disk_full_run(train_tiny, "mf_vq_fault", kFileSizeLimit);
}

TEST_CASE("output faults: a tokenizer run whose checkpoint folder becomes read-only stops naming the file") {
  test::check_read_only_run(train_tiny, "mf_vq_fault");
}
