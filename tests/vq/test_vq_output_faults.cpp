// Output faults of a tokenizer training run (tests/support/output_faults.h): the disk fills up
// or the checkpoint folder becomes read-only after the first checkpoint; the run must stop with
// an error naming the checkpoint file and leave the last good checkpoint intact.
#include <doctest/doctest.h>

#include <filesystem>
#include <string>

#include "tests/support/output_faults.h"
#include "tests/support/temp_dir.h"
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
  mf::test::ScopedTempDir dir("mf_vq_fault", "full");
  const std::string run = dir.file("run"), latest = run + "/checkpoints/latest.mfckpt", good = dir.file("good.mfckpt");
  const test::OutputFaultResult r =
      test::run_with_output_fault(train_tiny, dir.path.string(), run, latest, good, test::OutputFault::DiskFull,
                                  /*renames_before_fault=*/2, kFileSizeLimit);
  REQUIRE(r.ran);
  test::check_output_fault(r, latest, good, "File too large");
  CHECK(std::filesystem::file_size(good) > kFileSizeLimit);  // the limit was below a checkpoint's size
  CHECK(load_checkpoint(latest).step == 2);
}

TEST_CASE("output faults: a tokenizer run whose checkpoint folder becomes read-only stops naming the file") {
  mf::test::ScopedTempDir dir("mf_vq_fault", "ro");
  const std::string run = dir.file("run"), latest = run + "/checkpoints/latest.mfckpt", good = dir.file("good.mfckpt");
  const test::OutputFaultResult r = test::run_with_output_fault(train_tiny, dir.path.string(), run, latest, good,
                                                                test::OutputFault::ReadOnlyFolder, 2);
  if (!r.ran) {
    MESSAGE("skipped: no way to make a folder read-only for this process (" << r.skip_reason << ")");
    return;
  }
  test::check_output_fault(r, latest, good, "Permission denied");
  CHECK(load_checkpoint(latest).step == 2);
}
