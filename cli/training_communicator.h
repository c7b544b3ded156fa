// The communicator a training command (train-vq, train-flow) runs on: the MPI world when the
// program was built with MPI and started by mpirun, else this process alone. Under MPI without
// --threads, the machine's cores are split among the ranks on each node.
#pragma once
#include <algorithm>
#include <cstdint>
#include <cstdio>
#include <memory>
#include <string>

#include <CLI/CLI.hpp>

#include "core/parallel.h"
#include "nn/distributed.h"
#ifdef MF_HAVE_MPI
#include "dist/mpi_communicator.h"
#endif

namespace mf::cli {

struct TrainingCommunicator {
  std::unique_ptr<Communicator> world;  // null when single-process
  Communicator& get() { return world ? *world : local_communicator(); }
};

// `threads` is the command's --threads (<= 0: not given); `comm_timeout` its --comm-timeout.
inline TrainingCommunicator make_training_communicator(int threads, double comm_timeout) {
  TrainingCommunicator tc;
#ifdef MF_HAVE_MPI
  tc.world = dist::make_world_communicator(comm_timeout);
  if (tc.world && threads <= 0) {
    const int per_rank = std::max(1, num_threads() / static_cast<dist::MpiCommunicator&>(*tc.world).ranks_on_this_node());
    set_num_threads(per_rank);
  }
#else
  (void)threads;
  (void)comm_timeout;
#endif
  return tc;
}

// The data-parallel options train-vq and train-flow share.
struct DataParallelOptions {
  int64_t accumulate = 1;   // --accumulate: micro-batches per rank and step
  double comm_timeout = 120; // --comm-timeout: seconds a rank waits for another
  int64_t stop_after = -1;  // --stop-after: stop (checkpointed) after this many total steps
};

inline void add_data_parallel_options(CLI::App* cmd, DataParallelOptions& o) {
  cmd->add_option("--accumulate", o.accumulate,
                  "micro-batches per step (gradient accumulation; the batch must be a multiple of ranks x N)")
      ->default_val(1)
      ->check(CLI::PositiveNumber);
  cmd->add_option("--comm-timeout", o.comm_timeout, "under mpirun: seconds to wait for another rank before stopping")
      ->default_val(120)
      ->check(CLI::PositiveNumber);
  cmd->add_option("--stop-after", o.stop_after, "stop (checkpointed) after this many total steps, as if killed (tests)")
      ->default_val(-1);
}

// The run options train-vq and train-flow share: the first four declared in this order by
// add_training_run_options, --iterations by each command (where its help lists it), the
// data-parallel ones by add_data_parallel_options.
struct TrainingRunArgs {
  std::string config = "cpu";    // --config: a built-in name or a .json file
  std::string out;               // --out: the run directory
  bool resume = false;           // --resume
  int threads = 0;               // --threads (0: the default)
  int64_t iterations = 0;        // --iterations: overrides the config's (0: keep)
  std::string precision;         // --precision fp32|bf16: overrides train.precision ("": keep)
  DataParallelOptions parallel;  // --accumulate, --comm-timeout, --stop-after
};

inline void add_training_run_options(CLI::App* cmd, TrainingRunArgs& o, const std::string& config_help) {
  cmd->add_option("--config", o.config, config_help)->default_val("cpu");
  cmd->add_option("--out", o.out, "run directory (config.json, log.csv, checkpoints/)")->required();
  cmd->add_flag("--resume", o.resume, "continue from the run's latest checkpoint (bit-identical to an uninterrupted run)");
  cmd->add_option("--threads", o.threads, "OpenMP threads (0: the default)")->default_val(0);
  cmd->add_option("--precision", o.precision,
                  "GEMM precision of the layers: fp32 or bf16 (bf16 operands, fp32 accumulation; needs "
                  "AVX512_BF16, else fp32); overrides the config's train.precision")
      ->check(CLI::IsMember({"fp32", "bf16"}));
}

// --precision, when given: the config's train.precision, and the same field of the config document
// the run directory's config.json is written from.
template <class Config>
void apply_precision_override(Config& cfg, const TrainingRunArgs& run) {
  if (run.precision.empty()) return;
  cfg.train.precision = run.precision;
  if (cfg.document.is_object()) cfg.document["train"]["precision"] = run.precision;
}

// A training command's start: --threads applied when given, then the communicator it trains on.
inline TrainingCommunicator start_training(const TrainingRunArgs& run) {
  if (run.threads > 0) set_num_threads(run.threads);
  return make_training_communicator(run.threads, run.parallel.comm_timeout);
}

// The run options train-vq and train-flow fill alike (VqRunOptions, FlowRunOptions): the run
// directory --out, --resume, the ranks and the data-parallel options.
template <class RunOptions>
void set_training_run(RunOptions& o, const TrainingRunArgs& run, Communicator& comm) {
  o.run_dir = run.out;
  o.resume = run.resume;
  o.comm = &comm;
  o.accumulate = run.parallel.accumulate;
  o.stop_after = run.parallel.stop_after;
}

// On rank 0, when the step is split: "<command>: data parallel: <world>, A micro-batch(es) ...".
inline void report_data_parallel(const char* command, Communicator& comm, int64_t accumulate, int64_t batch) {
  if (!comm.is_root() || (comm.size() <= 1 && accumulate <= 1)) return;
  std::fprintf(stderr, "%s: data parallel: %s, %lld micro-batch(es) per rank of %lld rows each\n", command,
               comm.describe().c_str(), (long long)accumulate,
               (long long)(batch / std::max<int64_t>(1, comm.size() * accumulate)));
}

}  // namespace mf::cli
