// Multi-head self-attention and the Transformer encoder layer, exactly as PyTorch's
// nn.MultiheadAttention (batch_first, no masks) and nn.TransformerEncoderLayer with
// norm_first=False (post-norm), activation "gelu" (erf form), built from core ops so that
// autograd gives the backward (verified against PyTorch by tests/flow/test_transformer.cpp).
//
//   mha(x)   = out_proj( merge_heads( softmax(Q K^T / sqrt(E)) V ) ),
//              [Q K V] = x W_in^T + b_in,  Q, K, V split into H heads of E = D / H
//   layer(x) = x1 = norm1(x + dropout1(mha(x)))
//              out = norm2(x1 + dropout2(linear2(dropout(gelu(linear1(x1))))))
// Attention weights get dropout too (PyTorch's dropout_p) in training mode. The masks are ours
// (flow/dropout8.h), not torch's: only p and inverted scaling are the same.
//
// Parameter names and shapes follow PyTorch's state_dict:
//   self_attn.in_proj_weight [3D, D], self_attn.in_proj_bias [3D],
//   self_attn.out_proj.weight [D, D], self_attn.out_proj.bias [D],
//   linear1.weight [F, D], linear1.bias [F], linear2.weight [D, F], linear2.bias [D],
//   norm1.weight/bias [D], norm2.weight/bias [D].
// Init in distribution as PyTorch: in_proj_weight xavier-uniform, in_proj_bias and
// out_proj.bias zero, Linear layers kaiming-uniform(a = sqrt 5), norms 1 / 0.
//
// The functional forms (templates, float and double) take the weights explicitly so the
// gradient check runs them in double; the Modules hold the parameters and dropout streams.
// Not here: masks, cross-attention, norm_first=True.
#pragma once
#include <cstdint>
#include <memory>

#include "core/rng.h"
#include "core/tensor.h"
#include "nn/layers.h"
#include "nn/module.h"

namespace mf::flow {

// Dropout draws for one forward pass: masks (flow/dropout8.h) from `rng` at Philox blocks
// `counter`, `counter + ceil(n / 8)`, ... (advancing by each mask's blocks). Inactive when
// !training or p == 0.
struct DropoutStream {
  double p = 0;
  bool training = false;
  Rng rng{0};
  uint64_t counter = 0;
};

template <class T>
struct EncoderLayerWeights {
  BasicTensor<T> in_proj_weight, in_proj_bias;    // [3D, D], [3D]
  BasicTensor<T> out_proj_weight, out_proj_bias;  // [D, D], [D]
  BasicTensor<T> linear1_weight, linear1_bias;    // [F, D], [F]
  BasicTensor<T> linear2_weight, linear2_bias;    // [D, F], [D]
  BasicTensor<T> norm1_weight, norm1_bias;        // [D]
  BasicTensor<T> norm2_weight, norm2_bias;        // [D]
};

// x [B, L, D] -> [B, L, D]. Throws ShapeError naming the function when D % heads != 0.
template <class T>
BasicTensor<T> multi_head_attention(const BasicTensor<T>& x, const BasicTensor<T>& in_proj_weight,
                                    const BasicTensor<T>& in_proj_bias, const BasicTensor<T>& out_proj_weight,
                                    const BasicTensor<T>& out_proj_bias, int64_t heads, DropoutStream* drop = nullptr);

// One post-norm encoder layer (header comment). x [B, L, D] -> [B, L, D].
// transposed: the four projection weights are given as W^T ([in, out], contiguous) and applied
// as matmul(x, W^T) + b — the inference path: for a few rows the GEMM runs about twice as fast
// with a plain right operand than with a transposed one (no packing of B).
template <class T>
BasicTensor<T> encoder_layer_forward(const BasicTensor<T>& x, const EncoderLayerWeights<T>& w, int64_t heads,
                                     double eps = 1e-5, DropoutStream* drop = nullptr, bool transposed = false);

// y = x W^T + b with W^T given as wt [in, out] (contiguous): matmul(x, wt) + b.
template <class T>
BasicTensor<T> linear_transposed(const BasicTensor<T>& x, const BasicTensor<T>& wt, const BasicTensor<T>& bias);
// A contiguous copy of W^T for W [out, in] (no grad).
Tensor transposed_copy(const Tensor& w);

class MultiheadAttention : public Module {
 public:
  MultiheadAttention(Rng& rng, int64_t embed_dim, int64_t num_heads);
  int64_t embed_dim, num_heads;
  Tensor in_proj_weight, in_proj_bias;  // [3D, D], [3D]
  std::shared_ptr<Linear> out_proj;     // [D, D]
};

class TransformerEncoderLayer : public Module {
 public:
  // Parameters drawn from `rng` in PyTorch's order (self_attn, linear1, linear2); the dropout
  // masks come from the registered stream "dropout" (seeded by dropout_rng).
  TransformerEncoderLayer(Rng& rng, int64_t d_model, int64_t nhead, int64_t dim_feedforward, double dropout,
                          Rng dropout_rng, double layer_norm_eps = 1e-5);
  // x [B, L, D] -> [B, L, D]. In eval mode without grad and with the inference cache on, runs
  // the transposed-weight path (encoder_layer_forward, transposed = true).
  Tensor forward(const Tensor& x) override;
  EncoderLayerWeights<float> weights() const;
  // Builds (on) or drops (off) the W^T copies of the projections; rebuild after weights change.
  void set_inference_cache(bool on);

  int64_t d_model, nhead, dim_feedforward;
  double dropout_p, eps;
  std::shared_ptr<MultiheadAttention> self_attn;
  std::shared_ptr<Linear> linear1, linear2;
  std::shared_ptr<LayerNorm> norm1, norm2;

  bool has_inference_cache() const { return cached_; }

 private:
  Rng* dropout_rng_;
  bool cached_ = false;
  EncoderLayerWeights<float> cache_;  // projections as W^T [in, out]
};

}  // namespace mf::flow
