// Data-parallel flow training without MPI (issue #10): `--accumulate N` in one process against
// N ranks that are threads of this process (nn/distributed.h ThreadCommunicator, the trainer's
// MPI path): bit-identical models with dropout, OT coupling, guidance masking and the feature
// loss on; resume with a different rank count; the one-shard path untouched; a clear error for
// a batch that does not split. On a small toy pair (random tokens, a per-position feature, a
// linear "decoder" for the feature loss).
#include <doctest/doctest.h>

#include <unistd.h>

#include <cstring>
#include <filesystem>
#include <string>
#include <thread>
#include <vector>

#include "core/ops/elementwise.h"
#include "core/ops/reduce.h"
#include "core/parallel.h"
#include "flow/train_flow.h"
#include "flow/trainer.h"
#include "nn/distributed.h"
#include "tests/support/thread_ranks.h"
#include "tests/support/toy_flow.h"

using namespace mf;
using namespace mf::flow;
namespace fs = std::filesystem;

namespace {

using test::toy_flow_config;
using test::toy_flow_data;

std::string temp_dir(const std::string& name) { return test::fresh_temp_dir("mf_flow_accum_test", name); }

std::vector<float> params_of(const FlowModel& m) {
  std::vector<float> v;
  for (const Tensor& p : m.parameters()) v.insert(v.end(), p.data(), p.data() + p.numel());
  return v;
}

using test::same_bits;

FlowRunOptions quiet(const std::string& dir) {
  FlowRunOptions o;
  o.progress_out = nullptr;
  o.run_dir = dir;
  return o;
}

FlowTrainResult train_on_thread_ranks(const FlowConfig& cfg, const FlowTrainData& data, FlowRunOptions o, int ranks) {
  std::vector<FlowTrainResult> res = test::run_on_thread_ranks<FlowTrainResult>(
      ranks, o, [&](const FlowRunOptions& mine) { return train_flow(cfg, data, mine); });
  for (int r = 1; r < ranks; ++r) CHECK(same_bits(params_of(*res[0].model), params_of(*res[r].model)));
  return res[0];
}

}  // namespace

TEST_CASE("train_flow --accumulate 2 equals 2 thread ranks bit for bit with dropout and the feature loss") {
  set_num_threads(1);
  const FlowTrainData data = toy_flow_data();
  const FlowConfig cfg = toy_flow_config(6);
  FlowRunOptions o = quiet(temp_dir("acc2"));
  o.accumulate = 2;
  const FlowTrainResult acc = train_flow(cfg, data, o);
  REQUIRE(acc.steps == 6);
  const std::string ranks_dir = temp_dir("ranks2");
  const FlowTrainResult ranks = train_on_thread_ranks(cfg, data, quiet(ranks_dir), 2);
  CHECK(same_bits(params_of(*acc.model), params_of(*ranks.model)));
  CHECK(acc.last.loss == ranks.last.loss);
  CHECK(acc.last.feat == ranks.last.feat);
  CHECK(fs::exists(fs::path(ranks_dir) / "checkpoints" / "latest.mfckpt"));

  // one shard is the plain step: a different float computation (and different dropout masks)
  const FlowTrainResult plain = train_flow(cfg, data, quiet(temp_dir("plain")));
  CHECK_FALSE(same_bits(params_of(*plain.model), params_of(*acc.model)));
  for (const auto& d : {o.run_dir, ranks_dir, temp_dir("plain")}) fs::remove_all(d);
  set_num_threads(2);
}

TEST_CASE("train_flow: the accumulated loss is the mean of the shards and the feature term is the batch's") {
  // One step with 1 shard and with 4 (no dropout, no masking): the losses agree to float
  // rounding, the feature term included (it is divided by the global kept count / shards).
  set_num_threads(1);
  const FlowTrainData data = toy_flow_data();
  FlowConfig cfg = toy_flow_config(4);
  cfg.arch.dropout = 0.0;
  cfg.train.p_mask = 0.0;
  bool saw_feat = false;
  for (uint64_t seed = 1; seed < 12 && !saw_feat; ++seed) {
    cfg.train.seed = seed;
    FlowTrainer one(cfg, data), four(cfg, data);
    four.set_data_parallel(local_communicator(), 4);
    const FlowStepStats a = one.step(0), b = four.step(0);
    REQUIRE(a.condition == b.condition);
    CHECK(b.fm == doctest::Approx(a.fm).epsilon(1e-4));
    CHECK(b.feat == doctest::Approx(a.feat).epsilon(1e-4));
    CHECK(b.coupling_cost == a.coupling_cost);
    saw_feat = a.feat > 0;
  }
  CHECK(saw_feat);
  set_num_threads(2);
}

TEST_CASE("train_flow: 2 thread ranks stopped at step 3 resume as 1 process with --accumulate 2 bit-identically") {
  set_num_threads(1);
  const FlowTrainData data = toy_flow_data();
  const FlowConfig cfg = toy_flow_config(6);
  FlowRunOptions full = quiet(temp_dir("full"));
  full.accumulate = 2;
  const FlowTrainResult ref = train_flow(cfg, data, full);
  FlowRunOptions o = quiet(temp_dir("switch"));
  o.stop_after = 3;
  train_on_thread_ranks(cfg, data, o, 2);
  o.stop_after = -1;
  o.resume = true;
  o.accumulate = 2;
  const FlowTrainResult resumed = train_flow(cfg, data, o);
  CHECK(resumed.steps == 6);
  CHECK(same_bits(params_of(*ref.model), params_of(*resumed.model)));
  fs::remove_all(full.run_dir);
  fs::remove_all(o.run_dir);
  set_num_threads(2);
}

TEST_CASE("train_flow: a batch that does not split into ranks x micro-batches is refused with the numbers") {
  FlowRunOptions o = quiet(temp_dir("bad"));
  o.accumulate = 3;
  CHECK_THROWS_WITH_AS(train_flow(toy_flow_config(4), toy_flow_data(), o), doctest::Contains("the batch of 8 rows does not split"),
                       std::invalid_argument);
  fs::remove_all(o.run_dir);
}
