// `moreflow eval --source-data HUMAN.mfd --target-data T.mfd [--target-data ...]
//  [--model [LABEL=]RUN]... [--baseline ik|nn]... [--condition root-vel] [--guidance 2 | --guidance 0,1,2,4]
//  [--out eval.json] [--models-root DIR]... [--max-clips N] [--seed S]`: the retargeting
// evaluation (eval/evaluate.h, docs/eval.md). The source dataset's eval part gives the held-out
// clips; each target dataset gives a target character and its nearest-neighbour pool. Prints
// a Markdown table shaped like the paper's Table 1 (rows = method x target; FID, DIV, ALI, NAT
// per category) and the jerk, speed, field-metric (eval/field_metrics.h) and per-feature tables
// on stdout, writes it as JSON to --out, and a progress line on stderr.
// Without --model and --baseline it runs both baselines.
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <memory>
#include <stdexcept>
#include <string>
#include <vector>

#include "cli/command_registry.h"
#include "cli/retarget_options.h"
#include "core/parallel.h"
#include "eval/evaluate.h"
#include "eval/table.h"
#include "flow/retarget.h"
#include "infer/fast_sampler.h"
#include "kinematics/dataset/dataset.h"
#include "kinematics/character/spec.h"

namespace {

using namespace mf;

struct EvalArgs {
  std::string source_data, out = "eval.json", condition = "root-vel";
  std::vector<std::string> target_data, models, baselines, roots;
  std::vector<double> guidance{2.0};
  std::vector<std::string> stitching{"tokens"};
  int steps = 16, max_clips = 0, threads = 0, window_stride = 8, nn_stride = 4, div_pairs = 300;
  uint64_t seed = 0;
  bool sample = false;
  bool graph_sampler = false;
  int candidates = 1;
  double joint_velocity_limit = 20.0;
};

// "label=RUN" -> (label, RUN); "RUN" -> (RUN's folder name, RUN).
std::pair<std::string, std::string> split_model(const std::string& s) {
  const size_t eq = s.find('=');
  if (eq != std::string::npos && eq > 0) return {s.substr(0, eq), s.substr(eq + 1)};
  std::filesystem::path p(s);
  std::string name = p.filename().string();
  if (name.empty()) name = p.parent_path().filename().string();
  return {name.empty() ? s : name, s};
}

eval::EvalTarget load_target(const std::string& path, const kin::SpecSearchPaths& search) {
  eval::EvalTarget t;
  t.dataset = kin::Dataset::load(path);
  t.character = kin::load_character_by_name(t.dataset.character(), search);
  if (kin::character_spec_hash(t.character.spec) != t.dataset.spec_hash())
    throw std::runtime_error(path + ": made for another spec of " + t.dataset.character() +
                             " (spec hash differs from the built-in/--models-root spec)");
  return t;
}

// `a` by value: empty --guidance / --stitch lists get their defaults below.
void run_eval(EvalArgs a) {
  if (a.threads > 0) set_num_threads(a.threads);
  if (!a.roots.empty()) {  // flow runs find their characters through $MOREFLOW_MODELS_ROOT
    std::string env;
    for (const auto& r : a.roots) env += (env.empty() ? "" : ":") + std::filesystem::absolute(r).string();
    if (const char* old = std::getenv("MOREFLOW_MODELS_ROOT"); old && *old) env += std::string(":") + old;
    setenv("MOREFLOW_MODELS_ROOT", env.c_str(), 1);
  }
  const kin::SpecSearchPaths search = kin::search_paths_with_env({});
  const kin::Dataset sds = kin::Dataset::load(a.source_data);
  const kin::LoadedCharacter source = kin::load_character_by_name(sds.character(), search);
  if (kin::character_spec_hash(source.spec) != sds.spec_hash())
    throw std::runtime_error(a.source_data + ": made for another spec of " + sds.character());
  std::vector<eval::EvalTarget> targets;
  for (const auto& p : a.target_data) targets.push_back(load_target(p, search));
  std::vector<eval::EvalMethod> methods;
  std::vector<std::string> baselines = a.baselines;
  if (baselines.empty() && a.models.empty()) baselines = {"ik", "nn"};
  bool tokenizer_rows = false;
  for (const auto& b : baselines) {
    eval::EvalMethod m;
    if (b == "ik") m.kind = eval::EvalMethod::Kind::Ik;
    else if (b == "nn") m.kind = eval::EvalMethod::Kind::Nn;
    else if (b == "still") m.kind = eval::EvalMethod::Kind::Still;
    else if (b == "tokenizer") { tokenizer_rows = true; continue; }
    else throw std::invalid_argument("--baseline: unknown baseline '" + b + "' (expected ik, nn, still or tokenizer)");
    m.label = b;
    methods.push_back(m);
  }
  if (tokenizer_rows && a.models.empty())
    throw std::invalid_argument("--baseline tokenizer: needs a --model (its target tokenizer is the one measured)");
  if (a.guidance.empty()) a.guidance = {2.0};
  if (a.stitching.empty()) a.stitching = {"tokens"};
  for (const auto& s : a.models) {
    const auto [label, run] = split_model(s);
    auto loaded = std::make_shared<flow::FlowRun>(flow::load_flow_run(run));
    if (!a.graph_sampler) infer::attach_fast_sampler(*loaded);  // flow/fast_sampler.h
    if (tokenizer_rows) {
      eval::EvalMethod t;
      t.kind = eval::EvalMethod::Kind::Tokenizer;
      t.label = a.models.size() > 1 ? "tokenizer (" + label + ")" : "tokenizer";
      t.run = loaded;
      methods.push_back(t);
    }
    for (const std::string& st : a.stitching)
      for (double g : a.guidance) {
        eval::EvalMethod m;
        m.kind = eval::EvalMethod::Kind::Flow;
        char suffix[32];
        std::snprintf(suffix, sizeof suffix, " g=%g", g);
        m.label = label + (a.guidance.size() > 1 ? suffix : "") + (a.stitching.size() > 1 ? " stitch=" + st : "");
        m.guidance = g;
        m.stitching = st;
        m.run = loaded;
        methods.push_back(std::move(m));
      }
  }
  eval::EvalOptions o;
  o.condition = a.condition;
  o.guidance = a.guidance.front();
  o.steps = a.steps;
  o.sample = a.sample;
  o.candidates = a.candidates;
  o.stitching = a.stitching.front();
  o.seed = a.seed;
  o.max_clips = a.max_clips;
  o.window_stride = a.window_stride;
  o.nn_pool_stride = a.nn_stride;
  o.div_pairs = a.div_pairs;
  o.field.joint_velocity_limit = a.joint_velocity_limit;
  o.progress = [](const std::string& line) {
    std::fprintf(stderr, "\reval: %-78.78s", line.c_str());
    std::fflush(stderr);
  };
  eval::EvalTable table = eval::evaluate(sds, source, targets, methods, o);
  std::fprintf(stderr, "\n");
  table.meta["source_dataset"] = a.source_data;
  std::string gammas;
  for (double g : a.guidance) {
    char buf[32];
    std::snprintf(buf, sizeof buf, "%s%g", gammas.empty() ? "" : ",", g);
    gammas += buf;
  }
  std::printf("condition %s, guidance %s, %d held-out clips of %s\n\n%s", a.condition.c_str(), gammas.c_str(),
              table.meta.value("source_clips", 0), a.source_data.c_str(), eval::table_markdown(table).c_str());
  std::printf("\nlargest body jerk per frame (m/s^3; distal = end effectors and feet), NAT jerk threshold %g\n\n%s",
              o.nat.jerk, eval::jerk_markdown(table).c_str());
  std::printf("\nforward speed per window (root-vel vx, heading frame): mean output, output / source, "
              "correlation with the source over windows\n\n%s",
              eval::speed_markdown(table).c_str());
  std::printf("\nfield metrics (eval/field_metrics.h): frames with a foot > %g cm below the ground and the deepest; "
              "frames with a contact foot moving > %g cm since the last frame and the largest move; source contact "
              "frames whose target foot is within %g cm of the ground; frames outside a joint range, over %g rad/s "
              "(one limit for every joint: --joint-velocity-limit), with a self-collision\n\n%s",
              100 * o.field.penetration, 100 * o.field.slide, 100 * o.field.contact_kept, o.field.joint_velocity_limit,
              eval::field_markdown(table).c_str());
  const std::string coverage = eval::coverage_text(table);
  if (!coverage.empty())
    std::printf("\ncoverage: held-out source windows with a target-data window within %g sigma (RMS over the "
                "features of %s; eval/coverage.h)\n\n%s",
                o.coverage_radius, a.condition.c_str(), coverage.c_str());
  const auto& tj = table.meta.at("targets");
  if (!tj.empty() && tj[0].contains("condition_columns") && !tj[0]["condition_columns"].empty())
    std::printf("\nALI error per feature of %s (E_j = mean squared error / source variance; 1 = predicting the "
                "source's mean)\n\n%s",
                a.condition.c_str(),
                eval::feature_error_markdown(table, tj[0]["condition_columns"].get<std::vector<std::string>>()).c_str());
  eval::write_table_json(table, a.out);
  std::fprintf(stderr, "eval: wrote %s\n", a.out.c_str());
}

void add_eval(CLI::App& app) {
  auto [cmd, a] = mf::cli::add_command<EvalArgs>(
      app, "eval", "Evaluate retargeting (FID, DIV, ALI, NAT) of flow models and baselines", run_eval);
  cmd->add_option("--source-data", a->source_data, "source dataset with an eval part (prepare --keep source,eval)")->required();
  cmd->add_option("--target-data", a->target_data, "target character's dataset (repeatable: one per target)")->required();
  cmd->add_option("--model", a->models, "train-flow run, optionally LABEL=RUN (repeatable)");
  cmd->add_option("--baseline", a->baselines,
                  "ik, nn, still (the target standing) or tokenizer (the IK result through each --model's target "
                  "tokenizer) (repeatable; default ik and nn when no --model)");
  cmd->add_option("--condition", a->condition, "condition the methods keep and ALI measures")->default_val("root-vel");
  cmd->add_option("--guidance", a->guidance,
                  "guidance scale gamma for flow rows (Eq. 10); a list (0,1,2,4) gives each model a row per gamma, "
                  "labelled LABEL g=GAMMA")
      ->delimiter(',')
      ->default_str("2");
  cmd->add_option("--steps", a->steps, "Euler steps for flow rows")->default_val(16);
  cmd->add_flag("--sample", a->sample,
                "flow rows: sample jumps and tokens from the posterior (seeded by --seed) instead of the most likely");
  cli::add_candidates_option(cmd, a->candidates,
                             "flow rows: decode K token proposals per window and keep the one closest to the condition "
                             "(1: the sampler's tokens alone)");
  cli::add_stitch_option(cmd, a->stitching,
                         "flow rows: how windows join, tokens, tokens-one-pass or crossfade (flow/retarget.h); a list "
                         "gives each model a row per choice, labelled LABEL stitch=NAME")
      ->delimiter(',')
      ->default_str("tokens");
  cmd->add_option("--out", a->out, "JSON table")->default_val("eval.json");
  cmd->add_option("--models-root", a->roots, "folder to resolve specs' relative model paths against (repeatable)");
  cmd->add_option("--max-clips", a->max_clips, "at most N eval clips per category (0: all)")->default_val(0);
  cmd->add_option("--seed", a->seed, "seed of DIV's pairs and of flow sampling")->default_val(0);
  cmd->add_option("--window-stride", a->window_stride, "frames between metric windows")->default_val(8);
  cmd->add_option("--nn-stride", a->nn_stride, "frames between nearest-neighbour pool windows")->default_val(4);
  cmd->add_option("--div-pairs", a->div_pairs, "random pairs for DIV")->default_val(300);
  cmd->add_option("--joint-velocity-limit", a->joint_velocity_limit,
                  "field metrics: joint speed counted as a violation, rad/s (m/s for slide joints), one for every joint "
                  "(MJCF has no velocity-limit field; 20 = the IK baseline's velocity box)")
      ->default_val(20.0);
  cmd->add_option("--threads", a->threads, "OpenMP threads (0: the default)")->default_val(0);
  cmd->add_flag("--graph-sampler", a->graph_sampler,
                "flow rows: sample tokens on the autograd graph path instead of the graph-free engine (for comparison)");
}

}  // namespace

MF_REGISTER_COMMAND(add_eval);
