// What `moreflow eval-vq` (cli/cmd_eval_vq.cpp) relies on: a tokenizer loaded back from its run
// directory (load_tokenizer, the latest checkpoint) and measured with evaluate_vq on held-out
// windows gives the figures train_vq reported at the end of training: same codes, same MPJPE,
// same perplexity. So a held-out figure re-measured later from the run directory is the one the
// run had. Also: evaluate_vq's batching does not change the result, and the measurement does
// depend on the windows (other windows, other figures).
#include <doctest/doctest.h>

#include <unistd.h>

#include <cmath>
#include <filesystem>
#include <string>

#include "core/rng.h"
#include "vq/config.h"
#include "vq/load_tokenizer.h"
#include "vq/trainer.h"

using namespace mf;
using namespace mf::vq;
namespace fs = std::filesystem;

namespace {

VqConfig tiny_eval_config() {
  nlohmann::json j = {
      {"name", "tiny"},
      {"arch", {{"nb_code", 16}, {"code_dim", 4}, {"width", 8}, {"depth", 2}, {"down_t", 2}, {"stride_t", 2}}},
      {"train",
       {{"batch", 4}, {"iterations", 6}, {"window", 8}, {"lr", 1e-3}, {"warmup", 2}, {"milestones", {4}},
        {"log_every", 1}, {"checkpoint_every", 3}, {"seed", 11}}}};
  VqConfig c = parse_vq_config(j, "test", "tiny");
  c.arch.input_dim = 6;
  return c;
}

Tensor noisy_cosines(int64_t n, uint64_t seed) {  // [n, 6, 8]
  Tensor t = Tensor::empty({n, 6, 8});
  Rng r(seed);
  for (int64_t i = 0; i < t.numel(); ++i) t.data()[i] = std::cos(0.4f * float(i % 8)) + 0.3f * r.uniform(-1.0f, 1.0f);
  return t;
}

}  // namespace

TEST_CASE("eval-vq recipe: a tokenizer loaded from its run directory reproduces the held-out figures of train_vq") {
  const VqConfig cfg = tiny_eval_config();
  VqTrainData data;
  data.train = noisy_cosines(24, 3);
  data.eval = noisy_cosines(7, 4);
  data.position_offset = 0;
  data.position_count = 3;
  data.position_std = {0.5, 0.25, 2.0};
  VqRunOptions o;
  o.progress_out = nullptr;
  o.identity = {{"character", "test"}};
  o.run_dir = (fs::temp_directory_path() / ("mf_eval_vq_test_" + std::to_string(::getpid()))).string();
  fs::remove_all(o.run_dir);
  const VqTrainResult trained = train_vq(cfg, data, o);
  REQUIRE(trained.eval.held_out);
  REQUIRE(trained.eval.windows == 7);

  const LoadedTokenizer tok = load_tokenizer(o.run_dir);
  CHECK(tok.step == 6);
  CHECK(tok.config.at("identity").at("character") == "test");
  CHECK(tok.config.at("train").at("window") == 8);
  const VqEvalResult again = evaluate_vq(*tok.model, data.eval, data);
  CHECK(again.windows == trained.eval.windows);
  CHECK(again.codes_used == trained.eval.codes_used);
  CHECK(again.mpjpe_mm == doctest::Approx(trained.eval.mpjpe_mm).epsilon(1e-9));
  CHECK(again.recon_loss == doctest::Approx(trained.eval.recon_loss).epsilon(1e-9));
  CHECK(again.perplexity == doctest::Approx(trained.eval.perplexity).epsilon(1e-12));
  CHECK(again.mpjpe_mm > 0);

  // batches of 2 (the last one partial) measure the same
  const VqEvalResult batched = evaluate_vq(*tok.model, data.eval, data, 2);
  CHECK(batched.codes_used == again.codes_used);
  CHECK(batched.mpjpe_mm == doctest::Approx(again.mpjpe_mm).epsilon(1e-9));
  CHECK(batched.perplexity == doctest::Approx(again.perplexity).epsilon(1e-12));

  // other windows give another error: the figure is a measurement of the windows given
  const VqEvalResult other = evaluate_vq(*tok.model, noisy_cosines(7, 99), data);
  CHECK(other.mpjpe_mm != again.mpjpe_mm);
  fs::remove_all(o.run_dir);
}
