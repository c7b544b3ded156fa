// train.precision for the flow (core/precision.h): the config field, and a bf16 run of the toy
// flow (OT coupling, dropout, the feature loss): bit-identical at 1 and 2 threads, different from
// the fp32 run, recorded in the checkpoint, and a resume in the other precision refused. The run skips with a message without AVX512_BF16.
#include <doctest/doctest.h>

#include <filesystem>
#include <string>
#include <vector>

#include "core/kernels/gemm.h"
#include "core/parallel.h"
#include "core/precision.h"
#include "flow/config.h"
#include "flow/train_flow.h"
#include "flow/trainer.h"
#include "nn/checkpoint.h"
#include "tests/support/restore_guards.h"
#include "tests/support/thread_ranks.h"
#include "tests/support/toy_flow.h"

using namespace mf;
using namespace mf::flow;
namespace fs = std::filesystem;

namespace {

std::vector<float> params_of(const FlowModel& m) {
  std::vector<float> v;
  for (const Tensor& p : m.parameters()) v.insert(v.end(), p.data(), p.data() + p.numel());
  return v;
}

FlowTrainResult run(const std::string& precision, const std::string& dir, bool resume = false) {
  FlowConfig cfg = test::toy_flow_config(6);
  cfg.train.precision = precision;
  FlowRunOptions o;
  o.progress_out = nullptr;
  o.run_dir = dir;
  o.resume = resume;
  return train_flow(cfg, test::toy_flow_data(), o);
}

}  // namespace

TEST_CASE("flow config: train.precision is fp32 by default, bf16 when asked, anything else throws") {
  const FlowConfig plain = test::toy_flow_config(6);
  CHECK(plain.train.precision == "fp32");
  CHECK_FALSE(plain.train.to_json().contains("precision"));
  nlohmann::json j = {{"name", "p"}, {"train", {{"precision", "bf16"}}}};
  CHECK(parse_flow_config(j, "p.json").train.to_json().at("precision") == "bf16");
  j["train"]["precision"] = "half";
  CHECK_THROWS_WITH_AS(parse_flow_config(j, "p.json"), doctest::Contains("train field 'precision'"),
                       std::invalid_argument);
}

TEST_CASE("train_flow in bf16: same bits at 1 and 2 threads, not the fp32 run, recorded, not resumable in fp32") {
  if (!bf16_gemm_available()) {
    MESSAGE("skipped: no AVX512_BF16 on this CPU (or kernel set below avx512)");
    return;
  }
  test::ThreadRestore tr;
  const std::string d32 = test::fresh_temp_dir("mf_flow_bf16", "fp32"), d1 = test::fresh_temp_dir("mf_flow_bf16", "t1"),
                    d2 = test::fresh_temp_dir("mf_flow_bf16", "t2");
  set_num_threads(1);
  const FlowTrainResult fp32 = run("fp32", d32);
  const FlowTrainResult one = run("bf16", d1);
  CHECK(layer_precision() == Precision::Fp32);
  set_num_threads(2);
  const FlowTrainResult two = run("bf16", d2);
  CHECK(test::same_bits(params_of(*one.model), params_of(*two.model)));
  CHECK(one.last.loss == two.last.loss);
  CHECK_FALSE(test::same_bits(params_of(*one.model), params_of(*fp32.model)));
  const Checkpoint ck = load_checkpoint((fs::path(d1) / "checkpoints" / "latest.mfckpt").string());
  CHECK(ck.config.at("train").at("precision") == "bf16");
  CHECK_THROWS_WITH_AS(run("fp32", d1, true), doctest::Contains("field 'train.precision' is \"bf16\""), CheckpointError);
  CHECK_THROWS_WITH_AS(run("bf16", d32, true), doctest::Contains("precision"), CheckpointError);
  for (const auto& d : {d32, d1, d2}) fs::remove_all(d);
}
