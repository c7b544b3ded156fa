// The resume check both flow trainers' suites run (tests/flow/test_toy_pair.cpp on the discrete
// flow, test_continuous.cpp on the continuous-latent one): at 1 and 2 threads, cfg trained without
// a stop into full_dir and, into resumed_dir, stopped (checkpointed) after step 4 then resumed to
// the end. The resumed run must end at cfg's iteration count with the uninterrupted run's
// parameters byte for byte, and both thread counts must give the same parameters.
#pragma once
#include <doctest/doctest.h>

#include <cstring>
#include <filesystem>
#include <string>
#include <vector>

#include "core/parallel.h"
#include "flow/train_flow.h"

namespace mf::test {

// params_of(const flow::FlowTrainResult&) -> std::vector<float>, the trained parameters;
// more(full, full_dir, resumed_dir) is the test's own checks, run before both folders are removed.
template <class ParamsOf, class More>
void check_resume_bit_identical(const flow::FlowConfig& cfg, const flow::FlowTrainData& data, const std::string& full_dir,
                                const std::string& resumed_dir, ParamsOf params_of, More more) {
  namespace fs = std::filesystem;
  std::vector<float> ref;
  for (int threads : {1, 2}) {
    set_num_threads(threads);
    flow::FlowRunOptions o;
    o.progress_out = nullptr;
    o.run_dir = full_dir;
    const flow::FlowTrainResult full = flow::train_flow(cfg, data, o);
    o.run_dir = resumed_dir;
    o.stop_after = 4;
    flow::train_flow(cfg, data, o);
    o.stop_after = -1;
    o.resume = true;
    const flow::FlowTrainResult resumed = flow::train_flow(cfg, data, o);
    CHECK(resumed.steps == cfg.train.iterations);
    const std::vector<float> pf = params_of(full), pr = params_of(resumed);
    REQUIRE(pf.size() == pr.size());
    CHECK(std::memcmp(pf.data(), pr.data(), pf.size() * sizeof(float)) == 0);
    if (ref.empty()) ref = pf;
    else CHECK(std::memcmp(ref.data(), pf.data(), pf.size() * sizeof(float)) == 0);
    CHECK(fs::exists(fs::path(resumed_dir) / "log.csv"));
    more(full, full_dir, resumed_dir);
    fs::remove_all(full_dir);
    fs::remove_all(resumed_dir);
  }
  set_num_threads(2);
}

}  // namespace mf::test
