// `moreflow-bench dist`: data-parallel scaling of both trainers on this machine (issue #10):
// a training step at the config's global batch on 1 rank of 1 thread, and on 2 MPI ranks of
// 1 thread each (each rank half the batch, gradients and quantizer rows gathered and summed in
// rank order), plus the bytes each rank contributes to the collectives per step (what a
// network would carry: with our gather-based reduction every rank receives (N - 1) times that).
//
//   moreflow-bench dist [--json] [--repeats N] [--vq-config cpu] [--flow-config cpu]
//
// Without a launcher it times 1 rank, then runs itself under `mpirun -np 2` (loopback; as
// root with --allow-run-as-root) with --worker and reports both. The VQ step is the trainer's
// own loop (train_vq, random windows of the human feature width); the flow step is
// FlowTrainer::step on random tokens and one 6-dim condition, WITHOUT the feature loss's
// frozen decoder (so its compute share is a lower bound). Rows "vq-half" / "flow-half": one
// rank at half the batch (what each of 2 ranks computes; the no-communication ideal). Each run is validated (finite loss)
// before its timings are reported.
#include <unistd.h>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <memory>
#include <string>
#include <vector>

#include "bench/suite_registry.h"
#include "bench/timing.h"
#include "core/parallel.h"
#include "flow/config.h"
#include "flow/trainer.h"
#include "kinematics/character/motion_features.h"
#include "kinematics/character/spec.h"
#include "nn/distributed.h"
#include "vq/config.h"
#include "vq/trainer.h"
#ifdef MF_HAVE_MPI
#include "dist/mpi_communicator.h"
#endif

namespace {

using namespace mf;

struct StepFigures {
  double median_ms = 0, min_ms = 0;
  double bytes_per_step = 0;  // this rank's contribution to the collectives
  bool valid = false;
};

double median(std::vector<double> v) {
  std::sort(v.begin(), v.end());
  return v.empty() ? 0 : (v.size() % 2 ? v[v.size() / 2] : 0.5 * (v[v.size() / 2 - 1] + v[v.size() / 2]));
}

StepFigures time_vq(const bench::Args& a, Communicator& comm, int64_t batch_divisor = 1) {
  vq::VqConfig cfg = vq::load_vq_config(a.get("--vq-config", "cpu"), "human");
  const kin::LoadedCharacter lc = kin::load_character_by_name("human");
  cfg.arch.input_dim = kin::make_feature_layout(*lc.character).dim;
  cfg.train.batch /= batch_divisor;
  const int warm = 2;
  cfg.train.iterations = warm + a.repeats + 1;
  cfg.train.checkpoint_every = 1 << 30;
  cfg.train.log_every = 1 << 30;
  vq::VqTrainData data;
  data.train = Tensor::empty({256, cfg.arch.input_dim, cfg.train.window});
  Rng r(1);
  for (int64_t i = 0; i < data.train.numel(); ++i) data.train.data()[i] = r.uniform(-1.0f, 1.0f);
  vq::VqRunOptions o;
  o.progress_out = nullptr;
  o.evaluate = false;
  o.comm = &comm;
  o.run_dir = (std::filesystem::temp_directory_path() / ("mf-bench-dist-vq-" + std::to_string(::getpid()))).string();
  std::vector<double> stamps;
  std::vector<int64_t> bytes;
  o.before_step = [&](int64_t, vq::VqVae&, Tensor&) {
    stamps.push_back(std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now().time_since_epoch()).count());
    bytes.push_back(comm.bytes_contributed);
  };
  const vq::VqTrainResult res = vq::train_vq(cfg, data, o);
  std::filesystem::remove_all(o.run_dir);
  StepFigures f;
  std::vector<double> ms;
  for (size_t i = warm + 1; i < stamps.size(); ++i) ms.push_back(stamps[i] - stamps[i - 1]);
  f.median_ms = median(ms);
  f.min_ms = ms.empty() ? 0 : *std::min_element(ms.begin(), ms.end());
  f.bytes_per_step = double(bytes.back() - bytes[warm]) / double(bytes.size() - 1 - warm);
  f.valid = std::isfinite(res.last_loss);
  return f;
}

StepFigures time_flow(const bench::Args& a, Communicator& comm, int64_t batch_divisor = 1) {
  flow::FlowConfig cfg = flow::load_flow_config(a.get("--flow-config", "cpu"));
  cfg.train.batch /= batch_divisor;  // coupling_k stays: every rank couples the whole k
  const int64_t V = 512, L = 8, N = 1024, dim = 6;
  flow::FlowTrainData d;
  d.condition_names = {"null", "bench"};
  d.condition_dims = {0, dim};
  Rng r(2);
  for (flow::FlowSide* side : {&d.source, &d.target}) {
    side->vocab = V;
    side->tokens = IndexTensor::empty({N, L});
    for (int64_t i = 0; i < side->tokens.numel(); ++i) side->tokens.data()[i] = static_cast<int32_t>(r.below(V));
    side->features.resize(2);
    side->features[1] = Tensor::empty({N, dim});
    for (int64_t i = 0; i < N * dim; ++i) side->features[1].data()[i] = r.uniform(-1.0f, 1.0f);
  }
  flow::FlowTrainer tr(cfg, d);
  tr.set_data_parallel(comm, 1);
  int64_t step = 0;
  double loss = 0;
  auto one = [&] { loss = tr.step(step++).loss; };
  one();
  one();
  const int64_t b0 = comm.bytes_contributed, s0 = step;
  const bench::Timing t = bench::time_repeats(a.repeats, one, 0);
  StepFigures f;
  f.median_ms = t.median_ms;
  f.min_ms = t.min_ms;
  f.bytes_per_step = double(comm.bytes_contributed - b0) / double(step - s0);
  f.valid = std::isfinite(loss);
  return f;
}

void print_row(const bench::Args& a, const std::string& trainer, int ranks, const StepFigures& f, double one_rank_ms) {
  if (a.json) {
    std::printf("{\"suite\": \"dist\", \"trainer\": \"%s\", \"ranks\": %d, \"threads_per_rank\": 1, \"step_ms\": %.2f, "
                "\"min_ms\": %.2f, \"speedup\": %.3f, \"bytes_per_step_per_rank\": %.0f, \"valid\": %s}\n",
                trainer.c_str(), ranks, f.median_ms, f.min_ms, one_rank_ms > 0 ? one_rank_ms / f.median_ms : 1.0,
                f.bytes_per_step, f.valid ? "true" : "false");
  } else {
    std::printf("%-10s %5d %12.2f %10.2f %8.3f %14.0f %s\n", trainer.c_str(), ranks, f.median_ms, f.min_ms,
                one_rank_ms > 0 ? one_rank_ms / f.median_ms : 1.0, f.bytes_per_step, f.valid ? "" : "INVALID");
  }
  std::fflush(stdout);
}

int run_dist(const bench::Args& a) {
  set_num_threads(1);
  const bool worker = std::find(a.rest.begin(), a.rest.end(), "--worker") != a.rest.end();
#ifdef MF_HAVE_MPI
  if (worker) {  // under mpirun: time both trainers on the world, rank 0 prints "vq ms bytes valid" lines
    auto world = dist::make_world_communicator(120.0);
    if (!world) {
      std::fprintf(stderr, "dist --worker: not launched by mpirun\n");
      return 2;
    }
    const StepFigures v = time_vq(a, *world), f = time_flow(a, *world);
    if (world->is_root()) {
      std::printf("WORKER vq %d %.4f %.4f %.0f %d\n", world->size(), v.median_ms, v.min_ms, v.bytes_per_step, v.valid);
      std::printf("WORKER flow %d %.4f %.4f %.0f %d\n", world->size(), f.median_ms, f.min_ms, f.bytes_per_step, f.valid);
    }
    return 0;
  }
#else
  if (worker) {
    std::fprintf(stderr, "dist --worker: built without MPI\n");
    return 2;
  }
#endif
  if (!a.json) std::printf("%-10s %5s %12s %10s %8s %14s\n", "step", "ranks", "median_ms", "min_ms", "speedup", "bytes/step/rank");
  const StepFigures v1 = time_vq(a, local_communicator());
  print_row(a, "vq", 1, v1, 0);
  const StepFigures f1 = time_flow(a, local_communicator());
  print_row(a, "flow", 1, f1, 0);
  // what each of 2 ranks computes: half the batch, no communication (the ideal 2-rank step)
  print_row(a, "vq-half", 1, time_vq(a, local_communicator(), 2), v1.median_ms);
  print_row(a, "flow-half", 1, time_flow(a, local_communicator(), 2), f1.median_ms);
#ifdef MF_HAVE_MPI
  std::string cmd = std::string(MF_MPIEXEC) + " -np 2" + (::geteuid() == 0 ? " --allow-run-as-root" : "") +
                    " --oversubscribe --mca btl self,tcp --mca btl_tcp_if_include lo --mca oob_tcp_if_include lo"
                    " -x OMP_WAIT_POLICY " + std::filesystem::read_symlink("/proc/self/exe").string() +
                    " dist --worker --repeats " + std::to_string(a.repeats) + " --vq-config " + a.get("--vq-config", "cpu") +
                    " --flow-config " + a.get("--flow-config", "cpu");
  FILE* p = ::popen(cmd.c_str(), "r");
  if (!p) {
    std::fprintf(stderr, "dist: cannot run %s\n", cmd.c_str());
    return 1;
  }
  char line[512];
  int rows = 0;
  while (std::fgets(line, sizeof line, p)) {
    char trainer[16];
    int ranks = 0, valid = 0;
    StepFigures f;
    if (std::sscanf(line, "WORKER %15s %d %lf %lf %lf %d", trainer, &ranks, &f.median_ms, &f.min_ms, &f.bytes_per_step,
                    &valid) == 6) {
      f.valid = valid != 0;
      print_row(a, trainer, ranks, f, std::string(trainer) == "vq" ? v1.median_ms : f1.median_ms);
      ++rows;
    }
  }
  const int rc = ::pclose(p);
  if (rc != 0 || rows != 2) {
    std::fprintf(stderr, "dist: the 2-rank run failed (exit %d, %d rows): %s\n", rc, rows, cmd.c_str());
    return 1;
  }
#else
  std::fprintf(stderr, "dist: built without MPI; only the 1-rank figures\n");
#endif
  return 0;
}

}  // namespace

MF_REGISTER_SUITE("dist", "data-parallel scaling of train-vq and train-flow steps: 1 vs 2 MPI ranks, bytes per step",
                  run_dist);
