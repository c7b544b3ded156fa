// train.precision for the tokenizer (core/precision.h): the config field (read, validated,
// written only when bf16, recorded in the checkpoint), and a bf16 training run: bit-identical at
// 1 and 2 threads, different from the fp32 run (its conv1d GEMMs really take bf16 operands), the
// layer precision restored afterwards, and a bf16 run not resumable as fp32. The runs skip with a
// message on a CPU without AVX512_BF16.
#include <doctest/doctest.h>

#include <cstring>
#include <filesystem>
#include <string>
#include <vector>

#include "core/kernels/gemm.h"
#include "core/parallel.h"
#include "core/precision.h"
#include "nn/checkpoint.h"
#include "tests/support/restore_guards.h"
#include "tests/support/thread_ranks.h"
#include "tests/support/tiny_vq.h"
#include "vq/config.h"
#include "vq/trainer.h"

using namespace mf;
using namespace mf::vq;
namespace fs = std::filesystem;

namespace {

std::vector<float> params_of(const VqVae& m) {
  std::vector<float> v;
  for (const Tensor& p : m.parameters()) v.insert(v.end(), p.data(), p.data() + p.numel());
  return v;
}

VqConfig tiny_with_precision(const std::string& precision) {
  VqConfig c = test::tiny_vq_config(6);
  c.train.precision = precision;
  return c;
}

VqTrainResult run(const VqConfig& cfg, const std::string& dir, bool resume = false) {
  VqRunOptions o;
  o.progress_out = nullptr;
  o.identity = {{"character", "test"}};
  o.run_dir = dir;
  o.resume = resume;
  return train_vq(cfg, test::tiny_vq_data(), o);
}

}  // namespace

TEST_CASE("vq config: train.precision is fp32 by default, bf16 when asked, anything else throws") {
  const VqConfig plain = test::tiny_vq_config(6);
  CHECK(plain.train.precision == "fp32");
  CHECK_FALSE(plain.train.to_json().contains("precision"));  // fp32 runs write the config they always wrote
  nlohmann::json j = {{"name", "p"}, {"train", {{"precision", "bf16"}}}};
  const VqConfig bf = parse_vq_config(j, "human", "p.json");
  CHECK(bf.train.precision == "bf16");
  CHECK(bf.train.to_json().at("precision") == "bf16");
  j["train"]["precision"] = "fp16";
  CHECK_THROWS_WITH_AS(parse_vq_config(j, "human", "p.json"),
                       doctest::Contains("p.json: train.precision: unknown precision 'fp16' (expected fp32 or bf16)"),
                       std::invalid_argument);
}

TEST_CASE("train_vq in bf16: same bits at 1 and 2 threads, not the fp32 run, recorded, not resumable as fp32") {
  if (!bf16_gemm_available()) {
    MESSAGE("skipped: no AVX512_BF16 on this CPU (or kernel set below avx512)");
    return;
  }
  test::ThreadRestore tr;
  const std::string d32 = test::fresh_temp_dir("mf_vq_bf16", "fp32"), d1 = test::fresh_temp_dir("mf_vq_bf16", "t1"),
                    d2 = test::fresh_temp_dir("mf_vq_bf16", "t2");
  set_num_threads(1);
  const VqTrainResult fp32 = run(tiny_with_precision("fp32"), d32);
  const VqTrainResult one = run(tiny_with_precision("bf16"), d1);
  CHECK(layer_precision() == Precision::Fp32);  // the run's scope ended with it
  set_num_threads(2);
  const VqTrainResult two = run(tiny_with_precision("bf16"), d2);
  CHECK(test::same_bits(params_of(*one.model), params_of(*two.model)));
  CHECK(one.eval.mpjpe_mm == two.eval.mpjpe_mm);
  CHECK_FALSE(test::same_bits(params_of(*one.model), params_of(*fp32.model)));
  CHECK(one.eval.mpjpe_mm > 0);
  // The checkpoint's config records the precision; resuming it as an fp32 run is refused.
  const Checkpoint ck = load_checkpoint((fs::path(d1) / "checkpoints" / "latest.mfckpt").string());
  CHECK(ck.config.at("train").at("precision") == "bf16");
  CHECK_THROWS_WITH_AS(run(tiny_with_precision("fp32"), d1, true), doctest::Contains("field 'train.precision' is \"bf16\""),
                       CheckpointError);
  CHECK_THROWS_WITH_AS(run(tiny_with_precision("bf16"), d32, true), doctest::Contains("precision"), CheckpointError);
  for (const auto& d : {d32, d1, d2}) fs::remove_all(d);
}
