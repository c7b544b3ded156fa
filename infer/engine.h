// The graph-free, fixed-memory retargeting engine behind moreflow.h: the input tokenizer's
// encoder + codebook, the codebook-flow transformer with the guided Euler sampler (most-likely
// jumps), and the output tokenizer's decoder, over one window at a time, batch 1. Same math as
// flow/retarget.h retarget_windows (argmax sampling) on vq/model.h and flow/model.h, written on
// raw pointers:
//   tokenizer  time-major [T, C] rows with zero pad rows, conv1d as one unpacked GEMM per conv
//              (dilation 1) or one per tap (as vq/fast_infer.h), bias/ReLU in the epilogue;
//   flow       h = E_tok[x] + P + (MLP_t(sin q) + e_cond + E_dir), post-norm encoder layers
//              (x1 = LN(x + MHA(x)); out = LN(x1 + W2 gelu(W1 x1))), softmax heads; guidance mixes
//              the null and conditional posteriors (Eq. 10, clipped and renormalised).
// Every buffer is carved at construction from one arena (arena_bytes()); retarget() allocates
// nothing. The weights are used where the model file holds them (mapped or read).
// Threads: 1 runs everything on the calling thread and never enters OpenMP; n > 1 splits the
// output columns of each large GEMM over an OpenMP team of n (each column's sum is the same
// code, so results do not depend on n).
// Not here: file format (model_file.h), the C ABI and streaming (api.cpp), FK/IK.
#pragma once
#include <cstdint>
#include <memory>
#include <string>
#include <vector>

#include "core/kernels/elementwise.h"
#include "core/kernels/gemm.h"
#include "infer/model_file.h"

namespace mf::infer {

struct EngineError : std::runtime_error {
  enum Kind { Argument, Layout, UnknownCondition, FrameSize, Unsupported } kind;
  EngineError(Kind k, const std::string& what) : std::runtime_error(what), kind(k) {}
};

struct ConvOp {
  int64_t cin = 0, cout = 0, k = 0, stride = 1, pad = 0, dil = 1;
  const float* wt = nullptr;    // [k cin, cout]
  const float* bias = nullptr;  // [cout]
};
struct ResBlockOp {  // x + conv2(relu(conv1(relu(x))))
  ConvOp conv1, conv2;
};
struct StageOp {  // encoder: down conv then blocks; decoder: blocks, nearest x2, conv
  ConvOp conv;
  std::vector<ResBlockOp> blocks;
};
struct ConvStack {
  bool present = false;
  ConvOp first, mid, last;  // encoder: first, (stages), last; decoder: first, stages, mid, last
  std::vector<StageOp> stages;
};

struct CharacterSide {
  std::string name;
  std::vector<std::string> channels;  // [D]
  int64_t D = 0, K = 0, C = 0, factor = 4;
  const double* mean = nullptr;  // [D]
  const double* std = nullptr;   // [D]
  ConvStack encoder, decoder;
  const float* codebook = nullptr;  // [K, C]
  std::vector<float> codebook_t;    // [C, K] (load-time copy for the nearest-code GEMM)
  std::vector<float> code_norms;    // [K] |e_k|^2
};

struct EncoderLayerOp {
  const float *qkv_wt, *qkv_b;  // [d, 3d], [3d]
  const float *out_wt, *out_b;  // [d, d], [d]
  const float *ff1_wt, *ff1_b;  // [d, F], [F]
  const float *ff2_wt, *ff2_b;  // [F, d], [d]
  const float *ln1_w, *ln1_b, *ln2_w, *ln2_b;  // [d]
};

struct ConditionInfo {
  std::string name;
  int64_t dim[2] = {0, 0};  // Phi length with the source / target as the input side
};

// core's single-threaded SIMD bodies for the active ISA (softmax / layer norm rows from
// core/kernels/nn_rows.h, pointwise from core/kernels/elementwise.h).
struct RowKernelTable {
  void (*softmax)(float* y, const float* x, int64_t rows, int64_t D);
  void (*layer_norm)(float* y, float* mean, float* rstd, const float* x, const float* gamma, const float* beta,
                     int64_t rows, int64_t D, float eps);
  const ElementwiseIsaKernels* ew;
};

struct RetargetRequest {
  int64_t condition = 0;       // index (0 = null)
  const float* phi = nullptr;  // [dim] raw
  int64_t phi_dim = 0;
  double guidance = 1.0;
  int steps = 16;
  bool reverse = false;
  // [L] output tokens held (in [0, V_out)) or free (-1), or null: token stitching (flow/retarget.h's
  // TokenChain); the caller checks the values (others count as free). Held positions start as those output tokens and keep them; the sampler starts at
  // step round(kappa^-1(h / L) steps) for h held (capped at steps - 1), as flow::TokenChain does.
  const int32_t* held = nullptr;
  // >= 0: the sampler starts at this step instead (flow::first_step_for_held's value for the
  // caller's held share); below `steps`.
  int first_step = -1;
};

class Engine {
 public:
  Engine(const std::string& path, int threads, bool map);
  // From a verified model file already in memory (ModelFile's byte constructor).
  Engine(std::unique_ptr<ModelFile> file, int threads);
  // input [W, D_in] de-normalised frames -> out [W, D_out] de-normalised; codes (may be null)
  // [L] each. When `normalized_out` is given the normalised decoded frames go there instead
  // ([W, D_out]) and `out` is not written (the stream blends before de-normalising).
  void retarget(const RetargetRequest& req, const float* input, float* out, int32_t* codes_in, int32_t* codes_out,
                float* normalized_out = nullptr);
  // The flow alone: input codes [L] (the input side's, in [0, V_in)) -> output codes [L] by the
  // guided Euler sampler (most-likely jumps), as flow::retarget_tokens with sample = false. The
  // graph-free fast path of `moreflow retarget` / `eval` (infer/fast_sampler.h) calls it with
  // codes from the graph encoder. Throws EngineError(Argument) for a condition index, step
  // count, Phi width or input code out of range.
  void sample_tokens(const RetargetRequest& req, const int32_t* codes_in, int32_t* codes_out);
  // Index of a condition name; throws EngineError(UnknownCondition) listing the names.
  int64_t condition_index(const char* name) const;

  const CharacterSide& side(int s) const { return sides_[s]; }
  const std::vector<ConditionInfo>& conditions() const { return conditions_; }
  int64_t window() const { return window_; }
  int64_t tokens_per_window() const { return L_; }
  int64_t output_vocab(bool reverse) const { return reverse ? Vs_ : Vt_; }  // tokens of the output side
  double fps() const { return fps_; }
  bool has_reverse() const { return sides_[1].encoder.present && sides_[0].decoder.present; }
  int64_t arena_bytes() const { return static_cast<int64_t>(arena_.size() * sizeof(float)); }
  int64_t weight_bytes() const;
  const ModelFile& file() const { return *file_; }
  int threads() const { return threads_; }

 private:
  struct Buf {  // time-major [T, C] rows with kPad zero rows before and after
    float* data = nullptr;
    int64_t T = 0, C = 0;
    float* rows() { return data + kPad * C; }
    void shape(int64_t t, int64_t c);
  };
  static constexpr int64_t kPad = 16;
  static constexpr int64_t kMaxWindow = 65536;  // frames per window a model file may declare

  void load_side(int s, const nlohmann::json& m);
  ConvOp take_conv(const std::string& prefix, const nlohmann::json& convs) const;
  void carve();
  // C[M, N] = epi(A[M, K] (row stride lda) Wt[K, N] + beta C + bias)
  void gemm_cols(int64_t M, int64_t N, int64_t K, const float* A, int64_t lda, const float* Wt, float beta, float* C,
                 int64_t ldc, const float* bias, bool relu);
  void conv(const ConvOp& cv, Buf& in, Buf& out, bool relu, bool accumulate);
  void res_blocks(const std::vector<ResBlockOp>& blocks, Buf& x);
  void encode(const CharacterSide& s, const float* normalized, int32_t* codes);  // normalized [W, D]
  void decode(const CharacterSide& s, const int32_t* codes, float* normalized);  // -> [W, D]
  void sample_codes(const RetargetRequest& req);  // x_ input codes -> output codes, in place
  // Posterior [copies, L, V] into probs_ for state x_ at time q; returns the guided rows [L, V].
  const float* posterior(const RetargetRequest& req, double q, int64_t copies, bool need_null, int64_t V);
  void encoder_layer(const EncoderLayerOp& w, int64_t rows);

  std::unique_ptr<ModelFile> file_;
  int threads_ = 1;
  const SgemmIsaKernels* kern_ = nullptr;
  RowKernelTable rows_{};
  CharacterSide sides_[2];
  std::vector<ConditionInfo> conditions_;
  int64_t window_ = 32, L_ = 8;
  double fps_ = 30, kappa_exponent_ = 1.0;
  // flow
  int64_t d_ = 0, layers_ = 0, heads_ = 0, F_ = 0, Vs_ = 0, Vt_ = 0, num_cond_ = 1, cond_max_dim_ = 0, cond_stat_w_ = 1;
  double ln_eps_ = 1e-5;
  const float *tok_ = nullptr, *pos_ = nullptr, *null_ = nullptr, *dir_ = nullptr;
  const float *time0_wt_, *time0_b_, *time2_wt_, *time2_b_, *cond0_wt_, *cond0_b_, *cond2_wt_, *cond2_b_;
  const float *head_t_wt_, *head_t_b_, *head_s_wt_, *head_s_b_, *cond_mean_, *cond_std_;
  std::vector<EncoderLayerOp> layer_ops_;
  // the arena and the buffers carved from it
  std::vector<float> arena_;
  Buf a_, b_, h_, r_;
  float *norm_in_, *norm_out_, *dots_, *latent_;
  float *hid_, *qkv_, *ctx_, *tmp_, *ff_, *logits_, *probs_, *guided_, *scores_, *attn_, *ln_mean_, *ln_rstd_;
  float *sin_, *t1_, *temb_, *cond_in_, *c1_, *econd_, *conf_;
  int32_t *x_, *order_;
};

}  // namespace mf::infer
