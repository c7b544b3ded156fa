// Real kills (issue #18): a tokenizer training run in a child process is SIGKILLed at random
// moments (several seeds; checkpoints every step, so many kills land inside a checkpoint write),
// resumed, killed again, and finally run to the end. After every kill the run's latest checkpoint,
// if there is one, must load (never a corrupt file), and the final checkpoint must be byte-
// identical to the one of an uninterrupted run. Training happens only in forked children (the
// test process itself never starts OpenMP, so the children inherit no thread pool).
#include <doctest/doctest.h>

#include <signal.h>
#include <sys/wait.h>
#include <unistd.h>

#include <chrono>
#include <cmath>
#include <filesystem>
#include <fstream>
#include <iterator>
#include <string>
#include <thread>

#include "core/rng.h"
#include "nn/checkpoint.h"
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

// Forks a child that trains (resuming from run_dir's latest checkpoint when there is one) and
// exits 0 when done.
pid_t start_training(const std::string& run_dir) {
  const pid_t pid = ::fork();
  REQUIRE(pid >= 0);
  if (pid == 0) {
    try {
      VqRunOptions o;
      o.progress_out = nullptr;
      o.evaluate = false;
      o.identity = {{"character", "test"}};
      o.run_dir = run_dir;
      o.resume = true;  // a fresh start when there is no checkpoint yet
      train_vq(kill_test_config(), kill_test_data(), o);
    } catch (...) {
      _exit(3);
    }
    _exit(0);
  }
  return pid;
}

// Waits for `pid`; true when it exited 0 (false: killed or failed).
bool finished(pid_t pid) {
  int status = 0;
  REQUIRE(::waitpid(pid, &status, 0) == pid);
  if (WIFEXITED(status)) {
    REQUIRE(WEXITSTATUS(status) == 0);  // 3: the training threw
    return true;
  }
  REQUIRE(WIFSIGNALED(status));
  CHECK(WTERMSIG(status) == SIGKILL);
  return false;
}

std::string bytes_of(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  return std::string(std::istreambuf_iterator<char>(in), std::istreambuf_iterator<char>());
}

std::string latest(const std::string& run_dir) { return (fs::path(run_dir) / "checkpoints" / "latest.mfckpt").string(); }

}  // namespace

TEST_CASE("kill: SIGKILL at random moments, resume, the final checkpoint equals an uninterrupted run's") {
  mf::test::ScopedTempDir dir("mf_vq_kill", "t");
  const std::string ref = (dir.path / "ref").string();
  const auto t0 = std::chrono::steady_clock::now();
  REQUIRE(finished(start_training(ref)));
  const double run_seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  const std::string want = bytes_of(latest(ref));
  REQUIRE(!want.empty());
  CHECK(load_checkpoint(latest(ref)).step == 60);

  int kills = 0, kills_with_checkpoint = 0;
  for (uint64_t seed = 1; seed <= 4; ++seed) {
    CAPTURE(seed);
    const std::string run = (dir.path / ("run" + std::to_string(seed))).string();
    Rng rng(seed);
    for (int attempt = 0; attempt < 4; ++attempt) {
      const pid_t pid = start_training(run);
      // a moment within the part of a run still to do (the first kills land early, the later
      // ones anywhere): up to 90 % of an uninterrupted run's wall time
      const double delay = rng.uniform(0.0, 0.9) * run_seconds;
      std::this_thread::sleep_for(std::chrono::duration<double>(delay));
      ::kill(pid, SIGKILL);
      if (finished(pid)) break;  // it was faster than the kill
      ++kills;
      // Never a corrupt file: whatever the kill interrupted, the latest checkpoint loads.
      if (fs::exists(latest(run))) {
        ++kills_with_checkpoint;
        CHECK_NOTHROW(load_checkpoint(latest(run)));
      }
    }
    REQUIRE(finished(start_training(run)));
    CHECK(bytes_of(latest(run)) == want);
  }
  MESSAGE(kills << " kills, " << kills_with_checkpoint << " with a checkpoint on disk; run " << run_seconds << " s");
  CHECK(kills > 0);  // the test killed something
}
