// A tiny random model file for the infer tests, written with infer/model_file.h's writer under
// the tensor names infer/engine.cpp reads (what `moreflow export-model` writes for a run). No
// training code: the suite links mf_infer only. Characters "src" (D_src channels) and "tgt";
// conditions null and "root-vel-planar" (3 features). Stats are non-trivial (mean 0.1 c,
// std 0.5 + 0.01 c) so de-/normalisation is exercised.
#pragma once
#include <unistd.h>

#include <cmath>
#include <cstdint>
#include <filesystem>
#include <string>
#include <vector>

#include "core/rng.h"
#include "infer/model_file.h"

namespace mf::test {

struct TinyModelOptions {
  int64_t d_src = 12, d_tgt = 10, width = 16, code_dim = 8, nb_code = 32, depth = 2;
  int64_t d_model = 16, layers = 2, heads = 2, d_ff = 32;
  bool reverse = true;
  uint64_t seed = 5;
  int64_t down_t = 2;  // halvings of time: factor 2^down_t, window = 8 tokens x factor (32 frames)
};

inline void write_tiny_model(const std::string& path, const TinyModelOptions& o = {}) {
  infer::ModelFileWriter w;
  Rng rng(o.seed);
  auto rand = [&](const std::string& name, std::vector<int64_t> shape, float scale) {
    int64_t n = 1;
    for (int64_t d : shape) n *= d;
    std::vector<float> v(static_cast<size_t>(n));
    for (float& x : v) x = rng.uniform(-scale, scale);
    w.add(name, shape, v.data());
  };
  auto fill = [&](const std::string& name, std::vector<int64_t> shape, float value) {
    int64_t n = 1;
    for (int64_t d : shape) n *= d;
    std::vector<float> v(static_cast<size_t>(n), value);
    w.add(name, shape, v.data());
  };
  nlohmann::json& meta = w.meta();
  meta["format"] = "moreflow-retargeter";
  meta["fps"] = 30.0;
  meta["window"] = 8 * (int64_t{1} << o.down_t);
  meta["kappa_exponent"] = 1.0;
  auto side = [&](const std::string& key, const std::string& name, int64_t D, bool enc, bool dec) {
    nlohmann::json convs = nlohmann::json::object();
    auto conv = [&](const std::string& n, int64_t cin, int64_t cout, int64_t k, int64_t s, int64_t p, int64_t dil) {
      rand(key + "." + n + ".wt", {k * cin, cout}, 1.0f / std::sqrt(float(k * cin)));
      rand(key + "." + n + ".b", {cout}, 0.1f);
      convs[key + "." + n] = {cin, cout, k, s, p, dil};
    };
    auto blocks = [&](const std::string& st) {
      for (int64_t j = 0; j < o.depth; ++j) {
        int64_t dil = 1;
        for (int64_t i = 0; i < o.depth - 1 - j; ++i) dil *= 3;
        conv(st + ".b" + std::to_string(j) + ".c1", o.width, o.width, 3, 1, dil, dil);
        conv(st + ".b" + std::to_string(j) + ".c2", o.width, o.width, 1, 1, 0, 1);
      }
    };
    if (enc) {
      conv("enc.in", D, o.width, 3, 1, 1, 1);
      for (int64_t s = 0; s < o.down_t; ++s) {
        conv("enc.s" + std::to_string(s) + ".down", o.width, o.width, 4, 2, 1, 1);
        blocks("enc.s" + std::to_string(s));
      }
      conv("enc.out", o.width, o.code_dim, 3, 1, 1, 1);
    }
    if (dec) {
      conv("dec.in", o.code_dim, o.width, 3, 1, 1, 1);
      for (int64_t s = 0; s < o.down_t; ++s) {
        blocks("dec.s" + std::to_string(s));
        conv("dec.s" + std::to_string(s) + ".up", o.width, o.width, 3, 1, 1, 1);
      }
      conv("dec.mid", o.width, o.width, 3, 1, 1, 1);
      conv("dec.out", o.width, D, 3, 1, 1, 1);
    }
    rand(key + ".codebook", {o.nb_code, o.code_dim}, 1.0f);
    std::vector<double> mean(static_cast<size_t>(D)), sd(static_cast<size_t>(D));
    std::vector<std::string> channels;
    for (int64_t c = 0; c < D; ++c) {
      mean[c] = 0.1 * double(c), sd[c] = 0.5 + 0.01 * double(c);
      channels.push_back(name + ".ch" + std::to_string(c));
    }
    w.add(key + ".mean", {D}, mean.data());
    w.add(key + ".std", {D}, sd.data());
    meta["sides"][key] = {{"name", name}, {"channels", channels}, {"input_dim", D}, {"nb_code", o.nb_code},
                          {"code_dim", o.code_dim}, {"factor", int64_t{1} << o.down_t}, {"down_t", o.down_t}, {"depth", o.depth},
                          {"encoder", enc}, {"decoder", dec}, {"convs", convs}};
  };
  side("source", "src", o.d_src, true, o.reverse);
  side("target", "tgt", o.d_tgt, o.reverse, true);
  meta["conditions"] = {{{"name", "null"}, {"dim_source", 0}, {"dim_target", 0}},
                        {{"name", "root-vel-planar"}, {"dim_source", 3}, {"dim_target", 3}}};
  const int64_t d = o.d_model, V = 2 * o.nb_code, C = 2, md = 3;
  meta["flow"] = {{"d_model", d}, {"layers", o.layers}, {"heads", o.heads}, {"d_ff", o.d_ff}, {"seq_len", 8},
                  {"source_vocab", o.nb_code}, {"target_vocab", o.nb_code}, {"num_conditions", C}, {"cond_max_dim", md}};
  rand("flow.token_embedding", {V, d}, 1.0f);
  rand("flow.positions", {8, d}, 1.0f);
  rand("flow.null_condition", {d}, 0.1f);
  rand("flow.direction_embedding", {2, d}, 1.0f);
  const float s = 1.0f / std::sqrt(float(d));
  rand("flow.time0.wt", {d, d}, s), rand("flow.time0.b", {d}, s);
  rand("flow.time2.wt", {d, d}, s), rand("flow.time2.b", {d}, s);
  rand("flow.cond0.wt", {C + md, d}, 0.5f), rand("flow.cond0.b", {d}, 0.1f);
  rand("flow.cond2.wt", {d, d}, s), rand("flow.cond2.b", {d}, s);
  rand("flow.head_target.wt", {d, o.nb_code}, 3 * s), rand("flow.head_target.b", {o.nb_code}, 0.1f);
  rand("flow.head_source.wt", {d, o.nb_code}, 3 * s), rand("flow.head_source.b", {o.nb_code}, 0.1f);
  fill("flow.cond_mean", {C, md}, 0.2f);
  fill("flow.cond_std", {C, md}, 0.7f);
  for (int64_t i = 0; i < o.layers; ++i) {
    const std::string p = "flow.layer" + std::to_string(i) + ".";
    rand(p + "qkv.wt", {d, 3 * d}, s), rand(p + "qkv.b", {3 * d}, 0.1f);
    rand(p + "out.wt", {d, d}, s), rand(p + "out.b", {d}, 0.1f);
    rand(p + "ff1.wt", {d, o.d_ff}, s), rand(p + "ff1.b", {o.d_ff}, 0.1f);
    rand(p + "ff2.wt", {o.d_ff, d}, 1.0f / std::sqrt(float(o.d_ff))), rand(p + "ff2.b", {d}, 0.1f);
    fill(p + "norm1.w", {d}, 1.0f), fill(p + "norm1.b", {d}, 0.0f);
    fill(p + "norm2.w", {d}, 1.0f), fill(p + "norm2.b", {d}, 0.0f);
  }
  w.write(path);
}

// A fresh path under the build's temp folder for this test.
inline std::string tiny_model_path(const std::string& tag) {
  return (std::filesystem::temp_directory_path() / ("mf-infer-test-" + tag + "-" + std::to_string(::getpid()) + ".mfm")).string();
}

// Random de-normalised frames [32, D] around the tiny model's stats.
inline std::vector<float> tiny_frames(int64_t D, uint64_t seed, int64_t frames = 32) {
  Rng r(seed);
  std::vector<float> x(static_cast<size_t>(frames * D));
  for (int64_t t = 0; t < frames; ++t)
    for (int64_t c = 0; c < D; ++c) x[t * D + c] = static_cast<float>(0.1 * c + (0.5 + 0.01 * c) * r.uniform(-1, 1));
  return x;
}

}  // namespace mf::test
