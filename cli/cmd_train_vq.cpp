// `moreflow train-vq --dataset DATASET --config CONFIG --out RUN_DIR [--resume] [--threads N]`:
// trains one character's motion tokenizer (vq/trainer.h) on the dataset's training windows,
// printing the progress line and writing RUN_DIR/log.csv and checkpoints, then evaluates the
// held-out (eval split) windows: MPJPE in mm after de-normalisation and codebook usage.
// Data parallel (docs/distributed.md): `mpirun -np N moreflow train-vq ...` splits every batch
// over the ranks (when built with MPI); `--accumulate A` runs A micro-batches per rank and step;
// N ranks and 1 process with --accumulate N write bit-identical checkpoints. `--comm-timeout S`
// bounds how long a rank waits for another; `--stop-after K` stops (checkpointed) at step K.
#include <algorithm>
#include <cstdio>
#include <memory>
#include <sstream>
#include <string>

#include "cli/command_registry.h"
#include "core/parallel.h"
#include "cli/training_communicator.h"
#include "nn/distributed.h"
#include "kinematics/dataset/dataset.h"
#include "vq/config.h"
#include "vq/dataset_training.h"
#include "vq/trainer.h"

namespace {

using namespace mf;
using namespace mf::vq;

struct TrainVqArgs {
  std::string dataset_path;
  cli::TrainingRunArgs run;
  int window_stride = 4;
};

void run_train_vq(const TrainVqArgs& a) {
  // Under mpirun (and built with MPI): data parallel over the ranks; else this process alone.
  cli::TrainingCommunicator world = cli::start_training(a.run);
  Communicator& comm = world.get();
  const bool root = comm.is_root();
  const kin::Dataset ds = kin::Dataset::load(a.dataset_path);
  VqDatasetTraining t = vq_training_from_dataset(ds, a.dataset_path, a.run.config, a.run.iterations, a.window_stride);
  cli::apply_precision_override(t.cfg, a.run);
  const VqConfig& cfg = t.cfg;
  const VqTrainData& data = t.data;
  VqRunOptions o;
  cli::set_training_run(o, a.run, comm);
  cli::report_data_parallel("train-vq", comm, a.run.parallel.accumulate, cfg.train.batch);
  o.identity = t.identity;
  if (root) std::fprintf(stderr, "train-vq: %s, config %s (width %lld, codes %lld x %lld), %lld training windows, %lld held out, %d threads, %s\n",
               ds.character().c_str(), cfg.name.c_str(), (long long)cfg.arch.width, (long long)cfg.arch.nb_code,
               (long long)cfg.arch.code_dim, (long long)data.train.size(0),
               (long long)(data.eval.defined() ? data.eval.size(0) : 0), num_threads(), cfg.train.precision.c_str());
  VqTrainResult r = train_vq(cfg, data, o);
  if (!root) return;  // rank 0 reports
  std::printf("steps %lld in %.1f s\n", (long long)r.steps, r.seconds);
  std::printf("%s reconstruction: MPJPE %.2f mm over %lld windows, smooth-L1 %.5f\n",
              r.eval.held_out ? "held-out" : "training (no eval split)", r.eval.mpjpe_mm, (long long)r.eval.windows,
              r.eval.recon_loss);
  std::printf("codebook usage: %lld / %lld codes (%.1f %%), perplexity %.1f\n", (long long)r.eval.codes_used,
              (long long)cfg.arch.nb_code, 100.0 * r.eval.usage, r.eval.perplexity);
}

void add_train_vq(CLI::App& app) {
  auto [cmd, a] = mf::cli::add_command<TrainVqArgs>(
      app, "train-vq", "Train a character's VQ-VAE motion tokenizer", run_train_vq);
  cmd->add_option("--dataset", a->dataset_path, "dataset file (moreflow prepare / dataset build)")->required();
  cli::add_training_run_options(cmd, a->run, "tokenizer config: paper, cpu or a .json file");
  cmd->add_option("--window-stride", a->window_stride, "frames between training window starts")->default_val(4);
  cmd->add_option("--iterations", a->run.iterations, "override the config's iteration count (0: keep)")->default_val(0);
  cli::add_data_parallel_options(cmd, a->run.parallel);
}

}  // namespace

MF_REGISTER_COMMAND(add_train_vq);
