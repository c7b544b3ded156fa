// A graph-free inference path for a trained tokenizer: encode + quantize + decode of one clip
// (batch 1) with no autograd, no temporaries and no im2col. Activations are time-major
// [T, C] rows (the transpose of the model's [1, C, T]) with zero pad rows on both sides, so a
// conv1d of kernel k, stride s, dilation d reads its taps as strided rows of the same buffer:
//
//   y[t, o] = epi( b[o] + sum_j sum_c x[s t + j d - pad, c] W[o, c, j] )
//
// For d = 1 the k taps of one output row are k*C consecutive floats, so the whole conv is one
// unpacked GEMM (core's direct kernel: M = T_out, N = C_out, K = k C_in, A row stride s C_in)
// against the weights stored once as Wt[j C_in + c, o]; for d > 1 it is k GEMMs accumulated
// (beta = 1). Bias and ReLU ride in the GEMM epilogue; the residual add is the k1 conv's
// beta = 1 into the block input. Same math as VqVae::encode/decode (vq/model.h); results agree
// to float rounding (the K sums run in another order), and the codes up to exact near-ties.
// Not here: training (the model keeps the graph path), batches > 1.
#pragma once
#include <cstdint>
#include <vector>

#include "core/tensor.h"
#include "vq/model.h"

namespace mf::vq {

class FastTokenizer {
 public:
  // Copies the weights and the codebook out of `model` (later changes to it are not seen).
  explicit FastTokenizer(const VqVae& model);
  // x [1, D, T] (or [D, T]) normalised features, T a positive multiple of the downsampling
  // factor -> codes [T / f]. Throws ShapeError otherwise.
  std::vector<int32_t> encode(const Tensor& x);
  // codes [T'] -> motion [1, D, T' f]. Throws std::invalid_argument for a code outside [0, K).
  Tensor decode(const std::vector<int32_t>& codes);

 private:
  struct Conv {
    int64_t cin = 0, cout = 0, k = 0, stride = 1, pad = 0, dil = 1;
    std::vector<float> wt;    // [k cin, cout]: wt[(j cin + c) cout + o] = W[o, c, j]
    std::vector<float> bias;  // [cout]
  };
  struct Block {  // ResConv1DBlock: x + conv2(relu(conv1(relu(x))))
    Conv conv1, conv2;
  };
  struct Stage {  // encoder: down, blocks; decoder: blocks, (upsample), up
    Conv conv;
    std::vector<Block> blocks;
  };
  // A time-major activation buffer with kPad zero rows before and after the T rows.
  struct Buffer {
    std::vector<float> data;
    int64_t T = 0, C = 0;
    float* rows() { return data.data() + kPad * C; }
    void shape(int64_t t, int64_t c);  // grows (never shrinks) and zeroes the pad rows
  };
  static constexpr int64_t kPad = 16;  // >= every conv's padding (9 at depth 3)

  static Conv take_conv(const Module& m);
  // out = epi(conv(in)); accumulate: out += conv(in) (the residual add); relu after the sum.
  void conv(const Conv& cv, Buffer& in, Buffer& out, bool relu, bool accumulate);
  void res_blocks(const std::vector<Block>& blocks, Buffer& x);

  int64_t D_, K_, C_, factor_;
  Conv enc_in_, enc_out_, dec_in_, dec_mid_, dec_out_;
  std::vector<Stage> enc_stages_, dec_stages_;
  std::vector<float> codebook_;  // [K, C]
  Buffer a_, b_, h_, r_;
  std::vector<float> scratch_;   // nearest_codes scratch [(rows + 1) K]
};

}  // namespace mf::vq
