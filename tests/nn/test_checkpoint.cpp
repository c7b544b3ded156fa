// Checkpoint files: round trip, every damaged-file case with the message that says which, the
// config / parameter mismatch messages, and atomic writes (an aborted or killed writer never
// damages the previous checkpoint).
#include <doctest/doctest.h>
#include <sys/wait.h>
#include <unistd.h>
#include <xxhash.h>

#include <cstdio>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <memory>
#include <string>
#include <vector>

#include "nn/checkpoint.h"
#include "nn/module.h"
#include "nn/optim.h"
#include "tests/support/temp_dir.h"
#include "tests/support/check.h"

using namespace mf;
namespace fs = std::filesystem;

namespace {

// A per-process scratch directory, removed at the end of each test.
Tensor filled(const Shape& s, Rng& rng) {
  Tensor t = Tensor::empty(s);
  for (int64_t i = 0; i < t.numel(); ++i) t.data()[i] = rng.uniform(-1, 1);
  return t;
}

struct Inner : Module {
  Tensor weight, ema;
  Rng* noise;
  explicit Inner(Rng& rng, int64_t n = 2) : Module("Inner") {
    weight = register_parameter("weight", filled({n, n}, rng));
    ema = register_buffer("ema", filled({5}, rng));
    noise = &register_rng("noise", Rng(77, 3));
  }
};

struct Tiny : Module {
  Tensor w, b;
  std::shared_ptr<Inner> inner;
  explicit Tiny(uint64_t seed, int64_t inner_n = 2) : Module("Tiny") {
    Rng rng(seed);
    w = register_parameter("w", filled({3, 4}, rng));
    b = register_parameter("b", filled({4}, rng));
    inner = register_module("inner", std::make_shared<Inner>(rng, inner_n));
  }
};

nlohmann::json config_for(const std::string& character, int width) {
  return {{"kind", "vq"}, {"character", character}, {"arch", {{"width", width}, {"depth", 3}}}, {"iterations", 1000}};
}

// A checkpoint with everything in it: model, optimizer state after one step, RNGs, extras.
Checkpoint full_checkpoint(Tiny& model, AdamW& opt) {
  for (auto& nt : model.named_parameters()) {
    Tensor g = Tensor::full(nt.tensor.shape(), 0.5f);
    nt.tensor.impl()->grad = g.impl_ptr();
  }
  opt.step();
  model.inner->noise->set_counter(1234);
  Checkpoint c = make_checkpoint(model, &opt, config_for("human", 512), 4321);
  Rng data(99, 1);
  data.set_counter(555);
  c.add_rng("data", data);
  const int32_t ids[3] = {4, -1, 7};
  c.add_index_tensor("used_codes", IndexTensor::from({3}, ids));
  const float sums[2] = {1.5f, -2.25f};
  c.add_tensor("code_sum", Tensor::from({2}, sums));
  c.add_blob("initialised", std::string("\x01", 1));
  return c;
}

std::vector<char> read_bytes(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  return std::vector<char>(std::istreambuf_iterator<char>(in), {});
}
void write_bytes(const std::string& path, const std::vector<char>& bytes) {
  std::ofstream out(path, std::ios::binary | std::ios::trunc);
  out.write(bytes.data(), static_cast<std::streamsize>(bytes.size()));
}

// Loads `path` expecting a CheckpointError of `kind` whose message contains `text`.
void expect_load_error(const std::string& path, CheckpointError::Kind kind, const std::string& text) {
  try {
    load_checkpoint(path);
    FAIL("expected CheckpointError (" << checkpoint_error_kind_name(kind) << ")");
  } catch (const CheckpointError& e) {
    INFO(e.what());
    CHECK(e.kind() == kind);
    CHECK(std::string(e.what()).find(text) != std::string::npos);
    CHECK(std::string(e.what()).find(path) != std::string::npos);  // names the file
  }
}

bool same_bits(const Tensor& a, const Tensor& b) {
  return a.shape() == b.shape() && std::memcmp(a.data(), b.data(), sizeof(float) * a.numel()) == 0;
}

}  // namespace

TEST_CASE("checkpoint: round trip restores parameters, buffers, optimizer, RNGs, step and extras exactly") {
  test::ScopedTempDir dir("mf_nn", "ckpt_roundtrip");
  Tiny model(1);
  AdamWOptions o;
  o.lr = 1e-2;
  o.beta2 = 0.99;
  AdamW opt(model.named_parameters(), o);
  const Checkpoint c = full_checkpoint(model, opt);
  const std::string path = dir.file("a.mfckpt");
  save_checkpoint(path, c);
  CHECK_FALSE(fs::exists(path + ".tmp." + std::to_string(::getpid())));

  const Checkpoint r = load_checkpoint(path);
  CHECK(r.step == 4321);
  CHECK(r.config == c.config);
  CHECK(r.source == path);
  CHECK(r.rng("data").counter() == 555);
  CHECK(r.rng("data").key() == 99);
  CHECK(r.rng("data").stream() == 1);
  CHECK(r.index_tensor("used_codes").at(1) == -1);
  CHECK(r.tensor("code_sum").at(1) == -2.25f);
  CHECK(r.blob("initialised") == std::string("\x01", 1));
  CHECK_THROWS_AS(r.blob("nope"), CheckpointError);

  // Into fresh objects: a different seed, then restored.
  Tiny fresh(2);
  AdamW fresh_opt(fresh.named_parameters(), o);
  CHECK_FALSE(same_bits(fresh.w, model.w));
  load_module_state(r, fresh);
  load_optimizer_state(r, fresh_opt);
  for (const char* name : {"w", "b", "inner.weight"}) CHECK(same_bits(fresh.parameter(name), model.parameter(name)));
  CHECK(same_bits(fresh.buffer("inner.ema"), model.buffer("inner.ema")));
  CHECK(fresh.inner->noise->counter() == 1234);
  CHECK(fresh.inner->noise->key() == 77);
  CHECK(fresh_opt.num_steps() == 1);
  for (size_t i = 0; i < opt.size(); ++i) {
    CHECK(fresh_opt.name(i) == opt.name(i));
    CHECK(fresh_opt.state(i).step == opt.state(i).step);
    CHECK(same_bits(fresh_opt.state(i).exp_avg, opt.state(i).exp_avg));
    CHECK(same_bits(fresh_opt.state(i).exp_avg_sq, opt.state(i).exp_avg_sq));
  }
  // Loading copies data: the parameter tensors are still the optimizer's.
  CHECK(fresh.w.impl() == fresh_opt.param(0).impl());

  // Saving again over the same path replaces it.
  Checkpoint c2 = c;
  c2.step = 9;
  save_checkpoint(path, c2);
  CHECK(load_checkpoint(path).step == 9);
}

TEST_CASE("checkpoint: a truncated file says where it ends and what length was expected") {
  test::ScopedTempDir dir("mf_nn", "ckpt_trunc");
  Tiny model(1);
  AdamW opt(model.named_parameters(), {});
  const std::string path = dir.file("t.mfckpt");
  save_checkpoint(path, full_checkpoint(model, opt));
  const std::vector<char> bytes = read_bytes(path);
  const std::string full = std::to_string(bytes.size());
  for (size_t keep : {bytes.size() - 1, bytes.size() / 2, size_t{40}}) {
    write_bytes(path, std::vector<char>(bytes.begin(), bytes.begin() + static_cast<long>(keep)));
    expect_load_error(path, CheckpointError::Kind::Truncated,
                      "truncated: file ends at byte " + std::to_string(keep) + ", expected " + full);
  }
  write_bytes(path, std::vector<char>(bytes.begin(), bytes.begin() + 20));
  expect_load_error(path, CheckpointError::Kind::Truncated, "file ends at byte 20, expected at least 32");
  write_bytes(path, {});
  expect_load_error(path, CheckpointError::Kind::Truncated, "file ends at byte 0");
  // Trailing bytes are corruption, not truncation.
  std::vector<char> longer = bytes;
  longer.push_back('x');
  write_bytes(path, longer);
  expect_load_error(path, CheckpointError::Kind::Corrupt, "trailing bytes");
}

TEST_CASE("checkpoint: one flipped byte anywhere is detected (checksum, header or magic)") {
  test::ScopedTempDir dir("mf_nn", "ckpt_flip");
  Tiny model(1);
  AdamW opt(model.named_parameters(), {});
  const std::string path = dir.file("f.mfckpt");
  save_checkpoint(path, full_checkpoint(model, opt));
  const std::vector<char> bytes = read_bytes(path);
  REQUIRE(bytes.size() > 200);
  // A byte in the middle of the parameter data: checksum mismatch.
  {
    std::vector<char> bad = bytes;
    bad[bytes.size() / 2] ^= 0x10;
    write_bytes(path, bad);
    expect_load_error(path, CheckpointError::Kind::Corrupt, "corrupt: checksum mismatch");
  }
  // The stored checksum itself.
  {
    std::vector<char> bad = bytes;
    bad[bytes.size() - 3] ^= 0x01;
    write_bytes(path, bad);
    expect_load_error(path, CheckpointError::Kind::Corrupt, "checksum mismatch");
  }
  // The length field of the header: reported as a damaged header, not as truncation.
  {
    std::vector<char> bad = bytes;
    bad[17] ^= 0x01;
    write_bytes(path, bad);
    expect_load_error(path, CheckpointError::Kind::Corrupt, "header checksum mismatch");
  }
  // The magic.
  {
    std::vector<char> bad = bytes;
    bad[2] ^= 0x20;
    write_bytes(path, bad);
    expect_load_error(path, CheckpointError::Kind::NotACheckpoint, "not a moreflow checkpoint");
  }
  // Every single-bit flip, at every offset of a small checkpoint, fails to load (and never
  // crashes): the file is patched in place, one byte at a time.
  Tiny small(3);
  small.inner->noise->set_counter(5);
  Checkpoint sc = make_checkpoint(small, nullptr, {{"c", "x"}}, 1);
  sc.add_blob("b", "yz");
  save_checkpoint(path, sc);
  const std::vector<char> small_bytes = read_bytes(path);
  CHECK(load_checkpoint(path).step == 1);
  std::FILE* f = std::fopen(path.c_str(), "r+b");
  REQUIRE(f);
  int failures = 0;
  for (size_t i = 0; i < small_bytes.size(); ++i) {
    const char flipped = static_cast<char>(small_bytes[i] ^ (1 << (i % 8)));
    std::fseek(f, static_cast<long>(i), SEEK_SET);
    std::fputc(flipped, f);
    std::fflush(f);
    try {
      load_checkpoint(path);
    } catch (const CheckpointError&) {
      ++failures;
    }
    std::fseek(f, static_cast<long>(i), SEEK_SET);
    std::fputc(small_bytes[i], f);
    std::fflush(f);
  }
  std::fclose(f);
  CHECK(failures == static_cast<int>(small_bytes.size()));
  CHECK(load_checkpoint(path).step == 1);  // restored
}

TEST_CASE("checkpoint: not a checkpoint, a future version, a missing file") {
  test::ScopedTempDir dir("mf_nn", "ckpt_misc");
  const std::string path = dir.file("x.mfckpt");
  write_bytes(path, {'h', 'e', 'l', 'l', 'o', '\n'});
  expect_load_error(path, CheckpointError::Kind::NotACheckpoint, "not a moreflow checkpoint");
  expect_load_error(dir.file("absent.mfckpt"), CheckpointError::Kind::Io, "cannot open");

  // A version-2 file (valid header checksum): refused as an unsupported version.
  Tiny model(1);
  save_checkpoint(path, make_checkpoint(model, nullptr, {}, 0));
  std::vector<char> bytes = read_bytes(path);
  bytes[8] = 2;
  write_bytes(path, bytes);
  expect_load_error(path, CheckpointError::Kind::Corrupt, "header checksum");  // damage, unless...
  const uint64_t header_hash = XXH3_64bits(bytes.data(), 24);  // ...a writer made it so
  std::memcpy(bytes.data() + 24, &header_hash, 8);
  write_bytes(path, bytes);
  expect_load_error(path, CheckpointError::Kind::UnsupportedVersion, "format version 2, this build reads version 1");
}

TEST_CASE("checkpoint: a file for another character or architecture names the differing field") {
  test::ScopedTempDir dir("mf_nn", "ckpt_cfg");
  Tiny model(1);
  const std::string path = dir.file("c.mfckpt");
  save_checkpoint(path, make_checkpoint(model, nullptr, config_for("human", 512), 10));
  const Checkpoint c = load_checkpoint(path);
  // The same character and architecture; fields not asked for (iterations) may differ.
  check_config(c.config, {{"kind", "vq"}, {"character", "human"}, {"arch", {{"width", 512}, {"depth", 3}}}}, c.source);
  auto expect_mismatch = [&](const nlohmann::json& expected, const std::string& text) {
    try {
      check_config(c.config, expected, c.source);
      FAIL("expected a config mismatch");
    } catch (const CheckpointError& e) {
      INFO(e.what());
      CHECK(e.kind() == CheckpointError::Kind::ConfigMismatch);
      CHECK(std::string(e.what()).find(text) != std::string::npos);
      CHECK(std::string(e.what()).find(path) != std::string::npos);
    }
  };
  expect_mismatch({{"character", "spot"}}, "field 'character' is \"human\" in the file, expected \"spot\"");
  expect_mismatch({{"arch", {{"width", 256}}}}, "field 'arch.width' is 512 in the file, expected 256");
  expect_mismatch({{"kind", "flow"}}, "field 'kind' is \"vq\" in the file, expected \"flow\"");
  expect_mismatch({{"arch", {{"down_t", 2}}}}, "field 'arch.down_t' is missing in the file");
}

TEST_CASE("checkpoint: missing, extra and mis-shaped parameters are named, the model is left untouched") {
  test::ScopedTempDir dir("mf_nn", "ckpt_params");
  const std::string path = dir.file("p.mfckpt");
  Tiny model(1);
  save_checkpoint(path, make_checkpoint(model, nullptr, {}, 0));
  const Checkpoint c = load_checkpoint(path);

  auto expect_error = [&](Module& target, CheckpointError::Kind kind, const std::string& text) {
    try {
      load_module_state(c, target);
      FAIL("expected CheckpointError");
    } catch (const CheckpointError& e) {
      INFO(e.what());
      CHECK(e.kind() == kind);
      CHECK(std::string(e.what()).find(text) != std::string::npos);
    }
  };
  {
    Tiny other(5, /*inner_n=*/3);  // inner.weight [3, 3]
    const Tensor before = other.w.clone();
    expect_error(other, CheckpointError::Kind::ShapeMismatch,
                 "parameter 'inner.weight' has shape [2, 2] in the file, the model expects [3, 3]");
    CHECK(same_bits(other.w, before));  // checks run before any copy
  }
  {
    struct Bigger : Tiny {
      Bigger() : Tiny(3) { register_parameter("extra", Tensor::zeros({2})); }
    } bigger;
    expect_error(bigger, CheckpointError::Kind::MissingEntry, "parameter 'extra' [2] of the model is missing from the file");
  }
  {
    struct Smaller : Module {
      Smaller() : Module("Smaller") {
        register_parameter("w", Tensor::zeros({3, 4}));
        register_parameter("b", Tensor::zeros({4}));
      }
    } smaller;
    expect_error(smaller, CheckpointError::Kind::UnexpectedEntry, "the file has parameter 'inner.weight' [2, 2] that the model does not have");
  }
  // Optimizer state must match the optimizer's settings.
  AdamWOptions o;
  AdamW opt(model.named_parameters(), o);
  for (auto& nt : model.named_parameters()) nt.tensor.impl()->grad = Tensor::full(nt.tensor.shape(), 1.0f).impl_ptr();
  opt.step();
  save_checkpoint(path, make_checkpoint(model, &opt, {}, 1));
  o.beta2 = 0.99;
  AdamW other_opt(model.named_parameters(), o);
  try {
    load_optimizer_state(load_checkpoint(path), other_opt);
    FAIL("expected a config mismatch");
  } catch (const CheckpointError& e) {
    CHECK(e.kind() == CheckpointError::Kind::ConfigMismatch);
    CHECK(std::string(e.what()).find("field 'beta2' is 0.999 in the file, expected 0.99") != std::string::npos);
  }
  // No optimizer section.
  save_checkpoint(path, make_checkpoint(model, nullptr, {}, 1));
  AdamW plain(model.named_parameters(), {});
  CHECK_THROWS_AS(load_optimizer_state(load_checkpoint(path), plain), CheckpointError);
}

namespace {
void throw_mid_write(const char* stage) {
  if (std::strcmp(stage, "section:PARM") == 0) throw std::runtime_error("simulated disk failure");
}
void exit_mid_write(const char* stage) {
  if (std::strcmp(stage, "section:PARM") == 0) _exit(42);  // killed after half the file
}
void exit_before_rename(const char* stage) {
  if (std::strcmp(stage, "synced") == 0) _exit(43);  // killed after fsync, before the rename
}
struct HookReset {
  ~HookReset() { set_checkpoint_write_hook_for_testing(nullptr); }
};
}  // namespace

TEST_CASE("checkpoint: a failed or killed write never damages the previous checkpoint") {
  test::ScopedTempDir dir("mf_nn", "ckpt_atomic");
  HookReset reset;
  const std::string path = dir.file("run.mfckpt");
  Tiny model(1);
  save_checkpoint(path, make_checkpoint(model, nullptr, {{"n", 1}}, 100));
  const std::vector<char> original = read_bytes(path);

  Tiny next(2);
  const Checkpoint second = make_checkpoint(next, nullptr, {{"n", 2}}, 200);

  // 1. An exception half way (e.g. disk full): the temp file is removed, the old file intact.
  set_checkpoint_write_hook_for_testing(throw_mid_write);
  CHECK_THROWS_WITH(save_checkpoint(path, second), "simulated disk failure");
  set_checkpoint_write_hook_for_testing(nullptr);
  CHECK(read_bytes(path) == original);
  CHECK(load_checkpoint(path).step == 100);
  for (const auto& e : fs::directory_iterator(dir.path)) CHECK(e.path().filename() == "run.mfckpt");

  // 2. A process killed mid-write and 3. killed after fsync but before the rename: fork a
  // child that writes the second checkpoint and _exit()s at that point.
  for (auto [hook, code] : {std::pair<CheckpointWriteHook, int>{exit_mid_write, 42}, {exit_before_rename, 43}}) {
    std::fflush(nullptr);
    const pid_t child = ::fork();
    REQUIRE(child >= 0);
    if (child == 0) {
      set_checkpoint_write_hook_for_testing(hook);
      try {
        save_checkpoint(path, second);
      } catch (...) {
      }
      _exit(1);  // the hook did not fire
    }
    int status = 0;
    REQUIRE(::waitpid(child, &status, 0) == child);
    REQUIRE(WIFEXITED(status));
    CHECK(WEXITSTATUS(status) == code);
    // The old checkpoint still loads and verifies, byte for byte the same.
    CHECK(read_bytes(path) == original);
    const Checkpoint still = load_checkpoint(path);
    CHECK(still.step == 100);
    CHECK(still.config["n"] == 1);
    // The killed writer's temp file is left behind, and is not a valid checkpoint when cut.
    const std::string tmp = path + ".tmp." + std::to_string(child);
    CHECK(fs::exists(tmp));
    if (code == 42) CHECK_THROWS_AS(load_checkpoint(tmp), CheckpointError);
    if (code == 43) CHECK(load_checkpoint(tmp).step == 200);  // complete, just not renamed
    fs::remove(tmp);
  }

  // Finally a normal write succeeds over it.
  save_checkpoint(path, second);
  CHECK(load_checkpoint(path).step == 200);
}

TEST_CASE("checkpoint: duplicate names and unwritable paths are rejected") {
  test::ScopedTempDir dir("mf_nn", "ckpt_bad");
  Checkpoint c;
  c.add_rng("data", Rng(1));
  CHECK_THROWS_AS(c.add_rng("data", Rng(2)), std::invalid_argument);
  c.add_tensor("t", Tensor::zeros({1}));
  CHECK_THROWS_AS(c.add_index_tensor("t", IndexTensor::zeros({1})), std::invalid_argument);
  c.parameters.push_back({"x", Tensor::zeros({1})});
  c.buffers.push_back({"x", Tensor::zeros({1})});
  CHECK_THROWS_AS(save_checkpoint(dir.file("d.mfckpt"), c), std::invalid_argument);
  c.buffers.clear();
  try {
    save_checkpoint(dir.file("no/such/dir/d.mfckpt"), c);
    FAIL("expected an I/O error");
  } catch (const CheckpointError& e) {
    CHECK(e.kind() == CheckpointError::Kind::Io);
    CHECK(std::string(e.what()).find("cannot create") != std::string::npos);
  }
}
