// Test helpers for the data-parallel trainers: N ranks that are threads of this process
// (nn/distributed.h ThreadGroup / ThreadCommunicator, the same trainer path as MPI ranks), and
// the bit-for-bit comparisons the rank tests make.
#pragma once
#include <doctest/doctest.h>

#include <unistd.h>

#include <cstring>
#include <exception>
#include <filesystem>
#include <string>
#include <thread>
#include <vector>

#include "nn/distributed.h"

namespace mf::test {

// A fresh (removed) directory under the system temp dir, unique per test process.
inline std::string fresh_temp_dir(const std::string& prefix, const std::string& name) {
  namespace fs = std::filesystem;
  fs::path p = fs::temp_directory_path() / (prefix + "_" + name + "_" + std::to_string(::getpid()));
  fs::remove_all(p);
  return p.string();
}

inline bool same_bits(const std::vector<float>& a, const std::vector<float>& b) {
  return a.size() == b.size() && std::memcmp(a.data(), b.data(), a.size() * sizeof(float)) == 0;
}

// Runs train(options with .comm set to rank r's communicator) on `ranks` threads at once and
// returns every rank's result; REQUIREs that no rank threw (naming the rank and the message).
template <class Result, class Options, class Train>
std::vector<Result> run_on_thread_ranks(int ranks, const Options& options, Train train) {
  ThreadGroup group(ranks);
  std::vector<Result> results(ranks);
  std::vector<std::string> errors(ranks);
  std::vector<std::thread> threads;
  for (int r = 0; r < ranks; ++r)
    threads.emplace_back([&, r] {
      try {
        ThreadCommunicator comm(group, r);
        comm.timeout_seconds = 60;
        Options mine = options;
        mine.comm = &comm;
        results[r] = train(mine);
      } catch (const std::exception& e) {
        errors[r] = e.what();
      }
    });
  for (auto& t : threads) t.join();
  for (int r = 0; r < ranks; ++r) REQUIRE_MESSAGE(errors[r].empty(), "rank " << r << ": " << errors[r]);
  return results;
}

}  // namespace mf::test
