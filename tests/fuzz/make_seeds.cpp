// mf_fuzz_seeds OUT_DIR: writes the binary and generated seed inputs of the fuzz targets, made by
// the engine's own writers, one folder per target:
//   OUT_DIR/dataset/tiny.mfds       a human dataset of 2 short clips (one with a raw track), split
//   OUT_DIR/checkpoint/tiny.ckpt    a small module with AdamW state after one step, an RNG,
//                                   an extra float and index tensor and a blob
//   OUT_DIR/model_file/tiny.mfm     tests/infer/tiny_model.h's random model file, at small sizes
//   OUT_DIR/qpos_csv/tiny.csv       3 frames of small_humanoid's qpos0
//   OUT_DIR/stream_line/{human,robot,robot_time}.txt   stream inputs (fuzz_stream_line.cpp's
//                                   first byte picks the character)
// tests/fuzz/CMakeLists.txt runs it as the setup of the fuzz tests; the text seeds come from
// assets/ and tests/ directly.
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <memory>
#include <string>
#include <vector>

#include "core/rng.h"
#include "fuzz_support.h"
#include "kinematics/character/mjcf_model.h"
#include "kinematics/character/motion_features.h"
#include "kinematics/character/qpos_csv.h"
#include "kinematics/character/spec.h"
#include "kinematics/dataset/dataset.h"
#include "kinematics/dataset/splits.h"
#include "nn/checkpoint.h"
#include "nn/module.h"
#include "nn/optim.h"
#include "tests/infer/tiny_model.h"

namespace fs = std::filesystem;
using namespace mf;

namespace {

Tensor filled(const Shape& s, Rng& rng) {
  Tensor t = Tensor::empty(s);
  for (int64_t i = 0; i < t.numel(); ++i) t.data()[i] = rng.uniform(-1, 1);
  return t;
}

struct SeedModule : Module {
  Tensor w, b;
  SeedModule() : Module("SeedModule") {
    Rng rng(3);
    w = register_parameter("w", filled({3, 4}, rng));
    b = register_parameter("b", filled({4}, rng));
    register_buffer("ema", filled({2}, rng));
    register_rng("noise", Rng(7, 1));
  }
};

void write_text(const fs::path& p, const std::string& s) {
  std::ofstream(p, std::ios::binary) << s;
}

void dataset_seed(const fs::path& dir, const kin::LoadedCharacter& human) {
  kin::DatasetBuilder b(human);
  const int D = kin::make_feature_layout(*human.character).dim;
  const int W = kin::raw_track_layout_of(*human.character).width();
  Rng rng(11);
  std::vector<kin::ClipTag> tags;
  for (int i = 0; i < 2; ++i) {
    const int T = 3 + i;
    const std::string name = "clip_" + std::to_string(i);
    std::vector<double> raw;
    if (i == 0) raw.assign(size_t(T) * W, 0.5);
    b.add_clip(name, "locomotion", 30.0, filled({T, D}, rng), raw);
    tags.push_back({name, "locomotion"});
  }
  b.set_split(kin::split_by_ratio(tags, {0.5, 0.5, 0.0}, 1));
  b.finish().save((dir / "tiny.mfds").string());
}

void checkpoint_seed(const fs::path& dir) {
  SeedModule m;
  AdamW opt(m.named_parameters(), AdamWOptions{});
  for (auto& nt : m.named_parameters()) nt.tensor.impl()->grad = Tensor::full(nt.tensor.shape(), 0.5f).impl_ptr();
  opt.step();
  Checkpoint c = make_checkpoint(m, &opt, {{"kind", "vq"}, {"character", "human"}}, 7);
  c.add_rng("data", Rng(9, 2));
  const int32_t ids[3] = {4, -1, 7};
  c.add_index_tensor("used_codes", IndexTensor::from({3}, ids));
  const float sums[2] = {1.5f, -2.25f};
  c.add_tensor("code_sum", Tensor::from({2}, sums));
  c.add_blob("note", "seed");
  save_checkpoint((dir / "tiny.ckpt").string(), c);
}

void qpos_seed(const fs::path& dir, const kin::MjcfModel& model) {
  std::vector<double> q;
  for (int t = 0; t < 3; ++t) q.insert(q.end(), model.qpos0(), model.qpos0() + model.nq());
  kin::write_qpos_csv((dir / "tiny.csv").string(), model, q.data(), 3, 30.0);
}

std::string row(const std::vector<double>& v, const char* sep) {
  std::string s;
  for (size_t i = 0; i < v.size(); ++i) s += (i ? sep : "") + std::to_string(v[i]);
  return s;
}

void stream_seeds(const fs::path& dir, const kin::LoadedCharacter& human, const kin::MjcfModel& robot) {
  std::vector<double> h(kin::raw_track_layout_of(*human.character).width(), 0.0);
  write_text(dir / "human.txt", "0# frames\n" + row(h, " ") + "\n" + row(h, " ") + "\n");
  std::vector<double> q(robot.qpos0(), robot.qpos0() + robot.nq());
  write_text(dir / "robot.txt", "1" + row(q, ",") + "\n");
  write_text(dir / "robot_time.txt", "1time,...\n0.0," + row(q, ",") + "\n0.033," + row(q, ",") + "\n");
}

}  // namespace

int main(int argc, char** argv) {
  if (argc != 2) {
    std::fprintf(stderr, "usage: mf_fuzz_seeds OUT_DIR\n");
    return 2;
  }
  const fs::path out = argv[1];
  for (const char* d : {"dataset", "checkpoint", "model_file", "qpos_csv", "stream_line"}) fs::create_directories(out / d);
  const kin::LoadedCharacter human = kin::load_character(fuzz::source_path("assets/characters/human.json"));
  kin::MjcfLoadOptions o;
  o.print_warnings = false;
  const kin::MjcfModel robot = kin::MjcfModel::load_file(fuzz::source_path("assets/models/small_humanoid.xml"), o);
  dataset_seed(out / "dataset", human);
  checkpoint_seed(out / "checkpoint");
  test::TinyModelOptions small;  // a few KiB: every execution checksums and parses the whole file
  small.d_src = 4, small.d_tgt = 3, small.width = 4, small.code_dim = 2, small.nb_code = 4, small.depth = 1;
  small.d_model = 4, small.layers = 1, small.heads = 1, small.d_ff = 8;
  test::write_tiny_model((out / "model_file" / "tiny.mfm").string(), small);
  qpos_seed(out / "qpos_csv", robot);
  stream_seeds(out / "stream_line", human, robot);
  std::printf("mf_fuzz_seeds: wrote seeds under %s\n", out.string().c_str());
  return 0;
}
