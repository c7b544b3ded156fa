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
#include <map>
#include <memory>
#include <string>

#include "cli/command_registry.h"
#include "core/parallel.h"
#include "cli/training_communicator.h"
#include "nn/distributed.h"
#include "flow/config.h"
#include "flow/continuous_trainer.h"
#include "flow/data.h"
#include "flow/dataset_training.h"
#include "flow/train_flow.h"
#include "flow/trainer.h"

namespace {

using namespace mf;
using namespace mf::flow;

struct TrainFlowArgs {
  std::string src_tok;
  std::string tgt_tok;
  std::string src_data;
  std::string tgt_data;
  cli::TrainingRunArgs run;
  std::string conditions;
  std::string condition_weights;
};

void run_train_flow(const TrainFlowArgs& a) {
  // Under mpirun (and built with MPI): data parallel over the ranks; else this process alone.
  cli::TrainingCommunicator world = cli::start_training(a.run);
  Communicator& comm = world.get();
  const bool root = comm.is_root();
  const std::map<std::string, double> weights = parse_condition_weights(a.condition_weights);
  FlowConfig cfg = flow_training_config(a.run.config, a.run.iterations, split_condition_list(a.conditions),
                                        a.condition_weights.empty() ? nullptr : &weights);
  cli::apply_precision_override(cfg, a.run);
  check_continuous_single_process(cfg, comm.size(), a.run.parallel.accumulate);  // before the data is read
  const FlowDatasetTraining t = flow_training_from_datasets(cfg, a.src_tok, a.tgt_tok, a.src_data, a.tgt_data);
  const FlowTrainData& data = t.data;
  if (root)
    for (const std::string& name : t.dropped_coupling_base)
      std::fprintf(stderr, "train-flow: coupling_base '%s' is not a condition of this pair (%s), left out\n", name.c_str(),
                   t.pair->target_lc.character->name().c_str());
  FlowRunOptions o;
  cli::set_training_run(o, a.run, comm);
  if (!cfg.train.continuous()) cli::report_data_parallel("train-flow", comm, a.run.parallel.accumulate, cfg.train.batch);
  o.identity = t.identity;
  const std::vector<std::string> names = t.identity.at("conditions");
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
  auto [cmd, a] = mf::cli::add_command<TrainFlowArgs>(
      app, "train-flow", "Train the codebook flow between two characters' tokenizers", run_train_flow);
  cmd->add_option("--source-tokenizer", a->src_tok, "source character's train-vq run directory")->required();
  cmd->add_option("--target-tokenizer", a->tgt_tok, "target character's train-vq run directory")->required();
  cmd->add_option("--source-data", a->src_data, "source character's dataset file")->required();
  cmd->add_option("--target-data", a->tgt_data, "target character's dataset file")->required();
  cli::add_training_run_options(cmd, a->run, "flow config: paper, cpu, cpu-continuous or a .json file");
  cmd->add_option("--iterations", a->run.iterations, "override the config's iteration count (0: keep)")->default_val(0);
  cli::add_data_parallel_options(cmd, a->run.parallel);
  cmd->add_option("--conditions", a->conditions, "comma-separated condition names (default: the config's, else the target spec's)");
  cmd->add_option("--condition-weights", a->condition_weights,
                  "relative draw frequency per condition, NAME=W,... (unnamed conditions 1; default: the config's, "
                  "else uniform)");
}

}  // namespace

MF_REGISTER_COMMAND(add_train_flow);
