// Retargeting with a trained codebook flow: tokens -> guided Euler sampling -> the output
// tokenizer's decoder -> de-normalised features -> a motion of the output character.
//
// Long clips: windows of W frames (the tokenizers', 32) every `stride` frames (default W/2), the
// last one aligned to the clip's end; each is retargeted on its own and the decoded normalised
// feature frames are blended where windows overlap with triangular weights
// w(t) = min(t + 1, W - t) (a linear cross-fade), then de-normalised. The root trajectory is
// integrated once over the whole blended clip (its velocity and yaw-rate channels), starting
// at the input's world position and heading, so it is continuous across windows. A clip shorter
// than W is padded with its last frame and cropped back.
// Reverse (target -> source) runs the same model with the direction flag and the source head.
// Continuous-latent runs (train.latent "continuous"): FlowRun holds the ContinuousFlowModel instead
// and retarget_windows transports the input encoder's pre-quantisation latents with the guided
// Euler ODE (flow/continuous_sampler.h) and decodes them directly (no codebook lookup); the
// WindowResult codes are then left empty and `sample`/`seed` have no effect (the ODE is
// deterministic). Everything downstream (stitching, retarget_motion) is shared.
#pragma once
#include <cstdint>
#include <functional>
#include <memory>
#include <string>
#include <vector>

#include "flow/continuous_model.h"
#include "flow/data.h"
#include "flow/model.h"
#include "flow/sampler.h"
#include "kinematics/character.h"

namespace mf::flow {

struct FlowRun {
  std::shared_ptr<FlowModel> model;  // eval mode; null for a continuous-latent run
  std::shared_ptr<ContinuousFlowModel> continuous;  // eval mode; the continuous-latent run's model, else null
  bool is_continuous() const { return continuous != nullptr; }
  nlohmann::json config;             // flow_checkpoint_config
  FlowPair pair;
  std::string path;                  // the checkpoint read
  KappaScheduler kappa;
};
// A train-flow run directory (its latest checkpoint) or a checkpoint file. The tokenizers are
// found through the paths recorded at training time. Throws naming the path.
FlowRun load_flow_run(const std::string& run_dir_or_checkpoint);

struct RetargetOptions {
  std::string condition = "null";
  double guidance = 1.0;   // gamma of Eq. 10
  bool reverse = false;    // target -> source
  int steps = 16;
  bool sample = false;     // variations: draw jumps and tokens
  uint64_t seed = 0;
  int64_t stride = 0;      // window stride in frames (0: W / 2)
  // K > 1 (discrete runs, a condition other than null): K token sequences per window — the
  // most likely one (or, with `sample`, a sampled one) and K - 1 sampled ones (seeded by `seed`)
  // — are decoded and the one whose decoded Phi(., c) is closest to the input window's (the
  // feature loss's normalised distance, Eq. 12) is kept: the alignment objective picks among
  // the model's own proposals. K = 1: the plain sampler.
  int candidates = 1;
};

// Index of a condition name in the run's set; throws std::invalid_argument listing the names.
int64_t condition_index(const FlowRun& run, const std::string& name);

// The guided posterior function of the model for inputs in direction `reverse`, condition c
// with raw features phi [N, dim] (undefined for null): see sampler.h. gamma = 1 asks the model
// once with c, gamma = 0 (or c = null) once with null, otherwise both in one batch of 2N rows.
PosteriorFn model_posterior(FlowModel& model, bool reverse, int64_t c, const Tensor& phi, double guidance);

// Input codes [N, L] (of the direction's input character) -> output codes [N, L] by the guided
// Euler sampler (condition index c; phi [N, dim] raw features or undefined for null).
IndexTensor sample_codes(FlowModel& model, const IndexTensor& codes, int64_t c, const Tensor& phi, bool reverse,
                         double guidance, const SamplerOptions& sampler);

// Input tokens [N, L] (codes of the input character) -> output codes [N, L]. Discrete runs only
// (throws std::invalid_argument for a continuous-latent run).
IndexTensor retarget_tokens(FlowRun& run, const IndexTensor& codes, const Tensor& phi, const RetargetOptions& o);

struct WindowResult {
  IndexTensor input_codes, output_codes;  // [N, L] (undefined for a continuous-latent run)
  Tensor output;                          // [N, D_out, W] normalised decoded windows
};
// windows [N, D_in, W] normalised for the input character (channel-first).
WindowResult retarget_windows(FlowRun& run, const Tensor& windows, const RetargetOptions& o);

// The input character's motion -> the output character's motion (long clips stitched).
kin::Motion retarget_motion(FlowRun& run, const kin::Motion& input, const RetargetOptions& o);

// The windowing and stitching of retarget_motion with any map of normalised windows: `input`
// (in_lc's motion) is encoded, normalised with in_stats and cut into [N, D_in, W] windows every
// `stride` frames (< 1: W / 2); map_windows returns [N, D_out, W] normalised output windows,
// which are cross-faded, de-normalised with out_stats and decoded onto the input's start.
// (eval's tokenizer row maps the windows through one tokenizer's encode and decode.)
kin::Motion windowed_motion(const kin::LoadedCharacter& in_lc, const kin::FeatureStats& in_stats,
                            const kin::LoadedCharacter& out_lc, const kin::FeatureStats& out_stats, const kin::Motion& input,
                            int64_t window, int64_t stride, const std::function<Tensor(const Tensor&)>& map_windows);

// The characters of a direction.
const kin::LoadedCharacter& input_character(const FlowRun& run, bool reverse);
const kin::LoadedCharacter& output_character(const FlowRun& run, bool reverse);

}  // namespace mf::flow
