// The codebook-flow transformer (see model.h).
#include "flow/model.h"

#include <cmath>
#include <stdexcept>
#include <string>

#include "core/autograd.h"
#include "core/ops/elementwise.h"
#include "core/ops/nn.h"

namespace mf::flow {

FlowModel::FlowModel(const FlowArch& a, uint64_t seed) : FlowBackbone("FlowModel", a) {
  Rng rng(seed);
  const int64_t d = arch.d_model;
  token_embedding = register_module("token_embedding",
                                    std::make_shared<Embedding>(rng, arch.source_vocab + arch.target_vocab, d));
  build_conditioning(rng);
  build_layers(rng, seed);
  head_target = register_module("head_target", std::make_shared<Linear>(rng, d, arch.target_vocab));
  head_source = register_module("head_source", std::make_shared<Linear>(rng, d, arch.source_vocab));
  build_buffers();
}

void FlowModel::prepare_inference() {
  set_layers_inference_cache(true);
  head_target_t_ = transposed_copy(head_target->weight);
  head_source_t_ = transposed_copy(head_source->weight);
}

void FlowModel::on_mode_change() {
  if (!is_training()) return;
  set_layers_inference_cache(false);
  head_target_t_ = Tensor();
  head_source_t_ = Tensor();
}

Tensor FlowModel::logits_target(const Tensor& hidden) {
  if (head_target_t_.defined() && !is_training() && !grad_enabled())
    return linear_transposed(hidden, head_target_t_, head_target->bias);
  return head_target->forward(hidden);
}

Tensor FlowModel::logits_source(const Tensor& hidden) {
  if (head_source_t_.defined() && !is_training() && !grad_enabled())
    return linear_transposed(hidden, head_source_t_, head_source->bias);
  return head_source->forward(hidden);
}

Tensor FlowModel::encode(const FlowInput& in) {
  const int64_t B = in.tokens.size(0), L = in.tokens.size(1);
  if (in.tokens.ndim() != 2 || L != arch.seq_len || int64_t(in.q.size()) != B || in.cond.shape() != Shape{B, cond_input_dim()} ||
      in.null_mask.shape() != Shape{B, 1} || in.direction.shape() != Shape{B})
    throw_shape_error("FlowModel::encode", "expected tokens [B, " + std::to_string(arch.seq_len) +
                                               "], q [B], cond [B, " + std::to_string(cond_input_dim()) +
                                               "], null_mask [B, 1], direction [B]", in.tokens.shape(), in.cond.shape());
  Tensor tok = token_embedding->forward(in.tokens);  // [B, L, d]
  return encode_inputs(tok, in.q, in);
}

}  // namespace mf::flow
