// `moreflow export-model RUN --out model.mfm [--forward-only] [--verify N] [--write-window FILE]`:
// writes a train-flow run as one self-contained model file for the C inference library
// (infer/moreflow.h): the source encoder + codebook, the target decoder + codebook (and the
// reverse halves unless --forward-only or the run was trained without reverse), the flow model,
// normalisation stats, layouts, characters and conditions (infer/model_file.h: versioned,
// xxHash64-checksummed, written atomically).
// `--random tiny|cpu|paper --source A --target B` exports randomly initialised tokenizers and
// flow of that config's shapes instead of a run (benchmarks, tests: no training needed).
// --verify N loads the written file through the C API and retargets N random windows per
// condition (guidance 1 and 2, both directions when present), comparing with the C++ path
// (flow::retarget_windows, most-likely sampling) on the same normalised input and condition
// features: the codes must be equal and the de-normalised features within 1e-4 + 1e-4 |x|; and
// with the first half of the positions held at random tokens (mf_retarget_window_held against
// flow::retarget_tokens, token stitching): the codes must be equal.
// --write-window FILE writes the first verification window (de-normalised features, CSV) for
// `moreflow infer` / examples/embed.c.
#include <algorithm>
#include <cmath>
#include <cstdio>
#include <memory>
#include <string>
#include <vector>

#include "cli/command_registry.h"
#include "core/autograd.h"
#include "flow/config.h"
#include "flow/retarget.h"
#include "infer/export_flow.h"
#include "infer/feature_csv.h"
#include "infer/moreflow.h"
#include "kinematics/character/conditions.h"
#include "vq/config.h"

namespace {

using namespace mf;

struct ExportModelArgs {
  std::string run, out, random, source = "human", target = "small-humanoid", write_window;
  std::vector<std::string> conditions;
  bool forward_only = false;
  int verify = 0;
  uint64_t seed = 7;
};

flow::FlowRun make_random_run(const ExportModelArgs& a) {
  vq::VqArch vs, vt;
  flow::FlowArch fa;
  if (a.random == "tiny") {
    vs.nb_code = 64, vs.code_dim = 16, vs.width = 32, vs.depth = 2;
    vt = vs;
    fa.d_model = 32, fa.layers = 2, fa.heads = 4, fa.d_ff = 64;
  } else {
    vs = vq::load_vq_config(a.random, a.source).arch;
    vt = vq::load_vq_config(a.random, a.target).arch;
    fa = flow::load_flow_config(a.random).arch;
  }
  return infer::random_flow_run(a.source, a.target, vs, vt, fa, a.conditions, a.seed);
}

void check(mf_status st, const char* what) {
  if (st != MF_OK) throw std::runtime_error(std::string(what) + ": " + mf_last_error());
}

// Retargets `n` random windows per condition / guidance / direction through the file and the
// C++ path; prints one summary line; throws on a code mismatch or a feature outside tolerance.
void verify(flow::FlowRun& run, const std::string& path, int n, uint64_t seed, const std::string& window_csv) {
  mf_retargeter* r = nullptr;
  check(mf_retargeter_open(path.c_str(), 1, MF_OPEN_MMAP, &r), "verify");
  int32_t has_rev = 0;
  mf_retargeter_has_reverse(r, &has_rev);
  const int64_t W = run.pair.window;
  Rng rng(seed, 3);
  int64_t windows = 0, codes_equal = 0;
  double max_abs = 0, max_rel_excess = 0;
  bool wrote = window_csv.empty();
  for (int rev = 0; rev <= has_rev; ++rev) {
    const kin::LoadedCharacter& in_lc = flow::input_character(run, rev);
    const kin::FeatureStats& in_stats = rev ? run.pair.target_stats : run.pair.source_stats;
    const kin::FeatureStats& out_stats = rev ? run.pair.source_stats : run.pair.target_stats;
    const int64_t D = int64_t(in_stats.mean.size()), Do = int64_t(out_stats.mean.size());
    for (size_t c = 0; c < run.pair.conditions.size(); ++c)
      for (double g : {1.0, 2.0}) {
        if (c == 0 && g != 1.0) continue;
        for (int i = 0; i < n; ++i) {
          // de-normalised frames [W, D] and their normalised windows [1, D, W], as the engine forms them
          Tensor frames = Tensor::empty({W, D});
          for (int64_t t = 0; t < W; ++t)
            for (int64_t d = 0; d < D; ++d)
              frames.data()[t * D + d] = static_cast<float>(in_stats.mean[d] + in_stats.std[d] * 0.5 * rng.uniform(-1, 1));
          const Tensor norm = kin::normalize_features(frames, in_stats);  // [W, D]
          Tensor win = norm.transpose_last2().contiguous().reshape({1, D, W});
          flow::RetargetOptions o;
          o.condition = run.pair.conditions[c].name;
          o.guidance = g;
          o.reverse = rev;
          const flow::WindowResult ref = flow::retarget_windows(run, win, o);
          Tensor phi;
          if (c != 0) {
            const kin::ConditionTerm& term = rev ? run.pair.conditions[c].target : run.pair.conditions[c].source;
            NoGradGuard ng;
            phi = kin::condition_features(win.transpose_last2().contiguous(), in_stats, *in_lc.character, term, run.pair.fps);
          }
          mf_retarget_options ro = mf_retarget_options_default();
          ro.condition = o.condition.c_str();
          ro.phi = phi.defined() ? phi.data() : nullptr;
          ro.phi_dim = phi.defined() ? static_cast<int32_t>(phi.size(1)) : 0;
          ro.guidance = static_cast<float>(g);
          ro.reverse = rev;
          std::vector<float> out(static_cast<size_t>(W * Do));
          std::vector<int32_t> ci(static_cast<size_t>(ref.input_codes.numel())), co(ci.size());
          check(mf_retarget_window(r, &ro, frames.data(), int32_t(W), int32_t(D), out.data(), int64_t(out.size()), ci.data(),
                                   co.data()),
                "verify");
          if (!wrote && rev == 0 && c == 0) {
            infer::write_feature_csv(window_csv, kin::make_feature_layout(*in_lc.character).names, frames.data(), W);
            wrote = true;
          }
          bool same = true;
          for (size_t l = 0; l < ci.size(); ++l)
            same &= ci[l] == ref.input_codes.data()[l] && co[l] == ref.output_codes.data()[l];
          codes_equal += same;
          ++windows;
          if (!same) {
            std::fprintf(stderr, "export-model --verify: window %d, condition %s, guidance %g, %s: codes differ\n", i,
                         o.condition.c_str(), g, rev ? "reverse" : "forward");
            continue;
          }
          // token stitching: the first half of the positions held at random output tokens
          {
            const int64_t L = ref.input_codes.numel(), V = rev ? run.model->arch.source_vocab : run.model->arch.target_vocab;
            IndexTensor held = IndexTensor::full({1, L}, -1);
            for (int64_t l = 0; l < L / 2; ++l) held.data()[l] = static_cast<int32_t>(rng.below(static_cast<uint64_t>(V)));
            const IndexTensor want = flow::retarget_tokens(run, ref.input_codes, phi, o, &held,
                                                           flow::first_step_for_held(double(L / 2) / double(L), run.kappa, o.steps));
            std::vector<int32_t> hc(held.data(), held.data() + L), got(static_cast<size_t>(L));
            check(mf_retarget_window_held(r, &ro, frames.data(), int32_t(W), int32_t(D), out.data(), int64_t(out.size()),
                                          hc.data(), nullptr, got.data()),
                  "verify");
            for (int64_t l = 0; l < L; ++l) same &= got[l] == want.data()[l];
            if (!same) {
              std::fprintf(stderr, "export-model --verify: window %d, condition %s, guidance %g, %s: held-token codes differ\n",
                           i, o.condition.c_str(), g, rev ? "reverse" : "forward");
              --codes_equal;
              continue;
            }
            // the plain window's output again (out was overwritten)
            check(mf_retarget_window(r, &ro, frames.data(), int32_t(W), int32_t(D), out.data(), int64_t(out.size()), nullptr,
                                     nullptr),
                  "verify");
          }
          const Tensor ref_frames = kin::denormalize_features(ref.output.reshape({Do, W}).transpose_last2().contiguous(), out_stats);
          for (int64_t k = 0; k < W * Do; ++k) {
            const double a = out[k], b = ref_frames.data()[k], e = std::fabs(a - b);
            max_abs = std::max(max_abs, e);
            max_rel_excess = std::max(max_rel_excess, e - (1e-4 + 1e-4 * std::fabs(b)));
          }
        }
      }
  }
  mf_retargeter_close(r);
  std::printf("{\"verify\": \"%s\", \"windows\": %lld, \"codes_equal\": %lld, \"max_abs_diff\": %.3g, \"tolerance\": "
              "\"1e-4 + 1e-4 |x|\", \"reverse\": %s}\n",
              path.c_str(), static_cast<long long>(windows), static_cast<long long>(codes_equal), max_abs,
              has_rev ? "true" : "false");
  if (codes_equal != windows) throw std::runtime_error("verify: " + std::to_string(windows - codes_equal) + " of " +
                                                       std::to_string(windows) + " windows gave other codes than the C++ path");
  if (max_rel_excess > 0) throw std::runtime_error("verify: decoded features differ beyond the tolerance (max abs diff " +
                                                   std::to_string(max_abs) + ")");
}

void run_export_model(const ExportModelArgs& a) {
  if (a.run.empty() == a.random.empty()) throw std::invalid_argument("give either RUN or --random CONFIG");
  flow::FlowRun run = a.random.empty() ? flow::load_flow_run(a.run) : make_random_run(a);
  const bool reverse = !a.forward_only && (a.random.empty() ? run.config.at("train").value("reverse", true) : true);
  nlohmann::json origin = {{"run", a.random.empty() ? run.path : "random:" + a.random},
                           {"source_tokenizer", run.pair.source_tok.path}, {"target_tokenizer", run.pair.target_tok.path}};
  infer::export_flow_run(run, a.out, reverse, origin);
  mf_retargeter* r = nullptr;
  check(mf_retargeter_open(a.out.c_str(), 1, MF_OPEN_MMAP, &r), "export-model");
  int64_t wb = 0, ab = 0, fb = 0;
  mf_retargeter_memory(r, &wb, &ab, &fb);
  mf_retargeter_close(r);
  std::printf("{\"model\": \"%s\", \"bytes\": %lld, \"arena_bytes\": %lld, \"source\": \"%s\", \"target\": \"%s\", "
              "\"conditions\": %zu, \"reverse\": %s}\n",
              a.out.c_str(), static_cast<long long>(fb), static_cast<long long>(ab),
              run.pair.source_lc.character->name().c_str(), run.pair.target_lc.character->name().c_str(),
              run.pair.conditions.size(), reverse ? "true" : "false");
  if (a.verify > 0 || !a.write_window.empty()) verify(run, a.out, std::max(1, a.verify), a.seed, a.write_window);
}

void add_export_model(CLI::App& app) {
  auto [cmd, a] = mf::cli::add_command<ExportModelArgs>(
      app, "export-model",
      "Write a flow run as one model file for the C inference library (moreflow.h)", run_export_model);
  cmd->add_option("RUN", a->run, "train-flow run directory or checkpoint");
  cmd->add_option("--out", a->out, "model file to write (.mfm, atomically)")->required();
  cmd->add_flag("--forward-only", a->forward_only, "only the source -> target halves (smaller file)");
  cmd->add_option("--random", a->random, "no run: random weights of config tiny, cpu or paper");
  cmd->add_option("--source", a->source, "--random: source character")->capture_default_str();
  cmd->add_option("--target", a->target, "--random: target character")->capture_default_str();
  cmd->add_option("--conditions", a->conditions, "--random: condition names (default: the target spec's)")->delimiter(',');
  cmd->add_option("--seed", a->seed, "--random: weight seed; --verify: window seed")->capture_default_str();
  cmd->add_option("--verify", a->verify, "check N random windows per condition against the C++ retarget path")->default_val(0);
  cmd->add_option("--write-window", a->write_window, "write the first verification window as a feature CSV");
}

}  // namespace

MF_REGISTER_COMMAND(add_export_model);
