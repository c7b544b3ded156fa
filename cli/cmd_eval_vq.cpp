// `moreflow eval-vq --tokenizer RUN --dataset D.mfd [--part eval|train|target|source|all] [--stride N] [--json]
//  [--precision fp32|bf16]`:
// measures a trained tokenizer (its latest checkpoint) on a dataset's windows with
// vq::evaluate_vq: MPJPE in mm after de-normalisation, codes used, perplexity. The same
// measurement train-vq prints at its end, but on any part of any dataset of the character, so
// a tokenizer trained on a file without an eval part can be measured on held-out clips of
// another file built with the same split.
//
// The dataset must be the tokenizer's character (name and spec hash, hence the feature layout)
// and width. The windows are normalised with the TOKENIZER's statistics (the ones it was trained
// with): when the dataset's own statistics differ, its windows are re-normalised, and the
// command says so.
// Not here: training (train-vq), whole-clip reconstruction to files (reconstruct).
#include <algorithm>
#include <cmath>
#include <cstdio>
#include <memory>
#include <stdexcept>
#include <string>

#include "cli/command_registry.h"
#include "core/parallel.h"
#include "core/precision.h"
#include "kinematics/dataset/dataset.h"
#include "kinematics/dataset/splits.h"
#include "vq/motion_io.h"
#include "vq/trainer.h"

namespace {

using namespace mf;

std::string hex64(uint64_t v) {
  char buf[32];
  std::snprintf(buf, sizeof buf, "0x%016llx", static_cast<unsigned long long>(v));
  return buf;
}

// Largest |a - b| / std_b over the channels of two statistics of width D (0: identical).
double stats_difference(const kin::FeatureStats& a, const kin::FeatureStats& b) {
  double worst = 0;
  for (size_t c = 0; c < b.mean.size(); ++c) {
    worst = std::max(worst, std::fabs(a.mean[c] - b.mean[c]) / b.std[c]);
    worst = std::max(worst, std::fabs(a.std[c] - b.std[c]) / b.std[c]);
  }
  return worst;
}

// In place over x [N, D, W] normalised with `from`: x <- (x * std_from + mean_from - mean_to) / std_to,
// per channel d (the same features, normalised with `to`).
void renormalize_windows(Tensor& x, const kin::FeatureStats& from, const kin::FeatureStats& to) {
  const int64_t N = x.size(0), D = x.size(1), W = x.size(2);
  float* p = x.data();
  for (int64_t n = 0; n < N; ++n)
    for (int64_t d = 0; d < D; ++d) {
      const double scale = from.std[d] / to.std[d], shift = (from.mean[d] - to.mean[d]) / to.std[d];
      float* row = p + (n * D + d) * W;
      for (int64_t t = 0; t < W; ++t) row[t] = static_cast<float>(row[t] * scale + shift);
    }
}

struct EvalVqArgs {
  std::string run_dir;
  std::string dataset_path;
  std::string part_name = "eval";
  int stride = 0;
  int threads = 0;
  std::string precision = "fp32";  // --precision: the conv1d GEMMs' arithmetic (core/precision.h)
  bool json = false;
};

void run_eval_vq(const EvalVqArgs& a) {
  if (a.threads > 0) set_num_threads(a.threads);
  const vq::LoadedTokenizer tok = vq::load_tokenizer(a.run_dir);
  const nlohmann::json& id = tok.config.at("identity");
  const std::string tok_character = id.value("character", "");
  const kin::SplitPart part = kin::parse_split_part(a.part_name);
  const kin::Dataset ds = kin::Dataset::load(a.dataset_path);

  // The dataset must be the tokenizer's character, spec and width.
  if (ds.character() != tok_character)
    throw std::runtime_error(a.dataset_path + ": character '" + ds.character() + "', the tokenizer " + tok.path +
                             " was trained for '" + tok_character + "'");
  const std::string ds_hash = hex64(ds.spec_hash()), tok_hash = id.value("spec_hash", "");
  if (!tok_hash.empty() && ds_hash != tok_hash)
    throw std::runtime_error(a.dataset_path + ": spec hash " + ds_hash + ", the tokenizer " + tok.path + " has " +
                             tok_hash + " (identity.spec_hash): the character spec changed; rebuild one of them");
  const int64_t D = ds.layout().dim;
  if (D != tok.model->arch.input_dim)
    throw std::runtime_error(a.dataset_path + ": " + std::to_string(D) + " features per frame (layout.dim), the tokenizer " +
                             tok.path + " expects " + std::to_string(tok.model->arch.input_dim));
  const kin::FeatureStats tok_stats = vq::tokenizer_stats(tok);
  if (static_cast<int64_t>(tok_stats.mean.size()) != D || static_cast<int64_t>(tok_stats.std.size()) != D)
    throw std::runtime_error(tok.path + ": identity.stats has " + std::to_string(tok_stats.mean.size()) +
                             " channels, the dataset " + std::to_string(D));

  const nlohmann::json& train = tok.config.at("train");
  const int window = train.value("window", 32);
  const int window_stride = a.stride > 0 ? a.stride : train.value("eval_stride", 32);
  kin::DatasetWindows w = ds.windows(part, window, window_stride);
  if (w.data.size(0) == 0)
    throw std::runtime_error(a.dataset_path + ": no windows of " + std::to_string(window) + " frames in part '" +
                             a.part_name + "' (" + std::to_string(ds.clip_indices(part).size()) + " clips)");
  const double stats_diff = stats_difference(ds.stats(), tok_stats);
  if (stats_diff > 0) renormalize_windows(w.data, ds.stats(), tok_stats);

  const kin::FeatureLayout& layout = ds.layout();
  vq::VqTrainData measure;
  measure.position_offset = layout.position_offset;
  measure.position_count = 3 * (layout.num_bodies - 1);
  for (int64_t c = 0; c < measure.position_count; ++c)
    measure.position_std.push_back(tok_stats.std[measure.position_offset + c]);
  const Precision precision = effective_precision(parse_precision(a.precision.c_str()));
  if (precision_name(precision) != a.precision)
    std::fprintf(stderr, "eval-vq: --precision %s asked for, but this CPU or kernel set has no AVX512_BF16: running fp32\n",
                 a.precision.c_str());
  vq::VqEvalResult r;
  {
    const PrecisionScope precision_scope(precision);
    r = vq::evaluate_vq(*tok.model, w.data, measure);
  }
  const int64_t nb_code = tok.model->arch.nb_code;
  const size_t clips = ds.clip_indices(part).size();

  if (a.json) {
    nlohmann::json out = {{"tokenizer", tok.path},
                                {"step", tok.step},
                                {"dataset", a.dataset_path},
                                {"character", ds.character()},
                                {"part", a.part_name},
                                {"clips", clips},
                                {"window", window},
                                {"stride", window_stride},
                                {"windows", r.windows},
                                {"renormalised", stats_diff > 0},
                                {"stats_max_relative_difference", stats_diff},
                                {"mpjpe_mm", r.mpjpe_mm},
                                {"recon_smooth_l1", r.recon_loss},
                                {"codes_used", r.codes_used},
                                {"nb_code", nb_code},
                                {"usage", r.usage},
                                {"perplexity", r.perplexity}};
    if (precision != Precision::Fp32) out["precision"] = precision_name(precision);  // fp32 output as before
    std::printf("%s\n", out.dump(2).c_str());
    return;
  }
  std::printf("eval-vq: %s (step %lld) on %s, part '%s': %zu clips, %lld windows of %d frames, stride %d\n",
              tok.path.c_str(), (long long)tok.step, a.dataset_path.c_str(), a.part_name.c_str(), clips,
              (long long)r.windows, window, window_stride);
  if (stats_diff > 0)
    std::printf("normalisation: the dataset's statistics differ from the tokenizer's (largest |difference| / std %.3g): "
                "windows re-normalised with the tokenizer's\n", stats_diff);
  else
    std::printf("normalisation: the dataset's statistics are the tokenizer's\n");
  std::printf("reconstruction%s: MPJPE %.2f mm, smooth-L1 %.5f\n", precision == Precision::Bf16 ? " (bf16 GEMMs)" : "",
              r.mpjpe_mm, r.recon_loss);
  std::printf("codebook usage: %lld / %lld codes (%.1f %%), perplexity %.1f\n", (long long)r.codes_used,
              (long long)nb_code, 100.0 * r.usage, r.perplexity);
}

void add_eval_vq(CLI::App& app) {
  auto [cmd, a] = mf::cli::add_command<EvalVqArgs>(
      app, "eval-vq", "Measure a trained tokenizer on a dataset's windows (MPJPE, codebook usage)", run_eval_vq);
  cmd->add_option("--tokenizer", a->run_dir, "train-vq run directory or checkpoint file")->required();
  cmd->add_option("--dataset", a->dataset_path, "dataset file of the tokenizer's character (moreflow prepare)")->required();
  cmd->add_option("--part", a->part_name, "split part whose windows are measured: eval, train, target, source or all")
      ->default_val("eval");
  cmd->add_option("--stride", a->stride, "frames between window starts (0: the config's eval_stride, as train-vq)")
      ->default_val(0);
  cmd->add_option("--threads", a->threads, "OpenMP threads (0: the default)")->default_val(0);
  cmd->add_option("--precision", a->precision,
                  "conv1d GEMM precision of the measurement: fp32 or bf16 (bf16 operands, fp32 accumulation; "
                  "needs AVX512_BF16, else fp32)")
      ->default_val("fp32")
      ->check(CLI::IsMember({"fp32", "bf16"}));
  cmd->add_flag("--json", a->json, "print one JSON object instead of text");
}

}  // namespace

MF_REGISTER_COMMAND(add_eval_vq);
