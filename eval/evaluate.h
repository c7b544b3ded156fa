// `moreflow eval` as a library call: held-out source clips (the source dataset's eval part) ->
// each method's retargeted clips on each target character -> FID, DIV, ALI, NAT per category
// (descriptor.h, fid.h, diversity.h, alignment.h, naturalness.h) -> an EvalTable (table.h).
//
// Methods: "source" (the held-out clips themselves, always the first row of each target: the
// metrics' floor — FID 0 and ALI 1 by construction, its DIV and NAT are the real motion's),
// "ik" (baseline_ik.h), "nn" (baseline_nn.h), the reference rows "still" and "tokenizer"
// (baseline_reference.h) and trained flow models (flow/retarget.h's
// retarget_motion with the chosen condition and guidance; a model is used for the target whose
// character it outputs). Every method sees the same clips and the same window starts.
//
// Per category and (method, target): windows of `window` frames every `window_stride` frames of
// each clip (kin::window_starts); FID between the source windows' and the retargeted windows'
// standardised descriptors; DIV of the retargeted descriptors; ALI between Phi(source, c) and
// Phi(retargeted, c) window by window; NAT over every frame of the retargeted clips; the field
// metrics (field_metrics.h: ground penetration, foot sliding, contact kept, joint limit and
// velocity, self-collision) over every frame, contact kept against the source clip's contacts
// through the IK config's foot pairs (the source row: each source foot with itself).
#pragma once
#include <cmath>
#include <cstdint>
#include <functional>
#include <memory>
#include <string>
#include <vector>

#include "eval/field_metrics.h"
#include "eval/naturalness.h"
#include "eval/table.h"
#include "flow/retarget.h"
#include "kinematics/dataset/dataset.h"

namespace mf::eval {

struct EvalTarget {
  kin::Dataset dataset;           // the target character's dataset (NN pool, character)
  kin::LoadedCharacter character;
};

struct EvalMethod {
  // Still and Tokenizer are reference rows (baseline_reference.h); Tokenizer uses `run`'s target
  // tokenizer and, like Flow, applies to the target character `run` outputs.
  enum class Kind { Ik, Nn, Flow, Still, Tokenizer };
  Kind kind = Kind::Ik;
  std::string label;                    // the table's Method column
  std::shared_ptr<flow::FlowRun> run;   // Flow and Tokenizer
  double guidance = NAN;                // Flow only: gamma for this row (NaN: EvalOptions::guidance)
  std::string stitching;                // Flow only: "tokens" or "crossfade" for this row (empty: EvalOptions::stitching)
};

struct EvalOptions {
  std::string condition = "root-vel";
  double guidance = 2.0;       // gamma of Eq. 10 (flow rows)
  int steps = 16;              // Euler steps (flow rows)
  int candidates = 1;          // flow rows: RetargetOptions::candidates (best of K by the condition's features)
  std::string stitching = "tokens";  // flow rows: RetargetOptions::stitching (tokens, tokens-one-pass, crossfade)
  bool sample = false;         // flow rows: draw jumps and tokens from the posterior (seeded) instead of the most likely
  uint64_t seed = 0;           // DIV pairs and flow sampling
  int max_clips = 0;           // per category, first N eval clips (0: all)
  int window = 32;             // frames per window (the tokenizers')
  int window_stride = 8;       // between metric windows
  int nn_pool_stride = 4;      // between retrieval-pool windows
  double coverage_radius = 0.5;  // coverage.h: a source window is covered by a target window this near (RMS, in sigma)
  int div_pairs = 300;
  NaturalnessThresholds nat;
  FieldThresholds field;
  bool field_metrics = true;   // false: the field_ columns stay NaN (nothing else changes)
  // Called before each clip of each row: e.g. "ik -> t1 3/50 clipname".
  std::function<void(const std::string& line)> progress;
};

// Throws std::invalid_argument when the source dataset has no eval clips, a flow model does not
// map the source character to any target, or the condition is not in a model's set.
EvalTable evaluate(const kin::Dataset& source_dataset, const kin::LoadedCharacter& source,
                   const std::vector<EvalTarget>& targets, const std::vector<EvalMethod>& methods,
                   const EvalOptions& options);

}  // namespace mf::eval
