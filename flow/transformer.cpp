// Multi-head attention and the post-norm encoder layer from core ops (see transformer.h).
#include "flow/transformer.h"

#include <cmath>

#include "core/autograd.h"
#include "core/error.h"
#include "core/ops/elementwise.h"
#include "core/ops/linalg.h"
#include "core/ops/nn.h"
#include "flow/dropout8.h"
#include "flow/heads_op.h"

namespace mf::flow {

namespace {
template <class T>
BasicTensor<T> maybe_dropout(const BasicTensor<T>& x, DropoutStream* drop) {
  if (!drop || !drop->training || drop->p <= 0) return x;
  BasicTensor<T> y = dropout8(x, drop->p, drop->rng, drop->counter, true);
  drop->counter += dropout8_blocks(x.numel());
  return y;
}
}  // namespace

template <class T>
BasicTensor<T> multi_head_attention(const BasicTensor<T>& x, const BasicTensor<T>& in_proj_weight,
                                    const BasicTensor<T>& in_proj_bias, const BasicTensor<T>& out_proj_weight,
                                    const BasicTensor<T>& out_proj_bias, int64_t heads, DropoutStream* drop) {
  if (x.ndim() != 3 || heads < 1 || x.size(2) % heads != 0)
    throw_shape_error("multi_head_attention", "expected x [B, L, D] with D a multiple of heads = " +
                                                  std::to_string(heads), x.shape());
  const int64_t D = x.size(2), E = D / heads;
  if (in_proj_weight.shape() != Shape{3 * D, D})
    throw_shape_error("multi_head_attention", "in_proj_weight must be [3D, D]", in_proj_weight.shape(), x.shape());
  BasicTensor<T> qkv = linear(x, in_proj_weight, in_proj_bias);  // [B, L, 3D]
  std::vector<BasicTensor<T>> parts = split(qkv, {D, D, D}, -1);
  BasicTensor<T> q = split_heads(parts[0], heads);  // [B*H, L, E]
  BasicTensor<T> k = split_heads(parts[1], heads);
  BasicTensor<T> v = split_heads(parts[2], heads);
  // scores = Q K^T / sqrt(E)   [B*H, L, L]
  BasicTensor<T> scores = mul_scalar(bmm(q, k.transpose_last2()), static_cast<T>(1.0 / std::sqrt(double(E))));
  BasicTensor<T> attn = maybe_dropout(softmax(scores), drop);
  BasicTensor<T> ctx = merge_heads(bmm(attn, v), heads);  // [B, L, D]
  return linear(ctx, out_proj_weight, out_proj_bias);
}

template <class T>
BasicTensor<T> linear_transposed(const BasicTensor<T>& x, const BasicTensor<T>& wt, const BasicTensor<T>& bias) {
  BasicTensor<T> y = matmul(x, wt);
  return bias.defined() ? add(y, bias) : y;
}

Tensor transposed_copy(const Tensor& w) {
  NoGradGuard ng;
  return w.detach().transpose_last2().contiguous().detach();
}

template <class T>
BasicTensor<T> encoder_layer_forward(const BasicTensor<T>& x, const EncoderLayerWeights<T>& w, int64_t heads,
                                     double eps, DropoutStream* drop, bool transposed) {
  auto lin = [transposed](const BasicTensor<T>& a, const BasicTensor<T>& wt, const BasicTensor<T>& b) {
    return transposed ? linear_transposed(a, wt, b) : linear(a, wt, b);
  };
  // x1 = norm1(x + dropout1(sa(x)))
  BasicTensor<T> sa;
  if (!transposed) {
    sa = multi_head_attention(x, w.in_proj_weight, w.in_proj_bias, w.out_proj_weight, w.out_proj_bias, heads, drop);
  } else {  // the same attention with W^T operands (inference)
    const int64_t D = x.size(2), E = D / heads;
    std::vector<BasicTensor<T>> parts = split(lin(x, w.in_proj_weight, w.in_proj_bias), {D, D, D}, -1);
    BasicTensor<T> q = split_heads(parts[0], heads), k = split_heads(parts[1], heads), v = split_heads(parts[2], heads);
    BasicTensor<T> scores = mul_scalar(bmm(q, k.transpose_last2()), static_cast<T>(1.0 / std::sqrt(double(E))));
    sa = lin(merge_heads(bmm(maybe_dropout(softmax(scores), drop), v), heads), w.out_proj_weight, w.out_proj_bias);
  }
  BasicTensor<T> x1 = layer_norm(add(x, maybe_dropout(sa, drop)), w.norm1_weight, w.norm1_bias, eps);
  // out = norm2(x1 + dropout2(linear2(dropout(gelu(linear1(x1))))))
  BasicTensor<T> h = maybe_dropout(gelu(lin(x1, w.linear1_weight, w.linear1_bias)), drop);
  BasicTensor<T> ff = maybe_dropout(lin(h, w.linear2_weight, w.linear2_bias), drop);
  return layer_norm(add(x1, ff), w.norm2_weight, w.norm2_bias, eps);
}

MultiheadAttention::MultiheadAttention(Rng& rng, int64_t d, int64_t h)
    : Module("MultiheadAttention"), embed_dim(d), num_heads(h) {
  if (d < 1 || h < 1 || d % h != 0)
    throw std::invalid_argument("MultiheadAttention: embed_dim " + std::to_string(d) +
                                " must be a positive multiple of num_heads " + std::to_string(h));
  // xavier_uniform_: U(-a, a), a = sqrt(6 / (fan_in + fan_out)) with fan_in = D, fan_out = 3D.
  Tensor w = Tensor::empty({3 * d, d});
  const double a = std::sqrt(6.0 / double(d + 3 * d));
  uniform_(w, rng, -a, a);
  in_proj_weight = register_parameter("in_proj_weight", w);
  in_proj_bias = register_parameter("in_proj_bias", Tensor::zeros({3 * d}));
  out_proj = register_module("out_proj", std::make_shared<Linear>(rng, d, d));
  out_proj->bias.fill_(0.0f);  // PyTorch's _reset_parameters zeroes out_proj.bias
}

TransformerEncoderLayer::TransformerEncoderLayer(Rng& rng, int64_t d, int64_t h, int64_t f, double p, Rng drop_rng,
                                                 double layer_norm_eps)
    : Module("TransformerEncoderLayer"), d_model(d), nhead(h), dim_feedforward(f), dropout_p(p), eps(layer_norm_eps) {
  if (p < 0 || p >= 1) throw std::invalid_argument("TransformerEncoderLayer: dropout must be in [0, 1)");
  self_attn = register_module("self_attn", std::make_shared<MultiheadAttention>(rng, d, h));
  linear1 = register_module("linear1", std::make_shared<Linear>(rng, d, f));
  linear2 = register_module("linear2", std::make_shared<Linear>(rng, f, d));
  norm1 = register_module("norm1", std::make_shared<LayerNorm>(d, layer_norm_eps));
  norm2 = register_module("norm2", std::make_shared<LayerNorm>(d, layer_norm_eps));
  dropout_rng_ = &register_rng("dropout", drop_rng);
}

EncoderLayerWeights<float> TransformerEncoderLayer::weights() const {
  EncoderLayerWeights<float> w;
  w.in_proj_weight = self_attn->in_proj_weight;
  w.in_proj_bias = self_attn->in_proj_bias;
  w.out_proj_weight = self_attn->out_proj->weight;
  w.out_proj_bias = self_attn->out_proj->bias;
  w.linear1_weight = linear1->weight;
  w.linear1_bias = linear1->bias;
  w.linear2_weight = linear2->weight;
  w.linear2_bias = linear2->bias;
  w.norm1_weight = norm1->weight;
  w.norm1_bias = norm1->bias;
  w.norm2_weight = norm2->weight;
  w.norm2_bias = norm2->bias;
  return w;
}

void TransformerEncoderLayer::set_inference_cache(bool on) {
  cached_ = on;
  cache_ = EncoderLayerWeights<float>();
  if (!on) return;
  cache_ = weights();
  cache_.in_proj_weight = transposed_copy(cache_.in_proj_weight);
  cache_.out_proj_weight = transposed_copy(cache_.out_proj_weight);
  cache_.linear1_weight = transposed_copy(cache_.linear1_weight);
  cache_.linear2_weight = transposed_copy(cache_.linear2_weight);
}

Tensor TransformerEncoderLayer::forward(const Tensor& x) {
  if (cached_ && !is_training() && !grad_enabled()) return encoder_layer_forward(x, cache_, nhead, eps, nullptr, true);
  DropoutStream drop;
  drop.p = dropout_p;
  drop.training = is_training();
  drop.rng = *dropout_rng_;
  drop.counter = dropout_rng_->counter();
  Tensor y = encoder_layer_forward(x, weights(), nhead, eps, &drop);
  dropout_rng_->set_counter(drop.counter);  // the stream's position is module state (checkpoints)
  return y;
}

#define MF_INSTANTIATE(T)                                                                                   \
  template BasicTensor<T> multi_head_attention<T>(const BasicTensor<T>&, const BasicTensor<T>&,              \
                                                  const BasicTensor<T>&, const BasicTensor<T>&,              \
                                                  const BasicTensor<T>&, int64_t, DropoutStream*);           \
  template BasicTensor<T> encoder_layer_forward<T>(const BasicTensor<T>&, const EncoderLayerWeights<T>&,     \
                                                   int64_t, double, DropoutStream*, bool);                   \
  template BasicTensor<T> linear_transposed<T>(const BasicTensor<T>&, const BasicTensor<T>&, const BasicTensor<T>&);
MF_INSTANTIATE(float)
MF_INSTANTIATE(double)
#undef MF_INSTANTIATE

}  // namespace mf::flow
