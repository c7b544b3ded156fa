// The tokenizer trainer: T2M-GPT's VQ-VAE recipe (AdamW, linear warm-up then multi-step decay,
// smooth-L1 reconstruction + beta * commitment + w * smooth-L1 on the joint-position channels)
// over random batches of normalised windows, with checkpoints, exact --resume, a progress line,
// RUN_DIR/log.csv, non-finite checks naming the step and the tensor, and a held-out
// evaluation (MPJPE in mm after de-normalisation, codebook usage).
//
// Determinism: batches are drawn from the random stream "data" (saved in checkpoints), the
// model's own streams are module state, the schedule is a pure function of the step, and every
// op is bit-identical for any thread count; so a run stopped at step k and resumed ends
// bit-identical to an uninterrupted one, with 1 or 2 threads.
//
// Data parallel (nn/distributed.h, docs/distributed.md): with R ranks (VqRunOptions::comm) and
// A micro-batches per rank (--accumulate A), each global batch of B windows is cut into
// S = R * A shards of B / S rows in row order; shard s runs on rank s / A as its micro-batch
// s % A. Each shard's loss is its own mean; the step's gradient is (g_0 + ... + g_{S-1}) / S
// summed in shard order (GradientAccumulator). The quantizer does not update per shard: the
// shards' encoder rows and codes are gathered into the global batch's and the EMA-reset update
// (and the first step's codebook initialisation, from a no-grad encoder pass over all shards)
// runs once on them, identically on every rank. So R ranks and one process with --accumulate R
// perform the same float operations and write bit-identical checkpoints; S = 1 is the plain
// loop above, unchanged. Only rank 0 writes config.json, log.csv, checkpoints and progress.
// Not here: reading datasets or characters (the train-vq command builds VqTrainData).
#pragma once
#include <cstdint>
#include <cstdio>
#include <functional>
#include <memory>
#include <string>
#include <vector>

#include <nlohmann/json.hpp>

#include "core/tensor.h"
#include "nn/distributed.h"
#include "nn/training_utils.h"
#include "vq/config.h"
#include "vq/model.h"

namespace mf::vq {

struct VqTrainData {
  Tensor train;  // [N, D, window] normalised windows
  Tensor eval;   // [M, D, window] held-out windows, or undefined (then the train windows are evaluated)
  // Joint-position channels [position_offset, position_offset + position_count) (3 per body,
  // metres when de-normalised with position_std).
  int64_t position_offset = 0, position_count = 0;
  std::vector<double> position_std;  // [position_count]
};

// The loss of one batch: total = recon + commit_beta * commit + w * position + w_a * acceleration,
// acceleration = smooth-L1(y[t+1] - 2 y[t] + y[t-1], x[t+1] - 2 x[t] + x[t-1]) over every channel
// of the normalised windows (0 when w_a = 0 or W < 3).
struct VqLoss {
  Tensor total;  // 0-dim, with the graph
  double recon = 0, commit = 0, position = 0, acceleration = 0;
};
VqLoss vq_loss(const VqForward& fwd, const Tensor& target, const VqTrainOptions& o, int64_t position_offset,
               int64_t position_count);

// MPJPE terms of reconstructions y against targets x, both [N, D, W] normalised: over windows,
// frames and the bodies of the position channels, |(y - x)_b * std_b| (metres, the channels
// de-normalised by their std; the mean cancels). Throws ShapeError when the shapes differ.
struct PositionErrorSum {
  double sum_m = 0;   // sum of per-body distances in metres
  int64_t terms = 0;  // N * W * bodies
};
PositionErrorSum position_error_sum(const Tensor& y, const Tensor& x, const VqTrainData& layout);

struct VqEvalResult {
  int64_t windows = 0;
  double mpjpe_mm = 0;       // mean over windows, frames and non-root bodies of |p_rec - p| in mm
  double recon_loss = 0;     // smooth-L1 on the normalised features
  int64_t codes_used = 0;    // distinct codes over all windows
  double usage = 0;          // codes_used / nb_code
  double perplexity = 0;     // of the code histogram over all windows
  bool held_out = true;      // false when evaluated on training windows (no eval split)
};
// Tokenizes and decodes `windows` [M, D, W] in batches (eval mode, no grad) and measures it.
VqEvalResult evaluate_vq(VqVae& model, const Tensor& windows, const VqTrainData& layout, int64_t batch = 256);

struct VqRunOptions {
  std::string run_dir;              // created; config.json, log.csv, checkpoints/
  bool resume = false;              // continue from run_dir's latest checkpoint (fresh start if none)
  int64_t stop_after = -1;          // >= 0: stop after this many total steps (checkpointed), as if killed
  std::FILE* progress_out = stderr; // nullptr: silent
  ProgressCallback on_progress;     // optional: every step's progress-line values (nn/training_utils.h)
  bool evaluate = true;             // held-out evaluation at the end
  // Must match on resume (character, spec hash, normalisation stats...); saved in the config.
  nlohmann::json identity = nlohmann::json::object();
  // Data parallel: the ranks (nullptr: this process alone) and micro-batches per rank and step.
  Communicator* comm = nullptr;
  int64_t accumulate = 1;
  // Test hook, called before each step's forward with the 1-based step number (with the
  // global batch, on every rank).
  std::function<void(int64_t step, VqVae& model, Tensor& batch)> before_step;
};

struct VqTrainResult {
  int64_t steps = 0;        // total steps done (resumed ones included)
  double last_loss = 0, last_recon = 0, last_commit = 0, last_position = 0, last_acceleration = 0, last_perplexity = 0;
  int64_t last_codes_used = 0;
  double seconds = 0;       // wall time of this invocation's loop
  VqEvalResult eval;
  std::shared_ptr<VqVae> model;
};

// The checkpoint config of a run: {"kind": "vq-tokenizer", "arch", "train", "identity"}.
nlohmann::json vq_checkpoint_config(const VqConfig& cfg, const nlohmann::json& identity);

VqTrainResult train_vq(const VqConfig& cfg, const VqTrainData& data, const VqRunOptions& options);

}  // namespace mf::vq
