// Real kills (issue #18), shared by the tokenizer and flow suites: a training run in a forked
// child is SIGKILLed at random moments (seeded), resumed, killed again, and finally run to the
// end. After every kill the run's latest checkpoint, if there is one, must load (never a corrupt
// file), and the final checkpoint must be byte-identical to the one of an uninterrupted run.
// Training happens only in children: the test process never starts OpenMP, so no child inherits
// a thread pool.
#pragma once
#include <doctest/doctest.h>
#include <signal.h>
#include <sys/wait.h>
#include <unistd.h>

#include <chrono>
#include <filesystem>
#include <fstream>
#include <functional>
#include <iterator>
#include <string>
#include <thread>

#include "core/rng.h"
#include "nn/checkpoint.h"

namespace mf::test {

struct RealKillStats {
  int kills = 0;                  // children killed before they finished
  int kills_with_checkpoint = 0;  // ... of which left a checkpoint to load
  double run_seconds = 0;         // the uninterrupted run's wall time
};

namespace detail {

// Forks a child that runs train(run_dir) and exits 0 (3 when it throws).
inline pid_t start_training_child(const std::function<void(const std::string&)>& train, const std::string& run_dir) {
  const pid_t pid = ::fork();
  REQUIRE(pid >= 0);
  if (pid == 0) {
    try {
      train(run_dir);
    } catch (...) {
      _exit(3);
    }
    _exit(0);
  }
  return pid;
}

// Waits for `pid`; true when it exited 0, false when SIGKILL ended it.
inline bool child_finished(pid_t pid) {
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

inline std::string file_bytes(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  return std::string(std::istreambuf_iterator<char>(in), std::istreambuf_iterator<char>());
}

}  // namespace detail

// `train(run_dir)` trains into run_dir, resuming from its latest checkpoint when there is one.
// Runs it once uninterrupted into root/ref, then for each seed into root/run<seed>: up to
// `attempts` children killed after uniform(0, 0.9) x the uninterrupted run's wall time, then one
// run to the end; checks as in the header comment. `latest` is the checkpoint path below a run dir.
inline RealKillStats check_real_kills(const std::function<void(const std::string&)>& train, const std::string& root,
                                      const std::string& latest, int seeds = 4, int attempts = 4) {
  namespace fs = std::filesystem;
  RealKillStats st;
  const std::string ref = (fs::path(root) / "ref").string();
  const auto t0 = std::chrono::steady_clock::now();
  REQUIRE(detail::child_finished(detail::start_training_child(train, ref)));
  st.run_seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  const std::string want = detail::file_bytes((fs::path(ref) / latest).string());
  REQUIRE(!want.empty());
  for (int seed = 1; seed <= seeds; ++seed) {
    CAPTURE(seed);
    const std::string run = (fs::path(root) / ("run" + std::to_string(seed))).string();
    const std::string ckpt = (fs::path(run) / latest).string();
    Rng rng(static_cast<uint64_t>(seed));
    for (int attempt = 0; attempt < attempts; ++attempt) {
      const pid_t pid = detail::start_training_child(train, run);
      std::this_thread::sleep_for(std::chrono::duration<double>(rng.uniform(0.0, 0.9) * st.run_seconds));
      ::kill(pid, SIGKILL);
      if (detail::child_finished(pid)) break;  // it was faster than the kill
      ++st.kills;
      if (fs::exists(ckpt)) {  // never a corrupt file, whatever the kill interrupted
        ++st.kills_with_checkpoint;
        CHECK_NOTHROW(load_checkpoint(ckpt));
      }
    }
    REQUIRE(detail::child_finished(detail::start_training_child(train, run)));
    CHECK(detail::file_bytes(ckpt) == want);
  }
  MESSAGE(st.kills << " kills, " << st.kills_with_checkpoint << " with a checkpoint on disk; run " << st.run_seconds
                   << " s");
  CHECK(st.kills > 0);  // the test killed something
  return st;
}

}  // namespace mf::test
