// Tokenizer config parsing (see config.h).
#include "vq/config.h"

#include <set>
#include <stdexcept>

#include "core/precision.h"
#include "kinematics/formats/json_file.h"
#include "nn/json_integer.h"

namespace mf::vq {

namespace {

[[noreturn]] void fail(const std::string& origin, const std::string& what) {
  throw std::invalid_argument(origin + ": " + what);
}

void check_keys(const nlohmann::json& j, const std::set<std::string>& allowed, const std::string& origin,
                const std::string& where) {
  if (!j.is_object()) fail(origin, "'" + where + "' must be an object, found " + j.dump());
  for (auto it = j.begin(); it != j.end(); ++it)
    if (!allowed.count(it.key())) fail(origin, "unknown field '" + where + "." + it.key() + "'");
}

template <class V>
void read_field(const nlohmann::json& j, const char* key, V& out, const std::string& origin, const std::string& where) {
  if (!j.contains(key)) return;
  if (!json_fits<V>(j.at(key)))
    fail(origin, "field '" + where + "." + key + "': expected an integer, found " + j.at(key).dump());
  try {
    out = j.at(key).get<V>();
  } catch (const nlohmann::json::exception& e) {
    fail(origin, "field '" + where + "." + key + "': " + e.what());
  }
}

void read_arch(const nlohmann::json& j, VqArch& a, const std::string& origin, const std::string& where) {
  check_keys(j, {"nb_code", "code_dim", "width", "depth", "down_t", "stride_t", "dilation_growth"}, origin, where);
  read_field(j, "nb_code", a.nb_code, origin, where);
  read_field(j, "code_dim", a.code_dim, origin, where);
  read_field(j, "width", a.width, origin, where);
  read_field(j, "depth", a.depth, origin, where);
  read_field(j, "down_t", a.down_t, origin, where);
  read_field(j, "stride_t", a.stride_t, origin, where);
  read_field(j, "dilation_growth", a.dilation_growth, origin, where);
}

}  // namespace

int64_t VqArch::downsample_factor() const {
  int64_t f = 1;
  for (int64_t i = 0; i < down_t; ++i) f *= stride_t;
  return f;
}

nlohmann::json VqArch::to_json() const {
  return {{"input_dim", input_dim}, {"nb_code", nb_code}, {"code_dim", code_dim}, {"width", width},
          {"depth", depth}, {"down_t", down_t}, {"stride_t", stride_t}, {"dilation_growth", dilation_growth}};
}

void VqArch::validate(const std::string& origin) const {
  auto pos = [&](int64_t v, const char* name) {
    if (v < 1) fail(origin, std::string("arch.") + name + " must be >= 1, found " + std::to_string(v));
  };
  pos(nb_code, "nb_code");
  pos(code_dim, "code_dim");
  pos(width, "width");
  pos(depth, "depth");
  if (down_t < 0) fail(origin, "arch.down_t must be >= 0, found " + std::to_string(down_t));
  // The decoder undoes each stage with a nearest x2 upsampling (T2M-GPT), so only 2 round-trips.
  if (stride_t != 2) fail(origin, "arch.stride_t must be 2 (the decoder upsamples x2 per stage), found " + std::to_string(stride_t));
  pos(dilation_growth, "dilation_growth");
}

nlohmann::json VqTrainOptions::to_json() const {
  nlohmann::json j = {{"batch", batch}, {"iterations", iterations}, {"window", window}, {"lr", lr}, {"warmup", warmup},
          {"milestones", milestones}, {"gamma", gamma}, {"beta1", beta1}, {"beta2", beta2},
          {"weight_decay", weight_decay}, {"grad_clip", grad_clip}, {"commit_beta", commit_beta},
          {"ema_mu", ema_mu}, {"position_loss_weight", position_loss_weight}, {"seed", seed},
          {"log_every", log_every}, {"checkpoint_every", checkpoint_every}, {"eval_stride", eval_stride}};
  if (acceleration_loss_weight != 0) j["acceleration_loss_weight"] = acceleration_loss_weight;  // older runs stay byte-identical
  if (precision != "fp32") j["precision"] = precision;  // likewise
  return j;
}

void VqTrainOptions::validate(const std::string& origin) const {
  if (batch < 1) fail(origin, "train.batch must be >= 1, found " + std::to_string(batch));
  if (iterations < 1) fail(origin, "train.iterations must be >= 1, found " + std::to_string(iterations));
  if (window < 1) fail(origin, "train.window must be >= 1, found " + std::to_string(window));
  if (!(lr > 0)) fail(origin, "train.lr must be > 0");
  if (warmup < 0) fail(origin, "train.warmup must be >= 0");
  for (size_t i = 1; i < milestones.size(); ++i)
    if (milestones[i] <= milestones[i - 1]) fail(origin, "train.milestones must be increasing");
  if (!(ema_mu > 0 && ema_mu < 1)) fail(origin, "train.ema_mu must be in (0, 1)");
  if (commit_beta < 0 || position_loss_weight < 0 || acceleration_loss_weight < 0)
    fail(origin, "train.commit_beta, position_loss_weight and acceleration_loss_weight must be >= 0");
  if (log_every < 1 || checkpoint_every < 1 || eval_stride < 1)
    fail(origin, "train.log_every, checkpoint_every and eval_stride must be >= 1");
  parse_precision_setting(precision, origin + ": train.precision");
}

VqConfig parse_vq_config(const nlohmann::json& j, const std::string& character, const std::string& origin) {
  check_keys(j, {"name", "comment", "arch", "overrides", "train"}, origin, "");
  VqConfig c;
  c.document = j;
  read_field(j, "name", c.name, origin, "");
  if (j.contains("arch")) read_arch(j["arch"], c.arch, origin, "arch");
  if (j.contains("overrides")) {
    if (!j["overrides"].is_array()) fail(origin, "'overrides' must be an array");
    for (size_t i = 0; i < j["overrides"].size(); ++i) {
      const auto& o = j["overrides"][i];
      const std::string where = "overrides[" + std::to_string(i) + "]";
      check_keys(o, {"characters", "arch"}, origin, where);
      std::vector<std::string> names;
      read_field(o, "characters", names, origin, where);
      for (const auto& n : names)
        if (n == character && o.contains("arch")) read_arch(o["arch"], c.arch, origin, where + ".arch");
    }
  }
  if (j.contains("train")) {
    const auto& t = j["train"];
    check_keys(t, {"batch", "iterations", "window", "lr", "warmup", "milestones", "gamma", "beta1", "beta2",
                   "weight_decay", "grad_clip", "commit_beta", "ema_mu", "position_loss_weight",
                   "acceleration_loss_weight", "seed", "precision", "log_every", "checkpoint_every", "eval_stride"},
               origin, "train");
    auto& o = c.train;
    read_field(t, "batch", o.batch, origin, "train");
    read_field(t, "iterations", o.iterations, origin, "train");
    read_field(t, "window", o.window, origin, "train");
    read_field(t, "lr", o.lr, origin, "train");
    read_field(t, "warmup", o.warmup, origin, "train");
    read_field(t, "milestones", o.milestones, origin, "train");
    read_field(t, "gamma", o.gamma, origin, "train");
    read_field(t, "beta1", o.beta1, origin, "train");
    read_field(t, "beta2", o.beta2, origin, "train");
    read_field(t, "weight_decay", o.weight_decay, origin, "train");
    read_field(t, "grad_clip", o.grad_clip, origin, "train");
    read_field(t, "commit_beta", o.commit_beta, origin, "train");
    read_field(t, "ema_mu", o.ema_mu, origin, "train");
    read_field(t, "position_loss_weight", o.position_loss_weight, origin, "train");
    read_field(t, "acceleration_loss_weight", o.acceleration_loss_weight, origin, "train");
    read_field(t, "seed", o.seed, origin, "train");
    read_field(t, "precision", o.precision, origin, "train");
    read_field(t, "log_every", o.log_every, origin, "train");
    read_field(t, "checkpoint_every", o.checkpoint_every, origin, "train");
    read_field(t, "eval_stride", o.eval_stride, origin, "train");
  }
  c.arch.validate(origin);
  c.train.validate(origin);
  return c;
}

std::string builtin_vq_config_text(const std::string& name) { return kin::builtin_config_text("vq", name); }

VqConfig load_vq_config(const std::string& name_or_path, const std::string& character) {
  const kin::NamedConfigJson c = kin::read_named_config_json("vq", name_or_path, "paper, cpu or a .json path");
  return parse_vq_config(c.json, character, c.origin);
}

}  // namespace mf::vq
