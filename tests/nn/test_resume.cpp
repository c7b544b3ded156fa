// Bit-identical resume: a small model trained n steps in one go equals the same run interrupted
// at step k (after logging a few steps past its last checkpoint, as a crash would), reloaded
// into fresh objects and continued to n — every parameter bit for bit, and the CSV log byte for
// byte. Also across 1 and 2 OpenMP threads.
#include <doctest/doctest.h>
#include <unistd.h>

#include <algorithm>
#include <cmath>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <memory>
#include <sstream>
#include <string>
#include <vector>

#include "core/autograd.h"
#include "tests/support/temp_dir.h"
#include "core/ops/loss.h"
#include "core/parallel.h"
#include "nn/checkpoint.h"
#include "nn/layers.h"
#include "nn/optim.h"
#include "nn/schedule.h"
#include "nn/training_utils.h"

using namespace mf;
namespace fs = std::filesystem;

namespace {

constexpr int64_t kRows = 512, kIn = 32, kHidden = 256, kOut = 8, kBatch = 64;

// A fixed synthetic regression: X ~ U(-1, 1), Y = sin(X A) with a fixed random A.
struct Data {
  Tensor x, y;  // [kRows, kIn], [kRows, kOut]
  Data() {
    Rng rng(2024);
    x = Tensor::empty({kRows, kIn});
    y = Tensor::empty({kRows, kOut});
    std::vector<float> a(kIn * kOut);
    for (auto& v : a) v = rng.uniform(-0.5f, 0.5f);
    for (int64_t i = 0; i < x.numel(); ++i) x.data()[i] = rng.uniform(-1, 1);
    for (int64_t r = 0; r < kRows; ++r)
      for (int64_t o = 0; o < kOut; ++o) {
        float acc = 0;
        for (int64_t i = 0; i < kIn; ++i) acc += x.data()[r * kIn + i] * a[i * kOut + o];
        y.data()[r * kOut + o] = std::sin(acc);
      }
  }
};

struct Run {
  std::shared_ptr<Sequential> model = std::make_shared<Sequential>();
  std::unique_ptr<AdamW> opt;
  Rng data_rng{7, 1};
  WarmupMultiStep schedule;
  int64_t step = 0;

  explicit Run(uint64_t init_seed) {
    Rng init(init_seed);
    model->emplace_back<Linear>(init, kIn, kHidden);
    model->emplace_back<ReLU>();
    model->emplace_back<Dropout>(0.1, Rng(init_seed, 99));
    model->emplace_back<Linear>(init, kHidden, kOut);
    AdamWOptions o;
    o.beta1 = 0.9;
    o.beta2 = 0.99;
    o.weight_decay = 0.01;
    opt = std::make_unique<AdamW>(model->named_parameters(), o);
    schedule.base_lr = 3e-3;
    schedule.warmup_steps = 5;
    schedule.milestones = {15, 30};
    schedule.gamma = 0.5;
  }

  nlohmann::json config() const { return {{"kind", "test"}, {"arch", {{"hidden", kHidden}}}}; }

  // Steps [step, to): batch order from data_rng, lr from the schedule, clipped gradients.
  void train_to(int64_t to, const Data& d, CsvLog& log) {
    Tensor xb = Tensor::empty({kBatch, kIn}), yb = Tensor::empty({kBatch, kOut});
    for (; step < to; ++step) {
      for (int64_t b = 0; b < kBatch; ++b) {
        const int64_t r = static_cast<int64_t>(data_rng.below(kRows));
        std::memcpy(xb.data() + b * kIn, d.x.data() + r * kIn, sizeof(float) * kIn);
        std::memcpy(yb.data() + b * kOut, d.y.data() + r * kOut, sizeof(float) * kOut);
      }
      Tensor loss = mse_loss(model->forward(xb), yb);
      const double loss_value = loss.item();
      check_finite(loss_value, "loss", step + 1);
      backward(loss);
      check_finite_gradients(model->named_parameters(), step + 1);
      const double norm = clip_grad_norm(model->named_parameters(), 1.0);
      opt->set_lr(schedule.lr(step));
      opt->step();
      opt->zero_grad();
      log.write_row({double(step + 1), loss_value, norm, opt->lr()});
    }
  }

  void save(const std::string& path) const {
    Checkpoint c = make_checkpoint(*model, opt.get(), config(), step);
    c.add_rng("data", data_rng);
    save_checkpoint(path, c);
  }
  void load(const std::string& path) {
    const Checkpoint c = load_checkpoint(path);
    check_config(c.config, config(), c.source);
    load_module_state(c, *model);
    load_optimizer_state(c, *opt);
    data_rng = c.rng("data");
    step = c.step;
  }
};

std::string read_text(const std::string& path) {
  std::ifstream in(path);
  std::stringstream ss;
  ss << in.rdbuf();
  return ss.str();
}

// Every parameter of `a` equals `b`'s bit for bit.
void check_same_bits(const Module& a, const Module& b) {
  const auto pa = a.named_parameters(), pb = b.named_parameters();
  REQUIRE(pa.size() == pb.size());
  for (size_t i = 0; i < pa.size(); ++i) {
    INFO("parameter " << pa[i].name);
    CHECK(std::memcmp(pa[i].tensor.data(), pb[i].tensor.data(), sizeof(float) * pa[i].tensor.numel()) == 0);
  }
}

}  // namespace

TEST_CASE("resume: interrupted at k and continued ends bit-identical to an uninterrupted run (1 and 2 threads)") {
  const int saved_threads = num_threads();
  const int64_t n = 40, k = 17, crash = 22;
  const Data data;
  test::ScopedTempDir dir("mf_nn", "resume", /*create=*/false);

  // Uninterrupted runs with 1 and with 2 threads.
  RunDir straight_dir((dir.path / "straight").string());
  set_num_threads(1);
  Run straight(1);
  {
    CsvLog log(straight_dir.log_csv(), {"step", "loss", "grad_norm", "lr"});
    straight.train_to(n, data, log);
  }
  set_num_threads(2);
  Run straight2(1);
  {
    CsvLog log((dir.path / "straight2.csv").string(), {"step", "loss", "grad_norm", "lr"});
    straight2.train_to(n, data, log);
  }
  check_same_bits(*straight.model, *straight2.model);

  // Interrupted: 2 threads to step k, checkpoint, log on to `crash`, then the process "dies".
  RunDir resumed_dir((dir.path / "resumed").string());
  {
    Run first(1);
    CsvLog log(resumed_dir.log_csv(), {"step", "loss", "grad_norm", "lr"});
    first.train_to(k, data, log);
    first.save(resumed_dir.latest_checkpoint());
    first.train_to(crash, data, log);
  }
  // Resumed in fresh objects (another init seed, to be overwritten) with 1 thread.
  set_num_threads(1);
  Run second(999);
  const auto found = resumed_dir.find_resume_checkpoint();
  REQUIRE(found.has_value());
  second.load(*found);
  CHECK(second.step == k);
  {
    CsvLog log(resumed_dir.log_csv(), {"step", "loss", "grad_norm", "lr"}, second.step);
    second.train_to(n, data, log);
  }
  set_num_threads(saved_threads);

  check_same_bits(*straight.model, *second.model);
  CHECK(second.data_rng.counter() == straight.data_rng.counter());
  for (size_t i = 0; i < straight.opt->size(); ++i) {
    CHECK(std::memcmp(straight.opt->state(i).exp_avg.data(), second.opt->state(i).exp_avg.data(),
                      sizeof(float) * straight.opt->state(i).exp_avg.numel()) == 0);
    CHECK(straight.opt->state(i).step == second.opt->state(i).step);
  }
  // The log of the resumed run equals the uninterrupted one byte for byte.
  const std::string straight_log = read_text(straight_dir.log_csv());
  CHECK(read_text(resumed_dir.log_csv()) == straight_log);
  CHECK(std::count(straight_log.begin(), straight_log.end(), '\n') == n + 1);
  // And it learned something (the test would be vacuous on a constant model).
  std::istringstream lines(straight_log);
  std::string line, first_row, last_row;
  std::getline(lines, line);
  std::getline(lines, first_row);
  while (std::getline(lines, line)) last_row = line;
  const double first_loss = std::stod(first_row.substr(first_row.find(',') + 1));
  const double last_loss = std::stod(last_row.substr(last_row.find(',') + 1));
  CHECK(last_loss < 0.5 * first_loss);

  // A checkpoint of another architecture is refused by the same loader.
  Checkpoint other = make_checkpoint(*second.model, second.opt.get(), {{"kind", "test"}, {"arch", {{"hidden", 128}}}}, 3);
  save_checkpoint((dir.path / "other.mfckpt").string(), other);
  CHECK_THROWS_WITH_AS(second.load((dir.path / "other.mfckpt").string()),
                       doctest::Contains("field 'arch.hidden' is 128 in the file, expected 256"), CheckpointError);
}
