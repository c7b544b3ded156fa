// The motion tokenizer: T2M-GPT's VQ-VAE (encoder, EMA-reset quantizer, decoder) on windows of
// normalised per-frame features, channel-first [N, D, T] as conv1d eats them.
//
//   Encoder  Conv1d(D, W, 3, 1, 1), ReLU,
//            down_t x [Conv1d(W, W, 2s, s, s/2), Resnet1D(W, depth)],  Conv1d(W, C, 3, 1, 1)
//   Decoder  Conv1d(C, W, 3, 1, 1), ReLU,
//            down_t x [Resnet1D(W, depth), Upsample x2, Conv1d(W, W, 3, 1, 1)],
//            Conv1d(W, W, 3, 1, 1), ReLU, Conv1d(W, D, 3, 1, 1)
//   Resnet1D blocks (pre-activation, no norm): x + conv_k1(relu(conv_k3,dil d,pad d(relu(x)))),
//            dilations growth^i for i < depth run in reverse (9, 3, 1 at depth 3), as T2M-GPT's
//            Resnet1D(reverse_dilation=True) in both encoder and decoder.
// Parameter names follow T2M-GPT's state_dict ("encoder.model.2.1.model.0.conv1.weight").
//
// QuantizeEMAReset (T2M-GPT): z [N, C, T'] -> rows x [N T', C]; on the first training forward
// the codebook is initialised from x (tiled with N(0, (0.01/sqrt C)^2) noise when N T' < K);
// idx = argmin_k |x - e_k|^2 against the codebook before this step's update; in training the
// EMA update  sum_k <- mu sum_k + (1-mu) sum_{i: idx_i = k} x_i,  count_k <- mu count_k + (1-mu) n_k,
// e_k <- sum_k / count_k where count_k >= 1, else e_k <- code_rand_k (row k of the tiled batch;
// the EMA statistics of reset codes stay as they are). Output x + sg[e_idx - x] (straight
// through), commitment mean((x - sg[e_idx])^2) (the caller scales it by beta). Its state (the
// codebook, code_sum, code_count, initialised flag) are module buffers, so checkpoints carry it;
// its noise stream is the module random stream "rng".
// Batch-1 inference without the autograd ops: vq/fast_infer.h (FastTokenizer).
#pragma once
#include <cstdint>
#include <memory>

#include "core/rng.h"
#include "core/tensor.h"
#include "nn/layers.h"
#include "nn/module.h"
#include "vq/config.h"

namespace mf::vq {

// --- quantizer kernels (pure functions on raw row-major buffers) ---

// idx[i] = argmin_k ( |c_k|^2 - 2 x_i . c_k ) (the |x_i|^2 term does not change the argmin;
// ties take the lowest k). x [rows, C], codebook [K, C], scratch [rows, K] (dot products).
// Parallel over rows; bit-identical for any thread count.
void nearest_codes(int32_t* idx, const float* x, const float* codebook, int64_t rows, int64_t K, int64_t C,
                   float* scratch);
// The naive reference: idx[i] = argmin_k sum_c (x_ic - e_kc)^2.
void nearest_codes_reference(int32_t* idx, const float* x, const float* codebook, int64_t rows, int64_t K, int64_t C);

// One EMA-reset step (see the header comment). Reads x [rows, C], idx [rows], code_rand [K, C];
// updates code_sum [K, C], code_count [K], codebook [K, C]; writes batch_count [K] (n_k).
// Rows are summed in row order (deterministic).
void ema_reset_update(float* codebook, float* code_sum, float* code_count, float* batch_count, const float* x,
                      const int32_t* idx, const float* code_rand, int64_t rows, int64_t K, int64_t C, float mu);

// T2M-GPT's _tile: the first K rows of x repeated ceil(K/rows) times plus N(0, std^2) noise,
// std = 0.01 / sqrt(C), when rows < K; else the first K rows of x unchanged. out [K, C].
// Draws K*C normals from rng only when rows < K.
void tile_codes(float* out, const float* x, int64_t rows, int64_t K, int64_t C, Rng& rng);

// exp(-sum_k p_k log(p_k + 1e-7)), p = n / sum n (T2M-GPT's perplexity); 0 counts give 0 terms.
double code_perplexity(const float* batch_count, int64_t K);

// --- modules ---

class ResConv1DBlock : public Module {
 public:
  ResConv1DBlock(Rng& rng, int64_t width, int64_t dilation);
  // x [N, W, T] -> x + conv2(relu(conv1(relu(x))))
  Tensor forward(const Tensor& x) override;
  std::shared_ptr<Conv1d> conv1, conv2;
};

class Resnet1D : public Module {
 public:
  // Blocks with dilations growth^(depth-1), ..., growth, 1 (reverse order, T2M-GPT's default).
  Resnet1D(Rng& rng, int64_t width, int64_t depth, int64_t dilation_growth);
  Tensor forward(const Tensor& x) override;
  std::shared_ptr<Sequential> model;
};

class VqEncoder : public Module {
 public:
  VqEncoder(Rng& rng, const VqArch& arch);
  // x [N, D, T] -> z [N, C, T / downsample_factor]
  Tensor forward(const Tensor& x) override;
  std::shared_ptr<Sequential> model;
};

class VqDecoder : public Module {
 public:
  VqDecoder(Rng& rng, const VqArch& arch);
  // z [N, C, T'] -> x [N, D, T' * downsample_factor]
  Tensor forward(const Tensor& z) override;
  std::shared_ptr<Sequential> model;
};

struct QuantizeResult {
  Tensor quantized;    // [N, C, T'] x + sg[e_idx - x] (straight through)
  Tensor commit_loss;  // 0-dim mean((x - sg[e_idx])^2)
  IndexTensor codes;   // [N, T'] idx
  Tensor rows;         // [N T', C] the detached rows x (what the EMA update reads)
  double perplexity = 0;
  int64_t codes_used = 0;  // distinct codes in this batch
};

class QuantizeEMAReset : public Module {
 public:
  QuantizeEMAReset(int64_t nb_code, int64_t code_dim, double mu, Rng noise_rng);
  // z [N, C, T']. In training mode: initialises the codebook on the first call and applies
  // the EMA-reset update after choosing the codes. In eval mode the codebook is fixed.
  QuantizeResult quantize(const Tensor& z);
  // codes [N, T'] -> e [N, C, T'] (no grad). Throws ShapeError for codes outside [0, K).
  Tensor dequantize(const IndexTensor& codes) const;
  bool initialised() const { return initialised_.data()[0] != 0.0f; }
  // Sets the codebook directly (tests, tools); marks the quantizer initialised.
  void set_codebook(const Tensor& codebook);

  // --- the two state changes of a training forward, callable on their own (data-parallel
  // training runs them once per step on the GLOBAL batch's rows, gathered from every shard) ---
  // T2M-GPT init_codebook: codebook <- tile(x [rows, C]), code_sum <- codebook, code_count <- 1.
  void init_codebook(const float* x, int64_t rows);
  // The EMA-reset update for rows x [rows, C] with codes idx [rows]: draws code_rand = tile(x)
  // from the noise stream, then ema_reset_update. Writes batch_count [K] (n_k).
  void ema_update(const float* x, const int32_t* idx, int64_t rows, float* batch_count);
  // When true, a training-mode quantize() neither initialises nor updates the codebook (it
  // throws if the codebook is not initialised); perplexity and codes_used are then those of
  // this call's rows against the unchanged codebook. The data-parallel trainer sets it.
  bool defer_update = false;

  int64_t nb_code, code_dim;
  double mu;
  Tensor codebook;     // [K, C] buffer
  Tensor code_sum;     // [K, C] buffer (EMA of per-code sums)
  Tensor code_count;   // [K] buffer (EMA of per-code counts)
  Tensor initialised_; // [1] buffer, 1 after initialisation

 private:
  Rng* rng_;
};

struct VqForward {
  Tensor latent;          // [N, C, T'] encoder output z
  Tensor reconstruction;  // [N, D, T]
  QuantizeResult q;
};

class VqVae : public Module {
 public:
  // Parameters drawn from Rng(seed) in construction order (encoder, decoder); the quantizer's
  // noise stream is Rng(seed, 1).
  VqVae(const VqArch& arch, uint64_t seed);
  // x [N, D, T] with T a multiple of downsample_factor.
  VqForward forward_vq(const Tensor& x);
  Tensor forward(const Tensor& x) override { return forward_vq(x).reconstruction; }
  // Tokens of x [N, D, T] (eval semantics, no grad): [N, T / downsample_factor].
  IndexTensor encode(const Tensor& x);
  // The pre-quantisation latent z = encoder(x) of x [N, D, T] (input checked, no grad): [N, C_code, T / f].
  Tensor encode_latent(const Tensor& x);
  // Tokens of a latent z [N, C_code, T'] (nearest codes, no grad): [N, T']. encode(x) is
  // quantize_latent(encode_latent(x)).
  IndexTensor quantize_latent(const Tensor& z);
  // Motion windows [N, D, T' * f] from tokens [N, T'] (no grad).
  Tensor decode(const IndexTensor& codes);

  VqArch arch;
  std::shared_ptr<VqEncoder> encoder;
  std::shared_ptr<QuantizeEMAReset> quantizer;
  std::shared_ptr<VqDecoder> decoder;
};

}  // namespace mf::vq
