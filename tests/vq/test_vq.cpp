// Tokenizer tests: the VQ-VAE against a PyTorch implementation of T2M-GPT's layout (forward,
// quantizer update and every gradient; tests/fixtures/gen_vq.py), the EMA-reset quantizer on a
// hand-computed 3-code example, dead-code reset and codebook initialisation, the nearest-code
// kernel against its reference, configs, exact --resume (1 and 2 threads) and NaN reporting.
#include <doctest/doctest.h>

#include <cmath>
#include <cstring>
#include <unistd.h>
#include <filesystem>
#include <string>

#include "core/autograd.h"
#include "core/ops/reduce.h"
#include "core/parallel.h"
#include "core/rng.h"
#include "nn/checkpoint.h"
#include "tests/support/check.h"
#include "tests/support/fixture.h"
#include "tests/support/restore_guards.h"
#include "tests/support/tiny_vq.h"
#include "vq/config.h"
#include "vq/load_tokenizer.h"
#include "vq/model.h"
#include "vq/trainer.h"

using namespace mf;
using namespace mf::vq;
namespace fs = std::filesystem;

namespace {

std::string temp_dir(const std::string& name) {
  fs::path p = fs::temp_directory_path() / ("mf_vq_test_" + name + "_" + std::to_string(::getpid()));
  fs::remove_all(p);
  return p.string();
}

}  // namespace

TEST_CASE("vq model matches the PyTorch T2M-GPT layout: forward, EMA update, gradients") {
  mf::test::Fixture fx("vq.mfx");
  const auto& cfg = fx["config"].data;
  VqArch arch;
  arch.input_dim = int64_t(cfg[0]);
  arch.nb_code = int64_t(cfg[1]);
  arch.code_dim = int64_t(cfg[2]);
  arch.width = int64_t(cfg[3]);
  arch.depth = int64_t(cfg[4]);
  arch.down_t = int64_t(cfg[5]);
  arch.stride_t = int64_t(cfg[6]);
  arch.dilation_growth = int64_t(cfg[7]);
  VqTrainOptions o;
  o.ema_mu = cfg[10];
  o.commit_beta = cfg[11];
  o.position_loss_weight = cfg[12];
  const int64_t pos_off = int64_t(cfg[13]), pos_cnt = int64_t(cfg[14]);

  VqVae model(arch, 7);
  model.quantizer->mu = o.ema_mu;
  int copied = 0;
  for (auto& np : model.named_parameters()) {
    REQUIRE_MESSAGE(fx.has("param." + np.name), "fixture lacks parameter " << np.name);
    np.tensor.copy_from_(fx["param." + np.name].as_float());
    ++copied;
  }
  // every conv has weight and bias: 2 input convs + down_t (1 + 2 depth) + down_t (2 depth + 1) + 3
  CHECK(copied == 2 * int(2 + arch.down_t * (2 + 4 * arch.depth) + 3));
  model.quantizer->codebook.copy_from_(fx["codebook0"].as_float());
  model.quantizer->code_sum.copy_from_(fx["code_sum0"].as_float());
  model.quantizer->code_count.copy_from_(fx["code_count0"].as_float());
  model.quantizer->initialised_.fill_(1.0f);
  model.train();

  Tensor x = fx["x"].as_float();
  x.set_requires_grad(true);
  VqForward fwd = model.forward_vq(x);
  // forward: 1e-4 relative (float32 against float64), a small absolute floor for values near 0
  CHECK_ALLCLOSE(fwd.latent, fx["z"].as_float(), 1e-5, 1e-4);
  {
    const auto& codes = fx["codes"].data;
    REQUIRE(int64_t(codes.size()) == fwd.q.codes.numel());
    int wrong = 0;
    for (size_t i = 0; i < codes.size(); ++i) wrong += fwd.q.codes.data()[i] != int32_t(codes[i]);
    CHECK(wrong == 0);
  }
  CHECK_ALLCLOSE(fwd.reconstruction, fx["recon"].as_float(), 1e-5, 1e-4);
  VqLoss loss = vq_loss(fwd, x, o, pos_off, pos_cnt);
  // relative 1e-4 (doctest's Approx adds 1 to its scale, too loose for values far below 1)
  CHECK(std::fabs(loss.commit / fx["commit"].data[0] - 1.0) < 1e-4);
  CHECK(std::fabs(loss.total.item() / fx["loss"].data[0] - 1.0) < 1e-4);
  // the quantizer's EMA-reset update (code 3 starts at count 0.5: reset unless it gets rows)
  CHECK_ALLCLOSE(model.quantizer->code_count, fx["code_count1"].as_float(), 1e-6, 1e-5);
  CHECK_ALLCLOSE(model.quantizer->code_sum, fx["code_sum1"].as_float(), 1e-6, 1e-4);
  CHECK_ALLCLOSE(model.quantizer->codebook, fx["codebook1"].as_float(), 1e-6, 1e-4);

  backward(loss.total);
  // backward: 1e-4 relative plus an absolute floor of 1e-4 of the largest gradient of the tensor
  for (auto& np : model.named_parameters()) {
    Tensor ref = fx["grad." + np.name].as_float();
    double mx = 0;
    for (int64_t i = 0; i < ref.numel(); ++i) mx = std::max(mx, double(std::fabs(ref.data()[i])));
    INFO("gradient of " << np.name);
    REQUIRE(np.tensor.grad().defined());
    CHECK_ALLCLOSE(np.tensor.grad(), ref, 1e-4 * mx + 1e-9, 1e-4);
  }
  Tensor gx = fx["grad.x"].as_float();
  double mx = 0;
  for (int64_t i = 0; i < gx.numel(); ++i) mx = std::max(mx, double(std::fabs(gx.data()[i])));
  CHECK_ALLCLOSE(x.grad(), gx, 1e-4 * mx + 1e-9, 1e-4);
}

TEST_CASE("ema_reset_update matches a hand-computed 3-code example (and the module does the same)") {
  // K = 3 codes in 2-D: e0 = (0,0), e1 = (10,0), e2 = (0,10), sums = codes, counts 1, mu = 0.5.
  // rows: (1,0), (0,1) -> code 0; (9,1), (12,0) -> code 1; none -> code 2.
  // counts: 0.5*1 + 0.5*2 = 1.5, 1.5, 0.5 (< 1: code 2 is reset to code_rand[2] = row 2 = (9,1))
  // sums: e0: 0.5*(0,0) + 0.5*(1,1) = (0.5,0.5) -> (1/3,1/3); e1: 0.5*(10,0) + 0.5*(21,1) = (15.5,0.5)
  //       -> (31/3, 1/3); code 2 keeps its EMA sum 0.5*(0,10) = (0,5).
  const float x[8] = {1, 0, 0, 1, 9, 1, 12, 0};
  const float expected_codebook[6] = {1.f / 3, 1.f / 3, 31.f / 3, 1.f / 3, 9, 1};
  const float expected_sum[6] = {0.5f, 0.5f, 15.5f, 0.5f, 0, 5};
  const float expected_count[3] = {1.5f, 1.5f, 0.5f};
  const float initial[6] = {0, 0, 10, 0, 0, 10};
  SUBCASE("kernel") {
    float codebook[6], sum[6], count[3] = {1, 1, 1}, batch_count[3];
    std::memcpy(codebook, initial, sizeof initial);
    std::memcpy(sum, initial, sizeof initial);
    int32_t idx[4];
    nearest_codes_reference(idx, x, codebook, 4, 3, 2);
    CHECK(idx[0] == 0);
    CHECK(idx[1] == 0);
    CHECK(idx[2] == 1);
    CHECK(idx[3] == 1);
    float code_rand[6];
    Rng rng(1);
    tile_codes(code_rand, x, 4, 3, 2, rng);  // rows >= K: the first K rows, no noise
    CHECK(rng.counter() == 0);
    ema_reset_update(codebook, sum, count, batch_count, x, idx, code_rand, 4, 3, 2, 0.5f);
    for (int i = 0; i < 6; ++i) CHECK(codebook[i] == doctest::Approx(expected_codebook[i]).epsilon(1e-6));
    for (int i = 0; i < 6; ++i) CHECK(sum[i] == doctest::Approx(expected_sum[i]).epsilon(1e-6));
    for (int i = 0; i < 3; ++i) CHECK(count[i] == doctest::Approx(expected_count[i]).epsilon(1e-6));
    CHECK(batch_count[0] == 2);
    CHECK(batch_count[1] == 2);
    CHECK(batch_count[2] == 0);
    // perplexity of counts (2, 2, 0): exp(-2 * 0.5 log(0.5 + 1e-7)) ~= 2
    CHECK(code_perplexity(batch_count, 3) == doctest::Approx(2.0).epsilon(1e-5));
  }
  SUBCASE("module") {
    QuantizeEMAReset q(3, 2, 0.5, Rng(3));
    q.set_codebook(Tensor::from({3, 2}, initial));
    q.train();
    Tensor z = Tensor::empty({1, 2, 4});  // z[0, c, t] = row t, component c
    for (int t = 0; t < 4; ++t)
      for (int c = 0; c < 2; ++c) z.data()[c * 4 + t] = x[t * 2 + c];
    z.set_requires_grad(true);
    QuantizeResult r = q.quantize(z);
    CHECK(r.codes_used == 2);
    // the output is the codebook *before* the update (straight-through value)
    CHECK(r.quantized.data()[0 * 4 + 2] == doctest::Approx(10.0f));
    for (int i = 0; i < 6; ++i) CHECK(q.codebook.data()[i] == doctest::Approx(expected_codebook[i]).epsilon(1e-6));
    for (int i = 0; i < 6; ++i) CHECK(q.code_sum.data()[i] == doctest::Approx(expected_sum[i]).epsilon(1e-6));
    // straight-through: d sum(quantized) / dz = 1 everywhere
    backward(sum_all(r.quantized));
    for (int i = 0; i < 8; ++i) CHECK(z.grad().data()[i] == doctest::Approx(1.0f));
  }
}

TEST_CASE("quantizer initialises its codebook from the first batch (tiled with noise) and resets a dead code") {
  const int64_t K = 8, C = 3;
  QuantizeEMAReset q(K, C, 0.99, Rng(11));
  q.train();
  Tensor z = Tensor::empty({1, C, 3});  // 3 rows < 8 codes: tiled, with N(0, (0.01/sqrt 3)^2) noise
  Rng r(5);
  for (int64_t i = 0; i < z.numel(); ++i) z.data()[i] = r.uniform(-1.0f, 1.0f);
  CHECK_FALSE(q.initialised());
  {
    NoGradGuard ng;  // without grad mode nothing is initialised or updated
    q.quantize(z);
    CHECK_FALSE(q.initialised());
  }
  z.set_requires_grad(true);
  // capture the initialisation alone: quantize, then undo nothing; compare the EMA sum, which
  // after one step is 0.99 * init + 0.01 * batch sums (check it is near the tiled rows instead)
  QuantizeResult res = q.quantize(z);
  CHECK(q.initialised());
  for (int64_t k = 0; k < K; ++k)
    for (int64_t c = 0; c < C; ++c) {
      const float row = z.data()[c * 3 + (k % 3)];
      // code_sum = 0.99 * (row + noise) + 0.01 * (sum of rows assigned to k); |noise| < 0.03
      INFO("code " << k << " channel " << c);
      const float bsum_bound = 0.01f * 3.0f;
      CHECK(std::fabs(q.code_sum.data()[k * C + c] - 0.99f * row) <= 0.03f + bsum_bound);
    }
  // codes that got no rows this step have count 0.99 < 1: reset to rows of the (tiled) batch
  int reset = 0;
  for (int64_t k = 0; k < K; ++k) {
    if (q.code_count.data()[k] < 1.0f) {
      ++reset;
      CHECK(q.code_count.data()[k] == doctest::Approx(0.99f));
      for (int64_t c = 0; c < C; ++c)
        CHECK(std::fabs(q.codebook.data()[k * C + c] - z.data()[c * 3 + (k % 3)]) < 0.03f);
    }
  }
  CHECK(reset >= K - 3);  // at most 3 codes can receive the 3 rows
  CHECK(res.codes_used <= 3);
}

TEST_CASE("a code nobody picks is reset to a batch row while used codes follow the EMA") {
  const int64_t K = 4, C = 2;
  QuantizeEMAReset q(K, C, 0.99, Rng(2));
  const float cb[8] = {0, 0, 1, 0, 0, 1, 100, 100};  // code 3 is far from every input: dead
  q.set_codebook(Tensor::from({K, C}, cb));
  q.train();
  Tensor z = Tensor::empty({1, C, 4});
  const float rows[8] = {0.1f, 0.0f, 0.9f, 0.1f, 0.0f, 0.8f, 0.2f, 0.1f};  // -> codes 0, 1, 2, 0
  for (int t = 0; t < 4; ++t)
    for (int c = 0; c < 2; ++c) z.data()[c * 4 + t] = rows[t * 2 + c];
  z.set_requires_grad(true);
  QuantizeResult r = q.quantize(z);
  CHECK(r.codes.data()[0] == 0);
  CHECK(r.codes.data()[3] == 0);
  CHECK(r.codes_used == 3);
  // dead code 3: count 0.99 < 1 -> codebook row 3 = batch row 3, EMA sum left as updated
  CHECK(q.codebook.data()[6] == doctest::Approx(rows[6]));
  CHECK(q.codebook.data()[7] == doctest::Approx(rows[7]));
  CHECK(q.code_sum.data()[6] == doctest::Approx(99.0f));
  // code 0 got two rows: count 0.99 + 0.02 = 1.01, sum 0.01 * (0.3, 0.1)
  CHECK(q.code_count.data()[0] == doctest::Approx(1.01f));
  CHECK(q.codebook.data()[0] == doctest::Approx(0.003f / 1.01f).epsilon(1e-4));
  // eval mode: the codebook stays fixed
  q.eval();
  Tensor before = q.codebook.clone();
  q.quantize(z.detach());
  CHECK(std::memcmp(before.data(), q.codebook.data(), K * C * sizeof(float)) == 0);
}

TEST_CASE("nearest_codes equals the naive reference at awkward sizes and for 1 and 2 threads") {
  test::ThreadRestore tg;
  for (int64_t rows : {1, 3, 7, 17, 255, 1000})
    for (int64_t K : {1, 3, 16, 33})
      for (int64_t C : {1, 7, 16}) {
        std::vector<float> x(rows * C), cb(K * C), scratch((rows + 1) * K);
        Rng r(rows * 131 + K * 7 + C);
        for (auto& v : x) v = r.uniform(-1.0f, 1.0f);
        for (auto& v : cb) v = r.uniform(-1.0f, 1.0f);
        std::vector<int32_t> ref(rows), got1(rows), got2(rows);
        nearest_codes_reference(ref.data(), x.data(), cb.data(), rows, K, C);
        set_num_threads(1);
        nearest_codes(got1.data(), x.data(), cb.data(), rows, K, C, scratch.data());
        set_num_threads(2);
        nearest_codes(got2.data(), x.data(), cb.data(), rows, K, C, scratch.data());
        CHECK(got1 == got2);
        // the expanded form may flip a near-tie: accept only when the distances agree closely
        int bad = 0;
        for (int64_t i = 0; i < rows; ++i) {
          if (got1[i] == ref[i]) continue;
          auto dist = [&](int32_t k) {
            double s = 0;
            for (int64_t c = 0; c < C; ++c) s += std::pow(double(x[i * C + c]) - cb[k * C + c], 2);
            return s;
          };
          bad += std::fabs(dist(got1[i]) - dist(ref[i])) > 1e-5;
        }
        INFO("rows " << rows << " K " << K << " C " << C);
        CHECK(bad == 0);
      }
}

TEST_CASE("vq configs: built-in paper and cpu, Spot override, bad fields throw") {
  VqConfig paper = load_vq_config("paper", "human");
  CHECK(paper.arch.nb_code == 512);
  CHECK(paper.arch.code_dim == 512);
  CHECK(paper.arch.width == 512);
  CHECK(paper.arch.depth == 3);
  CHECK(paper.arch.down_t == 2);
  CHECK(paper.arch.stride_t == 2);
  CHECK(paper.train.batch == 128);
  CHECK(paper.train.iterations == 100000);
  CHECK(paper.train.lr == doctest::Approx(2e-4));
  CHECK(paper.train.warmup == 1000);
  CHECK(paper.train.milestones == std::vector<int64_t>{50000, 100000});
  CHECK(paper.train.beta1 == doctest::Approx(0.9));
  CHECK(paper.train.beta2 == doctest::Approx(0.99));
  CHECK(paper.train.seed == 123);
  CHECK(paper.train.window == 32);
  CHECK(paper.arch.dilation_growth == 3);
  CHECK(paper.arch.downsample_factor() == 4);  // 32 frames -> 8 tokens
  // T2M-GPT's defaults the paper keeps: commitment 0.02, EMA 0.99, loss_vel 0.5, gamma 0.05
  CHECK(paper.train.commit_beta == doctest::Approx(0.02));
  CHECK(paper.train.ema_mu == doctest::Approx(0.99));
  CHECK(paper.train.position_loss_weight == doctest::Approx(0.5));
  CHECK(paper.train.gamma == doctest::Approx(0.05));
  CHECK(paper.train.weight_decay == 0.0);
  VqConfig spot = load_vq_config("paper", "spot");
  CHECK(spot.arch.nb_code == 256);
  CHECK(spot.arch.width == 256);
  CHECK(spot.arch.code_dim == 256);
  CHECK(spot.arch.depth == 3);
  CHECK(spot.arch.down_t == 2);
  CHECK(spot.train.batch == 128);
  VqConfig cpu = load_vq_config("cpu", "human");
  CHECK(cpu.arch.width < paper.arch.width);
  // the cpu config keeps the layout and the quantizer/loss settings, only sizes and lengths shrink
  CHECK(cpu.arch.depth == paper.arch.depth);
  CHECK(cpu.arch.down_t == paper.arch.down_t);
  CHECK(cpu.arch.dilation_growth == paper.arch.dilation_growth);
  CHECK(cpu.train.window == paper.train.window);
  CHECK(cpu.train.commit_beta == paper.train.commit_beta);
  CHECK(cpu.train.ema_mu == paper.train.ema_mu);
  CHECK_THROWS_WITH_AS(load_vq_config("nope", "human"), doctest::Contains("no built-in config"), std::invalid_argument);
  nlohmann::json j = paper.document;
  j["train"]["batchh"] = 3;
  CHECK_THROWS_WITH_AS(parse_vq_config(j, "human", "x.json"), doctest::Contains("unknown field 'train.batchh'"),
                       std::invalid_argument);
  j = paper.document;
  j["arch"]["width"] = 0;
  CHECK_THROWS_WITH_AS(parse_vq_config(j, "human", "x.json"), doctest::Contains("arch.width"), std::invalid_argument);
  // Found by tests/fuzz/fuzz_vq_config: a float out of an integer field's range was cast
  // (undefined behaviour, UBSan "1e+88 is outside the range of representable values").
  j = paper.document;
  j["train"]["batch"] = 1e88;
  CHECK_THROWS_WITH_AS(parse_vq_config(j, "human", "x.json"),
                       doctest::Contains("x.json: field 'train.batch': expected an integer, found 1e+88"), std::invalid_argument);
  j = paper.document;
  j["train"]["milestones"] = {1000, 2.5};
  CHECK_THROWS_WITH_AS(parse_vq_config(j, "human", "x.json"), doctest::Contains("field 'train.milestones': expected an integer"),
                       std::invalid_argument);
  j = paper.document;
  j["train"]["batch"] = 64.0;  // an integral float is still an integer
  CHECK(parse_vq_config(j, "human", "x.json").train.batch == 64);
  VqVae m(VqArch{.input_dim = 5, .nb_code = 4, .code_dim = 3, .width = 4, .depth = 1}, 1);
  CHECK_THROWS_AS(m.forward_vq(Tensor::zeros({1, 5, 6})), ShapeError);  // 6 is not a multiple of 4
  CHECK_THROWS_AS(m.forward_vq(Tensor::zeros({1, 4, 8})), ShapeError);  // D 4 != 5
}

namespace {

// A tiny run: D = 6 (channels 0..2 are "positions"), windows of 8 frames, width 8.
VqTrainData tiny_data() {
  VqTrainData d;
  d.train = Tensor::empty({20, 6, 8});
  d.eval = Tensor::empty({5, 6, 8});
  Rng r(9);
  for (int64_t i = 0; i < d.train.numel(); ++i) d.train.data()[i] = std::sin(0.3f * float(i % 8)) + 0.3f * r.uniform(-1.0f, 1.0f);
  for (int64_t i = 0; i < d.eval.numel(); ++i) d.eval.data()[i] = std::sin(0.3f * float(i % 8)) + 0.3f * r.uniform(-1.0f, 1.0f);
  d.position_offset = 0;
  d.position_count = 3;
  d.position_std = {0.5, 0.5, 0.5};
  return d;
}

void check_same_state(const VqVae& a, const VqVae& b) {
  auto pa = a.named_parameters(), pb = b.named_parameters();
  REQUIRE(pa.size() == pb.size());
  for (size_t i = 0; i < pa.size(); ++i) {
    INFO(pa[i].name);
    CHECK(std::memcmp(pa[i].tensor.data(), pb[i].tensor.data(), pa[i].tensor.numel() * sizeof(float)) == 0);
  }
  auto ba = a.named_buffers(), bb = b.named_buffers();
  REQUIRE(ba.size() == bb.size());
  for (size_t i = 0; i < ba.size(); ++i) {
    INFO(ba[i].name);
    CHECK(std::memcmp(ba[i].tensor.data(), bb[i].tensor.data(), ba[i].tensor.numel() * sizeof(float)) == 0);
  }
}

}  // namespace

TEST_CASE("train_vq: interrupted at step k and resumed ends bit-identical, with 1 and 2 threads") {
  test::ThreadRestore tg;
  const VqConfig cfg = test::tiny_vq_config(6);
  const VqTrainData data = tiny_data();
  VqRunOptions o;
  o.progress_out = nullptr;
  o.identity = {{"character", "test"}};

  set_num_threads(2);
  o.run_dir = temp_dir("full");
  VqTrainResult full = train_vq(cfg, data, o);
  CHECK(full.steps == 6);
  CHECK(full.eval.held_out);
  CHECK(full.eval.windows == 5);
  CHECK(full.eval.mpjpe_mm > 0);
  CHECK(full.eval.codes_used >= 1);
  CHECK(fs::exists(fs::path(o.run_dir) / "log.csv"));
  CHECK(fs::exists(fs::path(o.run_dir) / "checkpoints" / "latest.mfckpt"));

  set_num_threads(1);
  o.run_dir = temp_dir("one_thread");
  VqTrainResult one = train_vq(cfg, data, o);
  check_same_state(*full.model, *one.model);

  o.run_dir = temp_dir("resumed");
  o.stop_after = 3;  // interrupted after step 3 (its checkpoint is the one written at the stop)
  VqTrainResult part = train_vq(cfg, data, o);
  CHECK(part.steps == 3);
  CHECK(part.model->quantizer->initialised());
  set_num_threads(2);  // resumed on another thread count
  o.stop_after = -1;
  o.resume = true;
  VqTrainResult rest = train_vq(cfg, data, o);
  CHECK(rest.steps == 6);
  check_same_state(*full.model, *rest.model);

  // resuming with another architecture is refused, naming the field
  VqConfig other = test::tiny_vq_config(6);
  other.arch.width = 16;
  CHECK_THROWS_WITH_AS(train_vq(other, data, o), doctest::Contains("arch.width"), CheckpointError);

  // the tokenizer loads from the run directory and tokenizes in eval mode
  LoadedTokenizer tok = load_tokenizer(o.run_dir);
  CHECK(tok.step == 6);
  IndexTensor codes = tok.model->encode(data.eval);
  CHECK(codes.shape() == Shape{5, 2});
  Tensor y = tok.model->decode(codes);
  CHECK(y.shape() == data.eval.shape());
  for (const char* d : {"full", "one_thread", "resumed"}) fs::remove_all(temp_dir(d));
}

TEST_CASE("train_vq stops on NaN with a message naming the step and the tensor") {
  const VqConfig cfg = test::tiny_vq_config(4);
  const VqTrainData data = tiny_data();
  VqRunOptions o;
  o.progress_out = nullptr;
  o.run_dir = temp_dir("nan");
  o.before_step = [](int64_t step, VqVae& m, Tensor&) {
    if (step == 3) m.encoder->model->named_parameters()[0].tensor.data()[0] = std::nanf("");
  };
  CHECK_THROWS_WITH_AS(train_vq(cfg, data, o), doctest::Contains("step 3: non-finite values in encoder output z"),
                       std::runtime_error);
  o.before_step = [](int64_t step, VqVae&, Tensor& batch) {
    if (step == 2) batch.data()[5] = INFINITY;
  };
  CHECK_THROWS_WITH_AS(train_vq(cfg, data, o), doctest::Contains("step 2: non-finite values in input batch"),
                       std::runtime_error);
  fs::remove_all(o.run_dir);
}

TEST_CASE("vq_loss: the acceleration term is smooth-L1 of second time differences, off at weight 0") {
  const int64_t N = 2, D = 3, W = 6;
  Rng r(5);
  Tensor x = Tensor::empty({N, D, W}), y = Tensor::empty({N, D, W});
  for (int64_t i = 0; i < x.numel(); ++i) x.data()[i] = r.uniform(-1, 1), y.data()[i] = r.uniform(-1, 1);
  y.data()[3] += 2.5f;  // one difference in smooth-L1's linear part
  y.set_requires_grad(true);
  VqForward fwd;
  fwd.reconstruction = y;
  fwd.q.commit_loss = Tensor::full({}, 0.0f);
  VqTrainOptions o;
  o.position_loss_weight = 0;
  o.acceleration_loss_weight = 0;
  CHECK(vq_loss(fwd, x, o, 0, 0).acceleration == 0.0);
  o.acceleration_loss_weight = 3.0;
  const VqLoss l = vq_loss(fwd, x, o, 0, 0);
  // reference in double: mean over [N, D, W - 2] of smooth-L1 (beta 1) of the differences' difference
  auto dd = [&](const Tensor& t, int64_t n, int64_t d, int64_t k) {
    const float* p = t.data() + (n * D + d) * W;
    return double(p[k + 2]) - 2.0 * double(p[k + 1]) + double(p[k]);
  };
  double ref = 0;
  for (int64_t n = 0; n < N; ++n)
    for (int64_t d = 0; d < D; ++d)
      for (int64_t k = 0; k + 2 < W; ++k) {
        const double e = std::fabs(dd(y, n, d, k) - dd(x, n, d, k));
        ref += e < 1.0 ? 0.5 * e * e : e - 0.5;
      }
  ref /= double(N * D * (W - 2));
  CHECK(l.acceleration == doctest::Approx(ref).epsilon(1e-5));
  CHECK(l.total.item() == doctest::Approx(l.recon + 3.0 * ref).epsilon(1e-5));
  // the gradient reaches y (its composition of split, add and mul is grad-checked in core)
  backward(l.total);
  REQUIRE(y.grad().defined());
  // central differences of the total in y at a few entries (float; step 1e-2 keeps away from kinks here)
  for (int64_t i : {0, 7, 20, 35}) {
    auto total_at = [&](float v) {
      NoGradGuard ng;
      Tensor yy = y.detach().clone();
      yy.data()[i] = v;
      VqForward f2;
      f2.reconstruction = yy;
      f2.q.commit_loss = Tensor::full({}, 0.0f);
      return double(vq_loss(f2, x, o, 0, 0).total.item());
    };
    const float v = y.data()[i], h = 1e-2f;
    const double fd = (total_at(v + h) - total_at(v - h)) / (2.0 * h);
    CHECK(double(y.grad().data()[i]) == doctest::Approx(fd).epsilon(2e-2).scale(1e-3));
  }
  // configs: read, validated, written only when set
  nlohmann::json j = nlohmann::json::parse(builtin_vq_config_text("cpu"));
  CHECK_FALSE(load_vq_config("paper", "human").train.to_json().contains("acceleration_loss_weight"));  // the paper's loss
  CHECK(load_vq_config("cpu", "human").train.acceleration_loss_weight == 10.0);  // measured: docs/vq.md
  j["train"]["acceleration_loss_weight"] = 2.0;
  VqConfig c = parse_vq_config(j, "human", "test.json");
  CHECK(c.train.acceleration_loss_weight == 2.0);
  CHECK(c.train.to_json().at("acceleration_loss_weight") == 2.0);
  j["train"]["acceleration_loss_weight"] = -1.0;
  CHECK_THROWS_WITH_AS(parse_vq_config(j, "human", "test.json"), doctest::Contains("acceleration_loss_weight"),
                       std::exception);
}
