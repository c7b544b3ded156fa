// A trained (or randomly initialised) flow run -> the .mfm model file of infer/model_file.h.
//
// Header-only on purpose: mf_infer must not link the training stack (nn, vq, flow, kinematics),
// while the two programs that export (cli `moreflow export-model`, bench `moreflow-bench embed`)
// link it anyway. Weights are written in the inference layout: linear layers as W^T [in, out],
// convs as [k cin, cout] (wt[(j cin + c) cout + o] = W[o, c, j]), every tensor named as
// infer/engine.cpp reads it. Also here: random_flow_run(), a FlowRun of given shapes with random
// weights (for the bench and the tests: latency does not depend on the weights).
#pragma once
#include <memory>
#include <stdexcept>
#include <string>
#include <vector>

#include "core/tensor.h"
#include "flow/retarget.h"
#include "infer/model_file.h"
#include "kinematics/character/motion_features.h"
#include "vq/load_tokenizer.h"
#include "vq/model.h"

namespace mf::infer {

namespace export_detail {

template <class M>
const M& child_as(const Module& m, const char* what) {
  const M* p = dynamic_cast<const M*>(&m);
  if (!p) throw std::invalid_argument(std::string("export-model: ") + what + " is a " + m.type_name() + ", not the expected layer");
  return *p;
}

inline std::vector<float> transposed(const Tensor& w_in) {  // W [out, in] -> W^T [in, out]
  const Tensor w = w_in.contiguous();
  const int64_t O = w.size(0), I = w.size(1);
  std::vector<float> t(static_cast<size_t>(O * I));
  for (int64_t o = 0; o < O; ++o)
    for (int64_t i = 0; i < I; ++i) t[i * O + o] = w.data()[o * I + i];
  return t;
}

inline void add_linear(ModelFileWriter& w, const std::string& name, const Linear& l) {
  w.add(name + ".wt", {l.in_features, l.out_features}, transposed(l.weight).data());
  std::vector<float> b(static_cast<size_t>(l.out_features), 0.0f);
  if (l.bias.defined()) std::copy(l.bias.data(), l.bias.data() + l.out_features, b.begin());
  w.add(name + ".b", {l.out_features}, b.data());
}

inline void add_tensor(ModelFileWriter& w, const std::string& name, const Tensor& t_in) {
  const Tensor t = t_in.contiguous();
  const Shape sh = t.shape();
  w.add(name, std::vector<int64_t>(sh.dims.begin(), sh.dims.begin() + sh.ndim), t.data());
}

inline void add_conv(ModelFileWriter& w, nlohmann::json& convs, const std::string& name, const Module& m) {
  const Conv1d& c = child_as<Conv1d>(m, "a conv layer");
  const Tensor wt = c.weight.contiguous();  // [cout, cin, k]
  const int64_t O = c.out_channels, I = c.in_channels, K = c.kernel_size;
  std::vector<float> t(static_cast<size_t>(K * I * O));
  for (int64_t o = 0; o < O; ++o)
    for (int64_t i = 0; i < I; ++i)
      for (int64_t j = 0; j < K; ++j) t[(j * I + i) * O + o] = wt.data()[(o * I + i) * K + j];
  w.add(name + ".wt", {K * I, O}, t.data());
  std::vector<float> b(static_cast<size_t>(O), 0.0f);
  if (c.bias.defined()) std::copy(c.bias.data(), c.bias.data() + O, b.begin());
  w.add(name + ".b", {O}, b.data());
  convs[name] = {I, O, K, c.stride, c.padding, c.dilation};
}

// One character's tokenizer halves, named "<side>.enc.*" / "<side>.dec.*".
inline nlohmann::json add_side(ModelFileWriter& w, const std::string& key, const vq::VqVae& vq,
                               const kin::LoadedCharacter& lc, const kin::FeatureStats& stats, bool encoder, bool decoder) {
  nlohmann::json convs = nlohmann::json::object();
  const int64_t down_t = vq.arch.down_t;
  auto blocks = [&](const Module& m, const std::string& stage) {
    const vq::Resnet1D& r = child_as<vq::Resnet1D>(m, "a resnet");
    if (int64_t(r.model->size()) != vq.arch.depth) throw std::invalid_argument("export-model: resnet depth differs from the arch");
    for (size_t i = 0; i < r.model->size(); ++i) {
      const vq::ResConv1DBlock& b = child_as<vq::ResConv1DBlock>((*r.model)[i], "a res block");
      const std::string p = key + "." + stage + ".b" + std::to_string(i);
      add_conv(w, convs, p + ".c1", *b.conv1);
      add_conv(w, convs, p + ".c2", *b.conv2);
    }
  };
  if (encoder) {
    const Sequential& enc = *vq.encoder->model;
    add_conv(w, convs, key + ".enc.in", enc[0]);
    for (int64_t s = 0; s < down_t; ++s) {
      const Sequential& st = child_as<Sequential>(enc[2 + s], "an encoder stage");
      add_conv(w, convs, key + ".enc.s" + std::to_string(s) + ".down", st[0]);
      blocks(st[1], "enc.s" + std::to_string(s));
    }
    add_conv(w, convs, key + ".enc.out", enc[2 + down_t]);
  }
  if (decoder) {
    const Sequential& dec = *vq.decoder->model;
    add_conv(w, convs, key + ".dec.in", dec[0]);
    for (int64_t s = 0; s < down_t; ++s) {
      const Sequential& st = child_as<Sequential>(dec[2 + s], "a decoder stage");
      blocks(st[0], "dec.s" + std::to_string(s));
      child_as<Upsample>(st[1], "the decoder upsampling");
      add_conv(w, convs, key + ".dec.s" + std::to_string(s) + ".up", st[2]);
    }
    add_conv(w, convs, key + ".dec.mid", dec[2 + down_t]);
    add_conv(w, convs, key + ".dec.out", dec[4 + down_t]);
  }
  add_tensor(w, key + ".codebook", vq.quantizer->codebook);
  const kin::FeatureLayout layout = kin::make_feature_layout(*lc.character);
  if (int64_t(stats.mean.size()) != layout.dim || vq.arch.input_dim != layout.dim)
    throw std::invalid_argument("export-model: " + key + " stats / tokenizer width differ from " + lc.character->name() +
                                "'s feature layout (" + std::to_string(layout.dim) + ")");
  w.add(key + ".mean", {layout.dim}, stats.mean.data());
  w.add(key + ".std", {layout.dim}, stats.std.data());
  return {{"name", lc.character->name()}, {"channels", layout.names}, {"input_dim", layout.dim},
          {"nb_code", vq.arch.nb_code}, {"code_dim", vq.arch.code_dim}, {"factor", vq.arch.downsample_factor()},
          {"down_t", down_t}, {"depth", vq.arch.depth}, {"encoder", encoder}, {"decoder", decoder}, {"convs", convs}};
}

}  // namespace export_detail

// The model file of `run` (reverse: also the target encoder and source decoder), ready to write
// or to serialize into memory (infer/fast_sampler.h).
inline ModelFileWriter flow_model_writer(const flow::FlowRun& run, bool reverse, const nlohmann::json& origin) {
  using namespace export_detail;
  if (!run.model)
    throw std::invalid_argument("export-model: " + run.path +
                                " is a continuous-latent flow run (train.latent \"continuous\"); the model file format and the "
                                "C inference library support only the discrete codebook flow");
  if (run.pair.condition_segments > 1)
    throw std::invalid_argument("export-model: " + run.path + " feeds the condition input Phi of " +
                                std::to_string(run.pair.condition_segments) +
                                " window segments (train.segment_condition); the model file format and the C inference "
                                "library take the whole window's Phi only");
  const flow::FlowModel& m = *run.model;
  ModelFileWriter w;
  nlohmann::json& meta = w.meta();
  meta["format"] = "moreflow-retargeter";
  meta["fps"] = run.pair.fps;
  meta["window"] = run.pair.window;
  meta["kappa_exponent"] = run.kappa.exponent;
  meta["origin"] = origin;
  meta["sides"]["source"] = add_side(w, "source", *run.pair.source_tok.model, run.pair.source_lc, run.pair.source_stats, true, reverse);
  meta["sides"]["target"] = add_side(w, "target", *run.pair.target_tok.model, run.pair.target_lc, run.pair.target_stats, reverse, true);
  nlohmann::json conds = nlohmann::json::array();
  for (const kin::PairCondition& c : run.pair.conditions)
    conds.push_back({{"name", c.name}, {"dim_source", c.source.dim()}, {"dim_target", c.target.dim()}});
  meta["conditions"] = conds;
  const flow::FlowArch& a = m.arch;
  meta["flow"] = {{"d_model", a.d_model}, {"layers", a.layers}, {"heads", a.heads}, {"d_ff", a.d_ff}, {"seq_len", a.seq_len},
                  {"source_vocab", a.source_vocab}, {"target_vocab", a.target_vocab}, {"num_conditions", a.num_conditions},
                  {"cond_max_dim", a.cond_max_dim}, {"layer_norm_eps", m.layers.empty() ? 1e-5 : m.layers[0]->eps}};
  add_tensor(w, "flow.token_embedding", m.token_embedding->weight);
  add_tensor(w, "flow.positions", m.positions);
  add_tensor(w, "flow.null_condition", m.null_condition);
  add_tensor(w, "flow.direction_embedding", m.direction_embedding->weight);
  add_linear(w, "flow.time0", child_as<Linear>((*m.time_mlp)[0], "time_mlp.0"));
  add_linear(w, "flow.time2", child_as<Linear>((*m.time_mlp)[2], "time_mlp.2"));
  add_linear(w, "flow.cond0", child_as<Linear>((*m.cond_mlp)[0], "cond_mlp.0"));
  add_linear(w, "flow.cond2", child_as<Linear>((*m.cond_mlp)[2], "cond_mlp.2"));
  add_linear(w, "flow.head_target", *m.head_target);
  add_linear(w, "flow.head_source", *m.head_source);
  add_tensor(w, "flow.cond_mean", m.cond_mean);
  add_tensor(w, "flow.cond_std", m.cond_std);
  for (size_t i = 0; i < m.layers.size(); ++i) {
    const flow::TransformerEncoderLayer& l = *m.layers[i];
    const std::string p = "flow.layer" + std::to_string(i) + ".";
    const int64_t d = l.d_model;
    w.add(p + "qkv.wt", {d, 3 * d}, transposed(l.self_attn->in_proj_weight).data());
    add_tensor(w, p + "qkv.b", l.self_attn->in_proj_bias);
    add_linear(w, p + "out", *l.self_attn->out_proj);
    add_linear(w, p + "ff1", *l.linear1);
    add_linear(w, p + "ff2", *l.linear2);
    add_tensor(w, p + "norm1.w", l.norm1->weight);
    add_tensor(w, p + "norm1.b", l.norm1->bias);
    add_tensor(w, p + "norm2.w", l.norm2->weight);
    add_tensor(w, p + "norm2.b", l.norm2->bias);
  }
  return w;
}

// Writes `run` to `path` atomically. reverse: also the target encoder and source decoder.
inline void export_flow_run(const flow::FlowRun& run, const std::string& path, bool reverse, const nlohmann::json& origin) {
  flow_model_writer(run, reverse, origin).write(path);
}

// A FlowRun of the given shapes with random weights (flow Rng(seed), tokenizers Rng(seed + 1, + 2),
// codebooks uniform in [-1, 1]), stats mean 0 / std 1, conditions from build_condition_set.
inline flow::FlowRun random_flow_run(const std::string& source, const std::string& target, vq::VqArch vs, vq::VqArch vt,
                                     flow::FlowArch fa, const std::vector<std::string>& conditions, uint64_t seed) {
  flow::FlowRun run;
  run.pair.source_lc = kin::load_character_by_name(source);
  run.pair.target_lc = kin::load_character_by_name(target);
  auto tok = [&](const kin::LoadedCharacter& lc, vq::VqArch arch, uint64_t s, kin::FeatureStats& st) {
    arch.input_dim = kin::make_feature_layout(*lc.character).dim;
    vq::LoadedTokenizer t = vq::random_tokenizer(arch, s, s + 100, lc.character->name());
    st.mean.assign(static_cast<size_t>(arch.input_dim), 0.0);
    st.std.assign(static_cast<size_t>(arch.input_dim), 1.0);
    return t;
  };
  run.pair.source_tok = tok(run.pair.source_lc, vs, seed + 1, run.pair.source_stats);
  run.pair.target_tok = tok(run.pair.target_lc, vt, seed + 2, run.pair.target_stats);
  run.pair.window = 32;
  run.pair.fps = 30.0;
  run.pair.conditions = kin::build_condition_set(run.pair.source_lc, run.pair.target_lc, conditions);
  fa.seq_len = run.pair.window / vs.downsample_factor();
  fa.source_vocab = vs.nb_code;
  fa.target_vocab = vt.nb_code;
  fa.num_conditions = static_cast<int64_t>(run.pair.conditions.size());
  fa.cond_max_dim = 0;
  for (const auto& c : run.pair.conditions) fa.cond_max_dim = std::max<int64_t>({fa.cond_max_dim, c.source.dim(), c.target.dim()});
  run.model = std::make_shared<flow::FlowModel>(fa, seed);
  // non-trivial condition statistics, so the normalisation path is exercised
  std::vector<std::vector<double>> mean(fa.num_conditions), sd(fa.num_conditions);
  for (int64_t c = 0; c < fa.num_conditions; ++c)
    for (int64_t j = 0; j < fa.cond_max_dim; ++j) mean[c].push_back(0.1 * double(j)), sd[c].push_back(0.5 + 0.1 * double(c));
  run.model->set_condition_stats(mean, sd);
  run.model->eval();
  run.model->prepare_inference();
  run.path = "random";
  return run;
}

}  // namespace mf::infer
