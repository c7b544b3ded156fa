// Retargeting with a trained codebook flow: tokens -> guided Euler sampling -> the output
// tokenizer's decoder -> de-normalised features -> a motion of the output character.
//
// Long clips: windows of W frames (the tokenizers', 32) every `stride` frames (default W/2),
// stitched one of three ways (RetargetOptions::stitching):
//   tokens (the default): the windows' tokens are chained. With f frames per token (W / L) and
//     S = stride / f new tokens per window, window n's first L - S output tokens are window
//     n-1's last ones, held fixed while the sampler fills the other S given them (inpainting;
//     sampling starts at q = kappa^-1((L - S) / L), where the path's state has that share of
//     output tokens; in most-likely mode with a linear kappa and steps >= 2L this only skips
//     steps in which nothing would jump, otherwise the skipped steps might have), so
//     consecutive windows agree in token space. Each window's L tokens are then decoded on their
//     own (the context the tokenizer was trained on) and the decoded normalised frames are
//     cross-faded where windows overlap with triangular weights w(t) = min(t + 1, W - t).
//     Windows are sampled one after another (each depends on the last); the clip is padded to
//     W + (N - 1) stride frames with its last feature row and cropped back.
//   tokens-one-pass: the same chained tokens, one sequence of L + (N - 1) S codes, decoded in one
//     pass by the output decoder (no blending: every frame sees all its neighbours' tokens). The
//     decoder then sees longer contexts than its 8-token training windows; docs/results.md has
//     what that does to FID, NAT and speed.
//   crossfade: each window is retargeted on its own (all in one batch), decoded, and cross-faded
//     as above, the last window aligned to the clip's end.
// TokenChain does the chaining; flow/retarget_stream.h does the same frame by frame.
// Either way the features are then de-normalised and the root trajectory is integrated once
// over the whole clip (velocity and yaw-rate channels) from the input's world position and
// heading, so it is continuous across windows. A clip shorter than W is padded with its last
// frame and cropped back. Continuous-latent runs always cross-fade (they have no tokens).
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
#include "flow/fast_sampler.h"
#include "flow/model.h"
#include "flow/sampler.h"
#include "kinematics/character/character.h"

namespace mf::flow {

struct FlowRun {
  std::shared_ptr<FlowModel> model;  // eval mode; null for a continuous-latent run
  std::shared_ptr<ContinuousFlowModel> continuous;  // eval mode; the continuous-latent run's model, else null
  bool is_continuous() const { return continuous != nullptr; }
  nlohmann::json config;             // flow_checkpoint_config
  FlowPair pair;
  std::string path;                  // the checkpoint read
  KappaScheduler kappa;
  // Optional graph-free token sampler (flow/fast_sampler.h; infer::attach_fast_sampler). Shared by
  // copies of the run; null: retarget_tokens uses the graph.
  std::shared_ptr<FastTokenSampler> fast;
};
// A train-flow run directory (its latest checkpoint) or a checkpoint file. The tokenizers are
// found through the paths recorded at training time, the characters' files in `search` then
// $MOREFLOW_MODELS_ROOT. Throws naming the path.
FlowRun load_flow_run(const std::string& run_dir_or_checkpoint, const kin::SpecSearchPaths& search = {});

enum class Stitching { tokens, tokens_one_pass, crossfade };
// "tokens" / "tokens-one-pass" / "crossfade"; throws std::invalid_argument naming the accepted values.
Stitching parse_stitching(const std::string& name);
const char* stitching_name(Stitching s);

struct RetargetOptions {
  std::string condition = "null";
  double guidance = 1.0;   // gamma of Eq. 10
  bool reverse = false;    // target -> source
  int steps = 16;
  bool sample = false;     // variations: draw jumps and tokens
  uint64_t seed = 0;
  int64_t stride = 0;      // window stride in frames (0: W / 2); tokens stitching: a multiple of W / L, at most W
  Stitching stitching = Stitching::tokens;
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
// Euler sampler (condition index c; phi [N, dim] raw features or undefined for null; `fixed`:
// output tokens held, see euler_sample).
IndexTensor sample_codes(FlowModel& model, const IndexTensor& codes, int64_t c, const Tensor& phi, bool reverse,
                         double guidance, const SamplerOptions& sampler, const IndexTensor* fixed = nullptr);

// Input tokens [N, L] (codes of the input character) -> output codes [N, L]. Discrete runs only
// (throws std::invalid_argument for a continuous-latent run). `fixed` [N, L] (optional): output
// tokens held (>= 0) or free (-1), with the sampler starting at `first_step` (sampler.h).
IndexTensor retarget_tokens(FlowRun& run, const IndexTensor& codes, const Tensor& phi, const RetargetOptions& o,
                            const IndexTensor* fixed = nullptr, int first_step = 0);

// The input codes [N, L] of normalised input windows [N, D_in, W] and their condition input
// phi [N, condition_input_dim] (flow/data.h condition_input_features: the whole window's Phi
// [N, dim_c], then the segments' with train.segment_condition; undefined for the null condition).
struct EncodedWindows {
  IndexTensor codes;
  Tensor phi;
};
EncodedWindows encode_windows(FlowRun& run, const Tensor& windows, const RetargetOptions& o);

// Token-space stitching (see the top of this file): push windows in order; tokens() is the output
// sequence so far, L codes for the first window and S more for each next one. discard_before()
// drops tokens no longer needed (a stream's memory stays bounded); indices stay global.
class TokenChain {
 public:
  // Throws std::invalid_argument for a continuous-latent run or a stride that is not a multiple
  // of W / L in [W / L, W].
  TokenChain(FlowRun& run, const RetargetOptions& o);
  int64_t stride() const { return stride_; }               // frames between window starts
  int64_t frames_per_token() const { return frames_per_token_; }
  int64_t tokens_per_window() const { return L_; }
  int64_t new_tokens() const { return new_tokens_; }       // S: tokens each window after the first adds
  int64_t windows() const { return windows_; }
  // codes [1, L] and phi [1, dim] (undefined for null) of the next input window.
  void push(const IndexTensor& codes, const Tensor& phi);
  int64_t end() const { return first_ + static_cast<int64_t>(tokens_.size()); }  // one past the last token
  int64_t begin() const { return first_; }
  // Output tokens [begin, end) as [1, n] codes (begin <= b <= e <= end()).
  IndexTensor tokens(int64_t b, int64_t e) const;
  void discard_before(int64_t index);

 private:
  FlowRun* run_;
  RetargetOptions o_;
  int64_t L_, stride_, frames_per_token_, new_tokens_, windows_ = 0, first_ = 0;
  int first_step_;
  std::vector<int32_t> tokens_;
};

struct WindowResult {
  IndexTensor input_codes, output_codes;  // [N, L] (undefined for a continuous-latent run)
  Tensor output;                          // [N, D_out, W] normalised decoded windows
};
// windows [N, D_in, W] normalised for the input character (channel-first).
WindowResult retarget_windows(FlowRun& run, const Tensor& windows, const RetargetOptions& o);

// The input character's motion -> the output character's motion (long clips stitched as
// o.stitching says).
kin::Motion retarget_motion(FlowRun& run, const kin::Motion& input, const RetargetOptions& o);

// Triangular cross-fade (w(t) = min(t + 1, W - t)) of decoded windows [N, D, W] starting at
// `starts` (frames >= T dropped): [T, D]. Every frame < T must be covered by a window.
Tensor crossfade_windows(const Tensor& windows, const std::vector<int64_t>& starts, int64_t T);

// The windowing and stitching of retarget_motion (crossfade) with any map of normalised windows: `input`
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
