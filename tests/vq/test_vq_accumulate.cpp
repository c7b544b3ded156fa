// Data-parallel tokenizer training without MPI (issue #10): `--accumulate N` in one process
// against N ranks that are threads of this process (nn/distributed.h ThreadCommunicator, the
// same trainer path as MPI ranks): bit-identical checkpoints, resume with a different rank
// count, the single-shard path untouched, the quantizer updated once per step from the global
// batch, and a clear error for a batch that does not split. The mpirun runs of the real binary
// are the "dist: mpirun ..." ctest entries (dist/CMakeLists.txt).
#include <doctest/doctest.h>

#include <unistd.h>

#include <cmath>
#include <cstring>
#include <filesystem>
#include <string>
#include <thread>
#include <vector>

#include "core/parallel.h"
#include "core/rng.h"
#include "nn/checkpoint.h"
#include "nn/distributed.h"
#include "tests/support/thread_ranks.h"
#include "tests/support/tiny_vq.h"
#include "vq/config.h"
#include "vq/trainer.h"

using namespace mf;
using namespace mf::vq;
namespace fs = std::filesystem;

namespace {

std::string temp_dir(const std::string& name) { return test::fresh_temp_dir("mf_vq_accum_test", name); }

// nb_code 16 with 4 windows x 2 latent frames = 8 rows < 16: the codebook initialisation tiles
// with noise (draws from the quantizer stream) and dead codes are reset every step.
VqTrainData tiny_data() {
  VqTrainData d;
  d.train = Tensor::empty({20, 6, 8});
  Rng r(9);
  for (int64_t i = 0; i < d.train.numel(); ++i) d.train.data()[i] = std::cos(0.4f * float(i % 8)) + 0.3f * r.uniform(-1.0f, 1.0f);
  d.position_offset = 0;
  d.position_count = 3;
  d.position_std = {0.5, 0.5, 0.5};
  return d;
}

// Parameters and buffers (codebook, EMA statistics) of a model, flattened.
std::vector<float> state_of(const VqVae& m) {
  std::vector<float> v;
  for (const Tensor& p : m.parameters()) v.insert(v.end(), p.data(), p.data() + p.numel());
  for (const NamedTensor& b : m.named_buffers()) v.insert(v.end(), b.tensor.data(), b.tensor.data() + b.tensor.numel());
  return v;
}

using test::same_bits;

VqRunOptions quiet(const std::string& dir) {
  VqRunOptions o;
  o.progress_out = nullptr;
  o.evaluate = false;
  o.identity = {{"character", "test"}};
  o.run_dir = dir;
  return o;
}

// `ranks` thread ranks train together; returns rank 0's result (the others' models are checked
// equal to it).
VqTrainResult train_on_thread_ranks(const VqConfig& cfg, const VqTrainData& data, VqRunOptions o, int ranks) {
  std::vector<VqTrainResult> res = test::run_on_thread_ranks<VqTrainResult>(
      ranks, o, [&](const VqRunOptions& mine) { return train_vq(cfg, data, mine); });
  for (int r = 1; r < ranks; ++r) CHECK(same_bits(state_of(*res[0].model), state_of(*res[r].model)));
  return res[0];
}

}  // namespace

TEST_CASE("train_vq --accumulate 2 equals 2 thread ranks bit for bit and differs from the plain step") {
  set_num_threads(1);
  const VqConfig cfg = test::tiny_vq_config(5);
  const VqTrainData data = tiny_data();

  VqRunOptions o = quiet(temp_dir("acc2"));
  o.accumulate = 2;
  const VqTrainResult acc = train_vq(cfg, data, o);
  REQUIRE(acc.steps == 5);
  CHECK(acc.model->quantizer->initialised());

  const std::string ranks_dir = temp_dir("ranks2");
  const VqTrainResult ranks = train_on_thread_ranks(cfg, data, quiet(ranks_dir), 2);
  CHECK(same_bits(state_of(*acc.model), state_of(*ranks.model)));
  CHECK(acc.last_loss == ranks.last_loss);
  CHECK(acc.last_perplexity == ranks.last_perplexity);
  // only rank 0 wrote, and its checkpoint holds the shared state
  const Checkpoint ck = load_checkpoint((fs::path(ranks_dir) / "checkpoints" / "latest.mfckpt").string());
  CHECK(ck.step == 5);

  // the plain step (one shard) is another computation: the shards' mean of means is not the
  // batch mean in float, so the parameters differ (while both trained)
  VqRunOptions p = quiet(temp_dir("plain"));
  const VqTrainResult plain = train_vq(cfg, data, p);
  CHECK_FALSE(same_bits(state_of(*plain.model), state_of(*acc.model)));
  CHECK(std::isfinite(plain.last_loss));
  for (const auto& d : {o.run_dir, ranks_dir, p.run_dir}) fs::remove_all(d);
  set_num_threads(2);
}

TEST_CASE("train_vq: the quantizer is updated once per step from the global batch under --accumulate") {
  // With 4 shards of one window each, the EMA statistics after step 1 must be those of one
  // update over all 4 windows' rows: code_count sums to mu * K + (1 - mu) * rows.
  set_num_threads(1);
  const VqConfig cfg = test::tiny_vq_config(1);
  VqRunOptions o = quiet(temp_dir("global"));
  o.accumulate = 4;
  const VqTrainResult r = train_vq(cfg, tiny_data(), o);
  const Tensor& cnt = r.model->quantizer->code_count;
  double total = 0;
  for (int64_t k = 0; k < cnt.numel(); ++k) total += cnt.data()[k];
  const double mu = cfg.train.ema_mu, rows = 4 * 2;  // batch 4 x T' = 8 / 4
  CHECK(total == doctest::Approx(mu * 16 + (1 - mu) * rows).epsilon(1e-5));
  fs::remove_all(o.run_dir);
  set_num_threads(2);
}

TEST_CASE("train_vq: 2 thread ranks stopped at step 3 resume as 1 process with --accumulate 2 bit-identically") {
  set_num_threads(1);
  const VqConfig cfg = test::tiny_vq_config(6);
  const VqTrainData data = tiny_data();
  VqRunOptions full = quiet(temp_dir("full"));
  full.accumulate = 2;
  const VqTrainResult ref = train_vq(cfg, data, full);

  VqRunOptions o = quiet(temp_dir("switch"));
  o.stop_after = 3;
  train_on_thread_ranks(cfg, data, o, 2);
  o.stop_after = -1;
  o.resume = true;
  o.accumulate = 2;
  const VqTrainResult resumed = train_vq(cfg, data, o);
  CHECK(resumed.steps == 6);
  CHECK(same_bits(state_of(*ref.model), state_of(*resumed.model)));
  fs::remove_all(full.run_dir);
  fs::remove_all(o.run_dir);
  set_num_threads(2);
}

TEST_CASE("train_vq: a batch that does not split into ranks x micro-batches is refused with the numbers") {
  VqRunOptions o = quiet(temp_dir("bad"));
  o.accumulate = 3;
  CHECK_THROWS_WITH_AS(train_vq(test::tiny_vq_config(1), tiny_data(), o), doctest::Contains("does not split into 1 ranks x 3"),
                       std::invalid_argument);
  fs::remove_all(o.run_dir);
}

TEST_CASE("ThreadCommunicator: allreduce adds in rank order and a missing rank times out with its number") {
  // (1e8 + -1e8) + 1 = 1 in float; any other order gives 0
  const float values[3] = {1e8f, -1e8f, 1.0f};
  ThreadGroup group(3);
  std::vector<float> got(3, -1.0f);
  std::vector<std::thread> threads;
  for (int r = 1; r < 3; ++r)
    threads.emplace_back([&, r] {
      ThreadCommunicator c(group, r);
      float v[1] = {values[r]};
      c.allreduce_sum(v, 1);
      got[r] = v[0];
    });
  ThreadCommunicator c0(group, 0);
  float v[1] = {values[0]};
  c0.allreduce_sum(v, 1);
  got[0] = v[0];
  for (auto& t : threads) t.join();
  for (int r = 0; r < 3; ++r) CHECK(got[r] == 1.0f);
  // ranks 1 and 2 never come to the next collective: rank 0 names the first of them
  c0.timeout_seconds = 0.2;
  c0.set_step(7);
  CHECK_THROWS_WITH_AS(c0.allreduce_sum(v, 1), doctest::Contains("rank 0: no reply from rank 1 within"),
                       std::runtime_error);
}
