// Tokenizer tests beyond the PyTorch fixture (test_vq.cpp): the layer layout itself (T2M-GPT's
// order, kernels, strides, paddings, dilations 9, 3, 1 in encoder and decoder, state_dict
// names), the codebook tiling noise, the MPJPE de-normalisation, and the run machinery: the
// quantizer state in checkpoints, resume without re-initialisation, refusal of another
// character's / kind's checkpoint, log.csv columns and the progress line; the graph-free
// batch-1 inference path against the model.
#include <doctest/doctest.h>

#include <unistd.h>

#include <cmath>
#include <cstdio>
#include <algorithm>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <set>
#include <sstream>
#include <string>

#include "core/autograd.h"
#include "core/error.h"
#include "core/ops/reduce.h"
#include "core/rng.h"
#include "nn/checkpoint.h"
#include "nn/layers.h"
#include "vq/config.h"
#include "vq/fast_infer.h"
#include "vq/load_tokenizer.h"
#include "vq/model.h"
#include "vq/trainer.h"
#include "tests/support/tiny_vq.h"

using namespace mf;
using namespace mf::vq;
namespace fs = std::filesystem;

namespace {

std::string temp_dir(const std::string& name) {
  fs::path p = fs::temp_directory_path() / ("mf_vq_run_test_" + name + "_" + std::to_string(::getpid()));
  fs::remove_all(p);
  return p.string();
}

template <class M>
const M& as(const Module& m, const char* what) {
  const M* p = dynamic_cast<const M*>(&m);
  REQUIRE_MESSAGE(p != nullptr, what << " is a " << m.type_name());
  return *p;
}

void check_conv(const Module& m, int64_t in, int64_t out, int64_t k, int64_t stride, int64_t pad, int64_t dil,
                const std::string& where) {
  const Conv1d& c = as<Conv1d>(m, where.c_str());
  INFO(where);
  CHECK(c.in_channels == in);
  CHECK(c.out_channels == out);
  CHECK(c.kernel_size == k);
  CHECK(c.stride == stride);
  CHECK(c.padding == pad);
  CHECK(c.dilation == dil);
  CHECK(c.bias.defined());
}

// Resnet1D(width, depth 3, growth 3): blocks run dilations 9, 3, 1 (T2M-GPT's reverse_dilation).
void check_resnet(const Module& m, int64_t W, const std::string& where) {
  const Resnet1D& r = as<Resnet1D>(m, where.c_str());
  REQUIRE(r.model->size() == 3);
  const int64_t dil[3] = {9, 3, 1};
  for (size_t i = 0; i < 3; ++i) {
    const ResConv1DBlock& b = as<ResConv1DBlock>((*r.model)[i], where.c_str());
    check_conv(*b.conv1, W, W, 3, 1, dil[i], dil[i], where + ".model." + std::to_string(i) + ".conv1");
    check_conv(*b.conv2, W, W, 1, 1, 0, 1, where + ".model." + std::to_string(i) + ".conv2");
  }
}

const NamedTensor& find_named(const std::vector<NamedTensor>& v, const std::string& name) {
  for (const auto& nt : v)
    if (nt.name == name) return nt;
  FAIL("no entry " << name);
  return v.front();
}

std::string read_text(const std::string& path) {
  std::ifstream in(path);
  std::stringstream ss;
  ss << in.rdbuf();
  return ss.str();
}

}  // namespace

TEST_CASE("vq layout: T2M-GPT's layers, kernels, strides, paddings and dilations 9 3 1 in encoder and decoder") {
  const int64_t D = 5, K = 8, C = 6, W = 4;
  VqArch arch{.input_dim = D, .nb_code = K, .code_dim = C, .width = W, .depth = 3, .down_t = 2, .stride_t = 2};
  VqVae m(arch, 1);
  const Sequential& enc = *m.encoder->model;
  REQUIRE(enc.size() == 5);
  check_conv(enc[0], D, W, 3, 1, 1, 1, "encoder.model.0");
  as<ReLU>(enc[1], "encoder.model.1");
  for (size_t s = 2; s < 4; ++s) {
    const std::string where = "encoder.model." + std::to_string(s);
    const Sequential& blk = as<Sequential>(enc[s], where.c_str());
    REQUIRE(blk.size() == 2);
    check_conv(blk[0], W, W, 4, 2, 1, 1, where + ".0");  // Conv1d(W, W, 2 stride_t, stride_t, stride_t / 2)
    check_resnet(blk[1], W, where + ".1");
  }
  check_conv(enc[4], W, C, 3, 1, 1, 1, "encoder.model.4");

  const Sequential& dec = *m.decoder->model;
  REQUIRE(dec.size() == 7);
  check_conv(dec[0], C, W, 3, 1, 1, 1, "decoder.model.0");
  as<ReLU>(dec[1], "decoder.model.1");
  for (size_t s = 2; s < 4; ++s) {
    const std::string where = "decoder.model." + std::to_string(s);
    const Sequential& blk = as<Sequential>(dec[s], where.c_str());
    REQUIRE(blk.size() == 3);
    check_resnet(blk[0], W, where + ".0");
    as<Upsample>(blk[1], (where + ".1").c_str());
    check_conv(blk[2], W, W, 3, 1, 1, 1, where + ".2");
  }
  check_conv(dec[4], W, W, 3, 1, 1, 1, "decoder.model.4");
  as<ReLU>(dec[5], "decoder.model.5");
  check_conv(dec[6], W, D, 3, 1, 1, 1, "decoder.model.6");

  // T2M-GPT's state_dict names (vqvae.encoder / vqvae.decoder prefixes dropped), in order
  std::vector<std::string> names;
  for (const auto& np : m.named_parameters()) names.push_back(np.name);
  REQUIRE(names.size() == 66u);  // 16 encoder + 17 decoder convs, a weight and a bias each
  CHECK(names.front() == "encoder.model.0.weight");
  CHECK(std::set<std::string>(names.begin(), names.end()).count("encoder.model.2.1.model.0.conv1.weight") == 1);
  CHECK(std::set<std::string>(names.begin(), names.end()).count("decoder.model.3.0.model.2.conv2.bias") == 1);
  CHECK(names.back() == "decoder.model.6.bias");
  // the quantizer holds no parameters, only its state
  std::set<std::string> buffers;
  for (const auto& nb : m.named_buffers()) buffers.insert(nb.name);
  CHECK(buffers == std::set<std::string>{"quantizer.codebook", "quantizer.code_sum", "quantizer.code_count",
                                         "quantizer.initialised"});
  // shapes through the model: T -> T / 4 -> T
  NoGradGuard ng;
  Tensor x = Tensor::zeros({2, D, 16});
  CHECK(m.encoder->forward(x).shape() == Shape{2, C, 4});
  CHECK(m.decoder->forward(Tensor::zeros({2, C, 4})).shape() == Shape{2, D, 16});
}

TEST_CASE("tile_codes: fewer rows than codes tiles them with N(0, (0.01 / sqrt C)^2) noise") {
  const int64_t rows = 3, K = 600, C = 4;
  std::vector<float> x(rows * C), out(K * C);
  for (int64_t i = 0; i < rows * C; ++i) x[i] = float(i) - 5.0f;
  Rng rng(77);
  tile_codes(out.data(), x.data(), rows, K, C, rng);
  CHECK(rng.counter() > 0);
  double s = 0, s2 = 0;
  for (int64_t k = 0; k < K; ++k)
    for (int64_t c = 0; c < C; ++c) {
      const double n = double(out[k * C + c]) - double(x[(k % rows) * C + c]);  // row k is x[k mod rows] + noise
      s += n;
      s2 += n * n;
    }
  const double n = double(K * C), want_std = 0.01 / std::sqrt(double(C));
  const double mean = s / n, std = std::sqrt(s2 / n - mean * mean);
  CHECK(std::fabs(mean) < 4 * want_std / std::sqrt(n));
  // 2400 samples: the std estimate is within ~3 % (relative; doctest's Approx would add 1 to the scale)
  CHECK(std::fabs(std / want_std - 1.0) < 0.06);
}

TEST_CASE("position_error_sum: joint-position error de-normalised with each channel's std, in metres") {
  VqTrainData layout;
  layout.position_offset = 1;  // channels 1..6: two bodies
  layout.position_count = 6;
  layout.position_std = {1, 2, 1, 0.5, 0.5, 0.5};
  Tensor x = Tensor::zeros({1, 8, 2});  // [N, D, T]
  Tensor y = Tensor::zeros({1, 8, 2});
  auto at = [&](Tensor& t, int64_t c, int64_t f) -> float& { return t.data()[c * 2 + f]; };
  at(y, 1, 0) = 0.3f;  // body 0 frame 0: (0.3 * 1, 0.4 * 2, 0) -> |.| = sqrt(0.09 + 0.64)
  at(y, 2, 0) = 0.4f;
  at(y, 6, 1) = 2.0f;  // body 1 frame 1: (0, 0, 2 * 0.5) -> 1
  at(y, 0, 0) = 9.0f;  // not a position channel
  at(y, 7, 1) = 9.0f;
  const PositionErrorSum e = position_error_sum(y, x, layout);
  CHECK(e.terms == 4);  // 1 window x 2 frames x 2 bodies
  CHECK(e.sum_m == doctest::Approx(std::sqrt(0.73) + 1.0).epsilon(1e-6));
  CHECK_THROWS_AS(position_error_sum(y, Tensor::zeros({1, 8, 3}), layout), ShapeError);
}

TEST_CASE("train_vq: checkpoints carry the quantizer state, resume does not re-initialise, others are refused") {
  const VqConfig cfg = test::tiny_vq_config(6);
  const VqTrainData data = test::tiny_vq_data();
  VqRunOptions o;
  o.progress_out = nullptr;
  o.identity = {{"character", "test"}};
  o.run_dir = temp_dir("state");
  o.stop_after = 3;
  VqTrainResult part = train_vq(cfg, data, o);
  REQUIRE(part.steps == 3);

  const std::string ck_path = (fs::path(o.run_dir) / "checkpoints" / "latest.mfckpt").string();
  const Checkpoint ck = load_checkpoint(ck_path);
  CHECK(ck.step == 3);
  CHECK(ck.config.at("kind") == "vq-tokenizer");
  CHECK(find_named(ck.buffers, "quantizer.initialised").tensor.data()[0] == 1.0f);
  for (const char* b : {"quantizer.codebook", "quantizer.code_sum", "quantizer.code_count"}) {
    INFO(b);
    const Tensor saved = find_named(ck.buffers, b).tensor;
    const Tensor live = find_named(part.model->named_buffers(), b).tensor;
    REQUIRE(saved.shape() == live.shape());
    CHECK(std::memcmp(saved.data(), live.data(), saved.numel() * sizeof(float)) == 0);
  }
  // EMA counts moved away from the initial 1 (the statistics are live, not re-made)
  int moved = 0;
  const Tensor cnt = find_named(ck.buffers, "quantizer.code_count").tensor;
  for (int64_t k = 0; k < cnt.numel(); ++k) moved += cnt.data()[k] != 1.0f;
  CHECK(moved > 0);

  // resume: before step 4's forward the quantizer is initialised with the saved codebook
  o.stop_after = -1;
  o.resume = true;
  bool checked = false;
  const Tensor saved_codebook = find_named(ck.buffers, "quantizer.codebook").tensor;
  o.before_step = [&](int64_t step, VqVae& m, Tensor&) {
    if (step != 4) return;
    checked = true;
    CHECK(m.quantizer->initialised());
    CHECK(std::memcmp(m.quantizer->codebook.data(), saved_codebook.data(), saved_codebook.numel() * sizeof(float)) == 0);
  };
  VqTrainResult rest = train_vq(cfg, data, o);
  CHECK(checked);
  CHECK(rest.steps == 6);
  o.before_step = nullptr;

  // another character's run directory: the differing identity field is named
  VqRunOptions other = o;
  other.identity = {{"character", "spot"}};
  CHECK_THROWS_WITH_AS(train_vq(cfg, data, other), doctest::Contains("identity.character"), CheckpointError);
  // another code count: the differing architecture field is named
  VqConfig wide = test::tiny_vq_config(6);
  wide.arch.nb_code = 32;
  CHECK_THROWS_WITH_AS(train_vq(wide, data, o), doctest::Contains("arch.nb_code"), CheckpointError);

  // a checkpoint that is not a tokenizer's, and a truncated one, are refused by load_tokenizer
  const std::string foreign = (fs::path(o.run_dir) / "foreign.mfckpt").string();
  Checkpoint f = make_checkpoint(*rest.model, nullptr, {{"kind", "flow"}}, 1);
  save_checkpoint(foreign, f);
  CHECK_THROWS_WITH_AS(load_tokenizer(foreign), doctest::Contains("not a tokenizer checkpoint"), std::runtime_error);
  const std::string cut = (fs::path(o.run_dir) / "cut.mfckpt").string();
  {
    const std::string bytes = read_text(ck_path);
    std::ofstream out(cut, std::ios::binary);
    out.write(bytes.data(), static_cast<std::streamsize>(bytes.size() / 2));
  }
  CHECK_THROWS_WITH_AS(load_tokenizer(cut), doctest::Contains("truncated"), CheckpointError);
  CHECK_THROWS_WITH_AS(load_tokenizer(temp_dir("absent")), doctest::Contains("cannot open"), CheckpointError);
  fs::remove_all(o.run_dir);
}

TEST_CASE("train_vq: log.csv has one row per log step with perplexity and codes used, the progress line its parts") {
  VqConfig cfg = test::tiny_vq_config(6);
  cfg.train.log_every = 2;
  const VqTrainData data = test::tiny_vq_data();
  VqRunOptions o;
  o.identity = {{"character", "test"}};
  o.run_dir = temp_dir("log");
  std::FILE* progress = std::tmpfile();
  REQUIRE(progress != nullptr);
  o.progress_out = progress;
  VqTrainResult r = train_vq(cfg, data, o);
  std::fflush(progress);
  std::rewind(progress);
  std::string text;
  char buf[512];
  while (std::fgets(buf, sizeof buf, progress)) text += buf;
  std::fclose(progress);
  INFO(text);
  for (const char* part : {"step 6/6", "loss ", "rec ", "commit ", "pos ", "ppl ", "used ", "it/s", "ETA"})
    CHECK_MESSAGE(text.find(part) != std::string::npos, "progress lacks '" << part << "'");

  std::istringstream csv(read_text((fs::path(o.run_dir) / "log.csv").string()));
  std::string line;
  REQUIRE(std::getline(csv, line));
  CHECK(line == "step,lr,loss,recon,commit,position,perplexity,codes_used,grad_norm");
  int rows = 0;
  while (std::getline(csv, line)) {
    ++rows;
    std::vector<double> v;
    std::stringstream ls(line);
    std::string cell;
    while (std::getline(ls, cell, ',')) v.push_back(std::stod(cell));
    REQUIRE(v.size() == 9);
    CHECK(v[0] == 2 * rows);                        // steps 2, 4, 6
    CHECK(v[6] >= 1.0);                             // perplexity of a non-empty histogram
    CHECK(v[7] >= 1);                               // codes used
    CHECK(v[7] <= double(cfg.arch.nb_code));
    CHECK(v[6] <= v[7] + 1e-6);                     // perplexity <= number of codes used
  }
  CHECK(rows == 3);
  CHECK(r.last_codes_used >= 1);
  fs::remove_all(o.run_dir);
  // with the acceleration term on: its column after position, "acc" in the progress line
  cfg.train.acceleration_loss_weight = 10.0;
  o.progress_out = nullptr;
  const VqTrainResult ra = train_vq(cfg, data, o);
  std::istringstream csv2(read_text((fs::path(o.run_dir) / "log.csv").string()));
  REQUIRE(std::getline(csv2, line));
  CHECK(line == "step,lr,loss,recon,commit,position,acceleration,perplexity,codes_used,grad_norm");
  CHECK(ra.last_acceleration > 0);
  CHECK(ra.last_loss == doctest::Approx(ra.last_recon + cfg.train.commit_beta * ra.last_commit +
                                        cfg.train.position_loss_weight * ra.last_position + 10.0 * ra.last_acceleration)
                           .epsilon(1e-4));
  fs::remove_all(o.run_dir);
}

TEST_CASE("FastTokenizer: graph-free batch-1 encode and decode equal the model's, any clip length") {
  const int64_t D = 11;
  VqArch arch{.input_dim = D, .nb_code = 24, .code_dim = 16, .width = 20, .depth = 3, .down_t = 2, .stride_t = 2};
  VqVae model(arch, 3);
  Rng r(4);
  auto windows = [&](int64_t n, int64_t T) {
    Tensor x = Tensor::empty({n, D, T});
    for (int64_t i = 0; i < x.numel(); ++i) x.data()[i] = r.uniform(-1.0f, 1.0f);
    return x;
  };
  model.train();
  model.forward_vq(windows(8, 32));  // initialises the codebook from encoder outputs
  model.eval();
  FastTokenizer fast(model);
  for (int64_t T : {4, 32, 36, 100}) {
    INFO("T = " << T);
    const Tensor x = windows(1, T);
    const IndexTensor ref_codes = model.encode(x);
    const std::vector<int32_t> codes = fast.encode(x);
    REQUIRE(int64_t(codes.size()) == ref_codes.numel());
    int differ = 0;
    for (size_t i = 0; i < codes.size(); ++i) differ += codes[i] != ref_codes.data()[i];
    CHECK(differ == 0);
    const Tensor ref_y = model.decode(ref_codes);
    const Tensor y = fast.decode(codes);
    REQUIRE(y.shape() == ref_y.shape());
    double worst = 0, scale = 0;
    for (int64_t i = 0; i < y.numel(); ++i) {
      worst = std::max(worst, double(std::fabs(y.data()[i] - ref_y.data()[i])));
      scale = std::max(scale, double(std::fabs(ref_y.data()[i])));
    }
    CHECK(worst <= 1e-5 * std::max(1.0, scale));  // float rounding only (K sums in another order)
  }
  CHECK_THROWS_AS(fast.encode(windows(1, 6)), ShapeError);
  CHECK_THROWS_AS(fast.encode(Tensor::zeros({1, D + 1, 8})), ShapeError);
  CHECK_THROWS_WITH_AS(fast.decode({0, 24}), doctest::Contains("code 24 at 1 outside [0, 24)"), std::invalid_argument);
}

TEST_CASE("flow-stage API: a frozen decoder passes gradients to a soft code embedding, its weights get none") {
  VqArch arch{.input_dim = 7, .nb_code = 12, .code_dim = 6, .width = 8, .depth = 3, .down_t = 2, .stride_t = 2};
  VqVae model(arch, 5);
  Rng r(6);
  Tensor soft = Tensor::empty({2, 6, 3});  // [N, code_dim, T/4], e.g. softmax-weighted codebook rows
  for (int64_t i = 0; i < soft.numel(); ++i) soft.data()[i] = r.uniform(-1.0f, 1.0f);
  // reference: the same graph with trainable weights
  Tensor s1 = soft.clone();
  s1.set_requires_grad(true);
  backward(sum_all(model.decoder->forward(s1)));
  REQUIRE(s1.grad().defined());
  model.zero_grad();
  model.decoder->freeze();
  Tensor s2 = soft.clone();
  s2.set_requires_grad(true);
  Tensor y = model.decoder->forward(s2);
  CHECK(y.shape() == Shape{2, 7, 12});
  backward(sum_all(y));
  REQUIRE(s2.grad().defined());
  CHECK(std::memcmp(s1.grad().data(), s2.grad().data(), s1.numel() * sizeof(float)) == 0);
  double norm = 0;
  for (int64_t i = 0; i < s2.numel(); ++i) norm += std::fabs(s2.grad().data()[i]);
  CHECK(norm > 0);
  for (const auto& np : model.decoder->named_parameters()) {
    INFO(np.name);
    CHECK_FALSE(np.tensor.requires_grad());
    // zero_grad() left zeros (or nothing); the frozen backward must not have added to them
    const Tensor g = np.tensor.grad();
    double acc = 0;
    if (g.defined())
      for (int64_t i = 0; i < g.numel(); ++i) acc += std::fabs(g.data()[i]);
    CHECK(acc == 0.0);
  }
  // codebook lookup for the flow stage: dequantize(codes) rows are codebook rows
  model.quantizer->set_codebook(Tensor::from({12, 6}, std::vector<float>(72, 0.5f).data()));
  IndexTensor codes = IndexTensor::empty({1, 2});
  codes.data()[0] = 3;
  codes.data()[1] = 11;
  Tensor e = model.quantizer->dequantize(codes);
  CHECK(e.shape() == Shape{1, 6, 2});
  CHECK(e.data()[5] == 0.5f);
}
