// `moreflow train-flow --source-tokenizer RUN --target-tokenizer RUN --source-data D
//  --target-data D --config CONFIG --out RUN [--resume] [--threads N]`: trains the codebook flow
// between two characters (flow/trainer.h) on unpaired windows of the two datasets, printing the
// progress line (L_FM, L_feat, coupling cost, it/s, ETA) and writing RUN/log.csv and atomic
// checkpoints; --resume continues bit-identically. Data parallel as train-vq (docs/distributed.md):
// `mpirun -np N`, `--accumulate A`, `--comm-timeout S`, `--stop-after K` (the discrete flow only:
// a config with train.latent "continuous", e.g. --config cpu-continuous, trains the
// continuous-latent variant, flow/continuous_trainer.h, which refuses data parallel options).
#include <algorithm>
#include <cstdio>
#include <memory>
#include <cstdlib>
#include <filesystem>
#include <sstream>
#include <string>

#include "cli/command_registry.h"
#include "core/parallel.h"
#include "cli/training_communicator.h"
#include "nn/distributed.h"
#include "flow/config.h"
#include "flow/continuous_trainer.h"
#include "flow/data.h"
#include "flow/train_flow.h"
#include "flow/trainer.h"
#include "kinematics/dataset/dataset.h"

namespace {

using namespace mf;
using namespace mf::flow;

std::vector<std::string> split_commas(const std::string& s) {
  std::vector<std::string> out;
  std::stringstream ss(s);
  std::string item;
  while (std::getline(ss, item, ','))
    if (!item.empty()) out.push_back(item);
  return out;
}

struct TrainFlowArgs {
  std::string src_tok;
  std::string tgt_tok;
  std::string src_data;
  std::string tgt_data;
  std::string config = "cpu";
  std::string out;
  std::string conditions;
  std::string condition_weights;
  bool resume = false;
  int threads = 0;
  int64_t iterations = 0;
  cli::DataParallelOptions parallel;
};

void run_train_flow(const TrainFlowArgs& a) {
  namespace fs = std::filesystem;
  if (a.threads > 0) set_num_threads(a.threads);
  // Under mpirun (and built with MPI): data parallel over the ranks; else this process alone.
  cli::TrainingCommunicator world = cli::make_training_communicator(a.threads, a.parallel.comm_timeout);
  Communicator& comm = world.get();
  const bool root = comm.is_root();
  FlowConfig cfg = load_flow_config(a.config);
  if (a.iterations > 0) {
    cfg.train.iterations = a.iterations;
    if (cfg.train.warmup >= a.iterations) cfg.train.warmup = a.iterations / 10;
  }
  if (!a.conditions.empty()) cfg.train.conditions = split_commas(a.conditions);
  if (!a.condition_weights.empty()) {
    cfg.train.condition_weights.clear();
    for (const std::string& item : split_commas(a.condition_weights)) {
      const size_t eq = item.find('=');
      char* end = nullptr;
      const double w = eq == std::string::npos ? 0.0 : std::strtod(item.c_str() + eq + 1, &end);
      if (eq == std::string::npos || eq == 0 || end == item.c_str() + eq + 1 || *end != '\0')
        throw std::invalid_argument("--condition-weights: '" + item + "' is not NAME=WEIGHT");
      cfg.train.condition_weights[item.substr(0, eq)] = w;
    }
    cfg.train.validate("--condition-weights");
  }
  check_continuous_single_process(cfg, comm.size(), a.parallel.accumulate);  // before the data is read
  const std::string src_abs = fs::absolute(a.src_tok).lexically_normal().string();
  const std::string tgt_abs = fs::absolute(a.tgt_tok).lexically_normal().string();
  FlowPair pair = load_flow_pair(src_abs, tgt_abs, cfg.train.conditions);
  pair.condition_segments = condition_segments_of(cfg.train);
  {
    std::vector<std::string> pair_conditions;
    for (const auto& c : pair.conditions) pair_conditions.push_back(c.name);
    for (const std::string& name : cfg.train.drop_missing_coupling_base(pair_conditions, cfg.name))
      if (root)
        std::fprintf(stderr, "train-flow: coupling_base '%s' is not a condition of this pair (%s), left out\n",
                     name.c_str(), pair.target_lc.character->name().c_str());
  }
  const kin::Dataset sds = kin::Dataset::load(a.src_data);
  const kin::Dataset tds = kin::Dataset::load(a.tgt_data);
  FlowTrainData data = build_flow_train_data(pair, sds, tds, cfg.train);  // latents too when train.latent is continuous
  std::vector<std::string> names;
  for (const auto& c : pair.conditions) names.push_back(c.name);
  FlowRunOptions o;
  cli::set_training_run(o, a.out, a.resume, comm, a.parallel);
  if (!cfg.train.continuous()) cli::report_data_parallel("train-flow", comm, a.parallel.accumulate, cfg.train.batch);
  o.identity = {{"source_tokenizer", src_abs}, {"target_tokenizer", tgt_abs},
                {"source_character", pair.source_lc.character->name()},
                {"target_character", pair.target_lc.character->name()}, {"conditions", names}};
  std::string list;
  for (const auto& n : names) list += (list.empty() ? "" : " ") + n;
  std::fprintf(stderr,
               "train-flow: %s -> %s, config %s (d_model %lld, %lld layers), %lld + %lld windows, coupling %s k=%lld, "
               "%d threads\n  conditions: %s\n",
               o.identity["source_character"].get<std::string>().c_str(),
               o.identity["target_character"].get<std::string>().c_str(), cfg.name.c_str(),
               (long long)cfg.arch.d_model, (long long)cfg.arch.layers, (long long)data.source.tokens.size(0),
               (long long)data.target.tokens.size(0), cfg.train.coupling.c_str(), (long long)cfg.train.coupling_k,
               num_threads(), list.c_str());
  FlowTrainResult r = train_flow(cfg, data, o);
  if (!root) return;  // rank 0 reports
  // r.last is the final step alone; a step that drew the null condition has no feature loss
  // and no coupling cost, so say which it was (log.csv has the running means).
  std::printf("steps %lld in %.1f s; last step: L_FM %.4f, L_feat %.4f, coupling cost %.4f%s\n", (long long)r.steps,
              r.seconds, r.last.fm, r.last.feat, r.last.coupling_cost,
              r.last.condition == 0 ? " (null condition)" : "");
}

void add_train_flow(CLI::App& app) {
  auto a = std::make_shared<TrainFlowArgs>();
  auto* cmd = app.add_subcommand("train-flow", "Train the codebook flow between two characters' tokenizers");
  cmd->add_option("--source-tokenizer", a->src_tok, "source character's train-vq run directory")->required();
  cmd->add_option("--target-tokenizer", a->tgt_tok, "target character's train-vq run directory")->required();
  cmd->add_option("--source-data", a->src_data, "source character's dataset file")->required();
  cmd->add_option("--target-data", a->tgt_data, "target character's dataset file")->required();
  cmd->add_option("--config", a->config, "flow config: paper, cpu, cpu-continuous or a .json file")->default_val("cpu");
  cmd->add_option("--out", a->out, "run directory (config.json, log.csv, checkpoints/)")->required();
  cmd->add_flag("--resume", a->resume, "continue from the run's latest checkpoint (bit-identical to an uninterrupted run)");
  cmd->add_option("--threads", a->threads, "OpenMP threads (0: the default)")->default_val(0);
  cmd->add_option("--iterations", a->iterations, "override the config's iteration count (0: keep)")->default_val(0);
  cli::add_data_parallel_options(cmd, a->parallel);
  cmd->add_option("--conditions", a->conditions, "comma-separated condition names (default: the config's, else the target spec's)");
  cmd->add_option("--condition-weights", a->condition_weights,
                  "relative draw frequency per condition, NAME=W,... (unnamed conditions 1; default: the config's, "
                  "else uniform)");
  cmd->callback([a] { run_train_flow(*a); });
}

}  // namespace

MF_REGISTER_COMMAND(add_train_flow);
