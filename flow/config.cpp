// Flow config parsing (see config.h).
#include "flow/config.h"

#include <algorithm>
#include <cmath>
#include <set>
#include <stdexcept>
#include <string_view>

#include "kinematics/formats/json_file.h"
#include "nn/json_integer.h"

namespace mf::flow {

namespace {

void check_keys(const nlohmann::json& j, const std::set<std::string>& allowed, const std::string& where) {
  if (!j.is_object()) throw std::invalid_argument(where + ": expected a JSON object");
  for (auto it = j.begin(); it != j.end(); ++it)
    if (!allowed.count(it.key())) throw std::invalid_argument(where + ": unknown field '" + it.key() + "'");
}

template <class V>
void read(const nlohmann::json& j, const char* key, V& out, const std::string& where) {
  if (!j.contains(key)) return;
  if (!json_fits<V>(j.at(key)))
    throw std::invalid_argument(where + ": field '" + key + "' expected an integer, found " + j.at(key).dump());
  try {
    out = j.at(key).get<V>();
  } catch (const nlohmann::json::exception&) {
    throw std::invalid_argument(where + ": field '" + key + "' has the wrong type (" + j.at(key).dump() + ")");
  }
}

}  // namespace

nlohmann::json FlowArch::to_json() const {
  nlohmann::json j = {{"d_model", d_model},           {"layers", layers},
                      {"heads", heads},               {"d_ff", d_ff},
                      {"dropout", dropout},           {"seq_len", seq_len},
                      {"source_vocab", source_vocab}, {"target_vocab", target_vocab},
                      {"num_conditions", num_conditions}, {"cond_max_dim", cond_max_dim}};
  if (code_dim > 0) j["code_dim"] = code_dim;  // continuous variant only: discrete configs unchanged
  return j;
}

void FlowArch::validate(const std::string& origin) const {
  auto bad = [&](const std::string& f, const std::string& why) {
    throw std::invalid_argument(origin + ": arch field '" + f + "' " + why);
  };
  if (d_model < 1) bad("d_model", "must be >= 1");
  if (heads < 1 || d_model % heads != 0) bad("heads", "must divide d_model (" + std::to_string(d_model) + ")");
  if (layers < 1) bad("layers", "must be >= 1");
  if (d_ff < 1) bad("d_ff", "must be >= 1");
  if (!(dropout >= 0 && dropout < 1)) bad("dropout", "must be in [0, 1)");
  if (seq_len < 1) bad("seq_len", "must be >= 1");
  if (source_vocab < 1 || target_vocab < 1) bad("source_vocab/target_vocab", "must be >= 1");
  if (num_conditions < 1) bad("num_conditions", "must be >= 1 (null)");
  if (cond_max_dim < 0) bad("cond_max_dim", "must be >= 0");
  if (code_dim < 0) bad("code_dim", "must be >= 0");
}

FlowArch flow_arch_from_json(const nlohmann::json& j, const std::string& origin) {
  const std::string where = origin + ": arch";
  check_keys(j, {"d_model", "layers", "heads", "d_ff", "dropout", "seq_len", "source_vocab", "target_vocab",
                 "num_conditions", "cond_max_dim", "code_dim"}, where);
  FlowArch a;
  read(j, "d_model", a.d_model, where);
  read(j, "layers", a.layers, where);
  read(j, "heads", a.heads, where);
  read(j, "d_ff", a.d_ff, where);
  read(j, "dropout", a.dropout, where);
  read(j, "seq_len", a.seq_len, where);
  read(j, "source_vocab", a.source_vocab, where);
  read(j, "target_vocab", a.target_vocab, where);
  read(j, "num_conditions", a.num_conditions, where);
  read(j, "cond_max_dim", a.cond_max_dim, where);
  read(j, "code_dim", a.code_dim, where);
  a.validate(origin);
  return a;
}

nlohmann::json FlowTrainOptions::to_json() const {
  nlohmann::json j = {{"iterations", iterations}, {"batch", batch}, {"coupling", coupling},
          {"coupling_metric", coupling_metric}, {"coupling_k", coupling_k},
          {"lr", lr}, {"min_lr", min_lr}, {"warmup", warmup}, {"beta1", beta1}, {"beta2", beta2},
          {"weight_decay", weight_decay}, {"grad_clip", grad_clip}, {"alpha", alpha}, {"p_mask", p_mask},
          {"kappa_exponent", kappa_exponent}, {"reverse", reverse}, {"window_stride", window_stride},
          {"conditions", conditions}, {"seed", seed}, {"log_every", log_every},
          {"checkpoint_every", checkpoint_every}};
  if (latent != "discrete") j["latent"] = latent;  // discrete checkpoints keep their config
  if (coupling_segments != 1) j["coupling_segments"] = coupling_segments;  // so do unsegmented runs
  if (segment_condition) j["segment_condition"] = true;                       // and whole-window inputs
  if (!coupling_base.empty()) {                                                // and c-only couplings
    j["coupling_base"] = coupling_base;
    j["coupling_base_weight"] = coupling_base_weight;
  }
  if (!condition_weights.empty()) j["condition_weights"] = condition_weights;  // and uniformly drawn ones
  if (precision != "fp32") j["precision"] = precision;                         // and fp32 runs
  return j;
}

std::vector<std::string> FlowTrainOptions::drop_missing_coupling_base(const std::vector<std::string>& condition_names,
                                                                      const std::string& origin) {
  std::vector<std::string> kept, dropped;
  for (const std::string& name : coupling_base) {
    const bool known = name != "null" && std::find(condition_names.begin(), condition_names.end(), name) != condition_names.end();
    (known ? kept : dropped).push_back(name);
  }
  if (!coupling_base.empty() && kept.empty()) {
    std::string all;
    for (const std::string& n : condition_names)
      if (n != "null") all += (all.empty() ? "" : ", ") + n;
    throw std::invalid_argument(origin + ": train.coupling_base: none of its conditions is in the pair's set (" + all + ")");
  }
  coupling_base = kept;
  return dropped;
}

void FlowTrainOptions::validate(const std::string& origin) const {
  auto bad = [&](const std::string& f, const std::string& why) {
    throw std::invalid_argument(origin + ": train field '" + f + "' " + why);
  };
  if (iterations < 1) bad("iterations", "must be >= 1");
  if (coupling_k < 1) bad("coupling_k", "must be >= 1");
  if (batch < 1 || batch > coupling_k) bad("batch", "must be in [1, coupling_k = " + std::to_string(coupling_k) + "]");
  if (coupling != "nn" && coupling != "ot" && coupling != "random" && coupling != "paired")
    bad("coupling", "must be \"nn\", \"ot\", \"random\" or \"paired\" (got \"" + coupling + "\")");
  if (coupling_metric != "sqeuclidean" && coupling_metric != "cosine")
    bad("coupling_metric", "must be \"sqeuclidean\" or \"cosine\" (got \"" + coupling_metric + "\")");
  if (!(lr > 0)) bad("lr", "must be > 0");
  if (warmup < 0 || warmup >= iterations) bad("warmup", "must be in [0, iterations)");
  if (!(alpha >= 0)) bad("alpha", "must be >= 0");
  if (!(p_mask >= 0 && p_mask <= 1)) bad("p_mask", "must be in [0, 1]");
  if (!(kappa_exponent > 0)) bad("kappa_exponent", "must be > 0");
  if (window_stride < 1) bad("window_stride", "must be >= 1");
  if (coupling_segments < 1) bad("coupling_segments", "must be >= 1");
  if (segment_condition && coupling_segments < 2) bad("segment_condition", "needs coupling_segments >= 2 (the segments it feeds)");
  if (segment_condition && latent != "discrete") bad("segment_condition", "applies to the discrete flow only (latent \"discrete\")");
  if (!(coupling_base_weight >= 0) || !std::isfinite(coupling_base_weight)) bad("coupling_base_weight", "must be finite and >= 0");
  for (const auto& [name, w] : condition_weights)  // names are checked against the run's set by FlowPairDraw
    if (!(w >= 0) || !std::isfinite(w)) bad("condition_weights", "must map names to finite weights >= 0 ('" + name + "')");
  if (log_every < 1) bad("log_every", "must be >= 1");
  if (checkpoint_every < 1) bad("checkpoint_every", "must be >= 1");
  if (latent != "discrete" && latent != "continuous")
    bad("latent", "must be \"discrete\" or \"continuous\" (got \"" + latent + "\")");
  if (precision != "fp32" && precision != "bf16") bad("precision", "must be \"fp32\" or \"bf16\" (got \"" + precision + "\")");
}

FlowConfig parse_flow_config(const nlohmann::json& j, const std::string& origin) {
  check_keys(j, {"name", "comment", "arch", "train"}, origin);
  FlowConfig c;
  c.document = j;
  c.name = origin;
  read(j, "name", c.name, origin);  // a non-string name is a wrong type (fuzz_flow_config found json::value's type_error)
  if (j.contains("arch")) {
    // code_dim is derived from the tokenizers (train.latent "continuous") and only read back from
    // checkpoints; in a config file it would mark a discrete run's checkpoint as continuous.
    if (j.at("arch").is_object() && j.at("arch").contains("code_dim"))
      throw std::invalid_argument(origin + ": arch field 'code_dim' is not a config field (the continuous variant "
                                  "takes it from the tokenizers; set train.latent \"continuous\" instead)");
    c.arch = flow_arch_from_json(j.at("arch"), origin);
  }
  if (j.contains("train")) {
    const nlohmann::json& t = j.at("train");
    const std::string where = origin + ": train";
    check_keys(t, {"iterations", "batch", "coupling", "coupling_metric", "coupling_k", "lr", "min_lr", "warmup", "beta1", "beta2",
                   "weight_decay", "grad_clip", "alpha", "p_mask", "kappa_exponent", "reverse", "window_stride",
                   "conditions", "seed", "log_every", "checkpoint_every", "latent", "coupling_segments",
                   "segment_condition", "coupling_base", "coupling_base_weight", "condition_weights", "precision"}, where);
    FlowTrainOptions& o = c.train;
    read(t, "iterations", o.iterations, where);
    read(t, "batch", o.batch, where);
    read(t, "coupling", o.coupling, where);
    read(t, "coupling_metric", o.coupling_metric, where);
    read(t, "coupling_k", o.coupling_k, where);
    read(t, "lr", o.lr, where);
    read(t, "min_lr", o.min_lr, where);
    read(t, "warmup", o.warmup, where);
    read(t, "beta1", o.beta1, where);
    read(t, "beta2", o.beta2, where);
    read(t, "weight_decay", o.weight_decay, where);
    read(t, "grad_clip", o.grad_clip, where);
    read(t, "alpha", o.alpha, where);
    read(t, "p_mask", o.p_mask, where);
    read(t, "kappa_exponent", o.kappa_exponent, where);
    read(t, "reverse", o.reverse, where);
    read(t, "window_stride", o.window_stride, where);
    read(t, "conditions", o.conditions, where);
    read(t, "seed", o.seed, where);
    read(t, "log_every", o.log_every, where);
    read(t, "checkpoint_every", o.checkpoint_every, where);
    read(t, "latent", o.latent, where);
    read(t, "coupling_segments", o.coupling_segments, where);
    read(t, "segment_condition", o.segment_condition, where);
    read(t, "coupling_base", o.coupling_base, where);
    read(t, "coupling_base_weight", o.coupling_base_weight, where);
    read(t, "condition_weights", o.condition_weights, where);
    read(t, "precision", o.precision, where);
  }
  c.train.validate(origin);
  return c;
}

std::string builtin_flow_config_text(const std::string& name) { return kin::builtin_config_text("flow", name); }

FlowConfig load_flow_config(const std::string& name_or_path) {
  const kin::NamedConfigJson c =
      kin::read_named_config_json("flow", name_or_path, "paper, cpu, cpu-continuous or a .json path");
  return parse_flow_config(c.json, c.origin);
}

}  // namespace mf::flow
