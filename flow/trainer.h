// The codebook-flow trainer (MoReFlow §3.3, Algorithm 1). Each step:
//   1. draws a condition c from the set (null included) and k = coupling_k source and k target
//      windows independently (their tokens and condition features are precomputed);
//   2. couples them on the normalised features of c: nn (argmin) or ot (exact assignment),
//      coupling/couple.h; c = null couples at random (the independent coupling);
//   3. takes the first `batch` pairs (x0 = source tokens, x1 = coupled target tokens), draws
//      q ~ U[0, 1) per pair and x_q from the mixture path (flow/path.h), drops the condition to
//      null with probability p_mask (classifier-free guidance), and builds the reverse rows the
//      same way with the roles swapped (x0 = target, x1 = source) when `reverse` is on;
//   4. L_FM = CE(logits_target, x1) + CE(logits_source, x0) (mean over positions each);
//      L_feat (Eq. 12) = mean over rows whose condition was not dropped of
//      |(Phi(x_in, c) - Phi(D(softmax(logits) E), c)) / std_c|^2 / dim_c, D the frozen decoder
//      of the output character and E its codebook; both directions. L = L_FM + alpha L_feat.
//   5. AdamW with the cosine schedule (1k warm-up in the paper config), gradient clipping.
// Determinism: every draw comes from the random stream "data" (saved in checkpoints) in a fixed
// order; dropout masks from the model's streams; ops are bit-identical for any thread count.
// So a run stopped at step k and resumed ends bit-identical to an uninterrupted run.
//
// Data parallel (nn/distributed.h, docs/distributed.md): with R ranks and A micro-batches per
// rank (set_data_parallel), steps 1-2 run identically on every rank (each holds the whole data
// set and the same "data" stream, so the coupling is computed once per rank on the whole source
// and target batch, with no gather), step 3 draws every pair's random numbers in the order
// above, then the B pairs are cut into S = R * A shards of B / S pairs (forward and reverse rows
// of the same pairs); shard s runs on rank s / A as its micro-batch s % A, with the dropout
// streams at a fixed offset per shard (ShardRngStreams). A shard's L_FM is its own mean; its
// L_feat is divided by the GLOBAL kept-row count / S, so the mean over shards is the global
// L_feat. The gradient is (g_0 + ... + g_{S-1}) / S in shard order (GradientAccumulator):
// R ranks and one process with --accumulate R give bit-identical checkpoints; S = 1 is the
// plain step, unchanged. Only rank 0 writes config.json, log.csv, checkpoints and progress.
// The pieces the continuous-latent trainer (flow/continuous_trainer.h) shares with this one are
// declared below the class: the draw-and-couple of steps 1-2 (FlowPairDraw), the feature loss of
// a latent, the optimizer set-up and the run-directory loop (run_flow_loop).
// Not here: the data types (flow/train_data.h) and reading datasets and tokenizers (flow/data.h
// builds FlowTrainData); train_flow, the dispatch on train.latent (flow/train_flow.h).
#pragma once
#include <cmath>
#include <cstdint>
#include <cstdio>
#include <functional>
#include <memory>
#include <string>
#include <vector>

#include <nlohmann/json.hpp>

#include "core/tensor.h"
#include "coupling/couple.h"
#include "flow/config.h"
#include "flow/model.h"
#include "flow/path.h"
#include "flow/train_data.h"
#include "flow/train_rows.h"
#include "nn/distributed.h"
#include "nn/optim.h"
#include "nn/schedule.h"
#include "nn/training_utils.h"

namespace mf::flow {

struct FlowStepStats {
  double loss = 0, fm = 0, feat = 0, coupling_cost = 0, grad_norm = 0, lr = 0;
  int64_t condition = 0;
  // Pair quality on forward speed (conditions whose first column is vx: root-vel,
  // root-vel-planar; NaN otherwise): over the batch's coupled pairs, the mean source and target
  // vx (m/s, heading frame) and their Pearson correlation. The coupling alone decides these:
  // what the flow is taught to map a source speed to.
  double pair_vx_source = NAN, pair_vx_target = NAN, pair_vx_corr = NAN;
};

// The training state: model, optimizer, schedule and the data stream; step() runs one update.
class ContinuousFlowModel;

// Steps 1-2 of both flow trainers (the draw order is the contract resume and the trainers'
// equivalence rest on): c = below(C) from the stream (with train.condition_weights: the first c
// whose cumulative weight share exceeds one uniform draw); k source rows, then k target rows, each
// below(N_side); for c != null, the coupling pi of the normalised features of c (model's
// condition statistics), coupling_cost = mean over the first `batch` pairs of |f_s - f_t(pi)|^2;
// for c = null, pi = identity (the independent coupling). With train.coupling_base every
// coupling (c = null too) also compares those conditions' normalised Phi, times
// sqrt(coupling_base_weight), and coupling_cost includes them. Also the pair_vx_* statistics.
// Coupling "paired" (the oracle): no target draw, rows_t = rows_s and pi = identity for every c
// (the two sides must have the same window count: checked by FlowTrainer).
class FlowPairDraw {
 public:
  // Throws std::invalid_argument when coupling is "paired" and the sides' window counts differ,
  // coupling_segments > 1 and the sides lack segment_features of that width, or
  // condition_weights names a condition outside the data's set or weighs every one 0.
  FlowPairDraw(const FlowTrainOptions& o, const FlowTrainData& data);
  // The per-step draw probability of each condition (uniform without condition_weights).
  std::vector<double> condition_probabilities() const;
  // Returns c; writes st.condition and st.coupling_cost.
  int64_t draw(Rng& rng, const FlowTrainData& data, const FlowBackbone& model, FlowStepStats& st);
  std::vector<int32_t> rows_s, rows_t, pi;  // [k] source rows, target rows, pair i <-> target rows_t[pi[i]]

 private:
  int64_t k_, batch_;
  int64_t segments_;  // coupling_segments
  std::vector<std::vector<float>> seg_mean_, seg_std_;  // S > 1: per condition, per column of segment_features
  bool paired_;  // coupling "paired": rows_t = rows_s (no target draw), pi = identity
  CouplingMethod coupling_;
  CostMetric metric_;
  std::vector<int64_t> base_;   // coupling_base: condition indices whose Phi every coupling adds
  int64_t base_width_ = 0;      // their columns (sum of dim_b)
  float base_scale_ = 1.0f;     // sqrt(coupling_base_weight): the base columns' factor
  std::vector<float> fs_, ft_;  // [k, columns] normalised coupling features (scratch, sized once)
  // Writes the base conditions' normalised, scaled Phi of the k rows rows_s / rows_t into
  // columns [first, first + base_width_) of fs_ / ft_ (rows of `stride` values).
  void add_base_columns(const FlowTrainData& data, const FlowBackbone& model, int64_t k, int64_t first, int64_t stride);
  std::vector<double> cumulative_;  // condition_weights: cumulative share per condition (empty: uniform)
  int64_t conditions_ = 0;
  void pair_speed_stats(const float* Fs, const float* Ft, int64_t dim, int64_t B, FlowStepStats& st) const;
};

class FlowTrainer {
 public:
  // Completes cfg.arch from the data (vocabularies, sequence length, condition set) and sets
  // the model's condition statistics from the training features. Throws std::invalid_argument
  // naming the field when the data is inconsistent.
  FlowTrainer(const FlowConfig& cfg, const FlowTrainData& data);
  // One update at 0-based `step` (sets the learning rate from the schedule).
  FlowStepStats step(int64_t step);
  FlowArch arch() const { return model->arch; }
  // Runs each step as R = comm.size() ranks x `accumulate` micro-batches (see above). Throws
  // std::invalid_argument when the batch is not a multiple of R * accumulate.
  void set_data_parallel(Communicator& comm, int64_t accumulate);
  const DataParallelPlan& plan() const { return plan_; }

  FlowConfig cfg;
  const FlowTrainData& data;
  std::shared_ptr<FlowModel> model;
  std::unique_ptr<AdamW> optimizer;
  CosineWithWarmup schedule;
  Rng data_rng;
  KappaScheduler kappa;

 private:
  FlowStepStats step_sharded(int64_t step, FlowStepStats st, int64_t c);

  std::vector<NamedTensor> params_;
  FlowPairDraw draw_;  // steps 1-2 and their scratch (sized once)
  // data parallel
  Communicator* comm_ = nullptr;
  DataParallelPlan plan_;
  std::unique_ptr<GradientAccumulator> grads_;
  std::unique_ptr<ShardRngStreams> shard_rngs_;
  FlowRowDraws row_draws_;  // step 3's draws of every row (flow/train_rows.h), sized on the first step
};

struct FlowRunOptions {
  std::string run_dir;
  bool resume = false;
  int64_t stop_after = -1;           // >= 0: stop (checkpointed) after this many total steps
  std::FILE* progress_out = stderr;  // nullptr: silent
  ProgressCallback on_progress;      // optional: every step's progress-line values (nn/training_utils.h)
  nlohmann::json identity = nlohmann::json::object();  // must match on resume
  // Data parallel: the ranks (nullptr: this process alone) and micro-batches per rank and step.
  Communicator* comm = nullptr;
  int64_t accumulate = 1;
};

struct FlowTrainResult {
  int64_t steps = 0;
  FlowStepStats last;
  double seconds = 0;
  std::shared_ptr<FlowModel> model;                 // discrete runs
  std::shared_ptr<ContinuousFlowModel> continuous;  // continuous-latent runs (model is then null)
};

// --- shared by FlowTrainer and ContinuousFlowTrainer ---
// Throws std::invalid_argument when the condition set or the sides' features are inconsistent.
void check_flow_conditions(const FlowTrainData& d);
// The widest condition input (max of condition_input_dim: condition_dims, or the segment
// condition's (1 + S) dim_c; 0 for an empty set): the model's cond_max_dim.
int64_t flow_cond_max_dim(const FlowTrainData& d);
// Mean and std (population) of each condition input column over both sides' rows.
void flow_condition_stats(const FlowTrainData& d, std::vector<std::vector<double>>& mean,
                          std::vector<std::vector<double>>& stdv);
// AdamW over the model's parameters (no weight decay on vectors and norms) and the cosine schedule.
std::unique_ptr<AdamW> make_flow_optimizer(Module& model, const FlowTrainOptions& o);
CosineWithWarmup make_flow_schedule(const FlowTrainOptions& o);
// Eq. 12 for one direction from a latent z [B, C_code, L] (differentiable): sum over kept rows of
// |(Phi(D(z), c) - phi_in) / std_c|^2 / denominator (= max(1, kept) dim_c for the whole batch).
Tensor feature_loss_of_latent(const Tensor& z, const FeatureDecoder& decode, int64_t c, const Tensor& phi_in,
                              const Tensor& inv_std, const Tensor& keep, double denominator);

// The run-directory loop of both trainers: resume (checks the checkpoint's config against
// ckpt_config, restores model, optimizer and the "data" stream), config.json, log.csv, the
// progress line, checkpoints every checkpoint_every steps and at the end (rank 0 only).
struct FlowLoop {
  Module* model = nullptr;
  AdamW* optimizer = nullptr;
  Rng* data_rng = nullptr;
  std::function<FlowStepStats(int64_t step)> step;
  std::function<void()> after_resume;  // optional: runs after a checkpoint's state is loaded
  bool sharded = false;  // every rank checks it resumes at rank 0's step
  std::vector<std::string> condition_names;  // the columns of log_conditions.csv (none: no file)
};
FlowTrainResult run_flow_loop(const FlowConfig& cfg, const nlohmann::json& ckpt_config, const FlowRunOptions& options,
                              Communicator& comm, const FlowLoop& loop);

// {"kind": "flow", "config_name", "arch", "train", "identity"}
nlohmann::json flow_checkpoint_config(const FlowConfig& cfg, const FlowArch& arch, const nlohmann::json& identity);

// Trains the discrete flow (FlowTrainer in run_flow_loop, data parallel as options.comm and
// options.accumulate say). train_flow (flow/train_flow.h) calls it for discrete configs.
FlowTrainResult train_discrete_flow(const FlowConfig& cfg, const FlowTrainData& data, const FlowRunOptions& options);

}  // namespace mf::flow
