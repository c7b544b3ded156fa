// The conditioning and encoder stack the flow models share (see backbone.h).
#include "flow/backbone.h"

#include <algorithm>
#include <cmath>
#include <stdexcept>
#include <string>

#include "core/ops/elementwise.h"

namespace mf::flow {

Tensor sinusoidal_embedding(const std::vector<float>& t, int64_t d, double scale) {
  const int64_t B = static_cast<int64_t>(t.size());
  Tensor out = Tensor::empty({B, d});
  for (int64_t b = 0; b < B; ++b)
    for (int64_t j = 0; j < d / 2; ++j) {
      const double w = std::pow(10000.0, -2.0 * double(j) / double(d));
      const double a = scale * double(t[b]) * w;
      out.data()[b * d + 2 * j] = static_cast<float>(std::sin(a));
      out.data()[b * d + 2 * j + 1] = static_cast<float>(std::cos(a));
    }
  if (d % 2) for (int64_t b = 0; b < B; ++b) out.data()[b * d + d - 1] = 0.0f;
  return out;
}

FlowBackbone::FlowBackbone(std::string type_name, const FlowArch& a) : Module(std::move(type_name)), arch(a) {
  arch.validate(this->type_name());
}

void FlowBackbone::build_conditioning(Rng& rng) {
  const int64_t d = arch.d_model;
  time_mlp = register_module("time_mlp", std::make_shared<Sequential>());
  time_mlp->emplace_back<Linear>(rng, d, d);
  time_mlp->emplace_back<SiLU>();
  time_mlp->emplace_back<Linear>(rng, d, d);
  cond_mlp = register_module("cond_mlp", std::make_shared<Sequential>());
  cond_mlp->emplace_back<Linear>(rng, cond_input_dim(), d);
  cond_mlp->emplace_back<SiLU>();
  cond_mlp->emplace_back<Linear>(rng, d, d);
  Tensor nul = Tensor::empty({d});
  normal_(nul, rng, 0.0, 0.02);
  null_condition = register_parameter("null_condition", nul);
  direction_embedding = register_module("direction_embedding", std::make_shared<Embedding>(rng, 2, d));
}

void FlowBackbone::build_layers(Rng& rng, uint64_t seed) {
  auto stack = register_module("layers", std::make_shared<Sequential>());
  for (int64_t i = 0; i < arch.layers; ++i) {
    auto layer = std::make_shared<TransformerEncoderLayer>(rng, arch.d_model, arch.heads, arch.d_ff, arch.dropout,
                                                           Rng(seed, 10 + static_cast<uint64_t>(i)));
    stack->push_back(layer);
    layers.push_back(layer);
  }
}

void FlowBackbone::build_buffers() {
  std::vector<float> pos(static_cast<size_t>(arch.seq_len));
  for (int64_t l = 0; l < arch.seq_len; ++l) pos[l] = static_cast<float>(l);
  positions = register_buffer("positions", sinusoidal_embedding(pos, arch.d_model, 1.0));
  const int64_t md = std::max<int64_t>(1, arch.cond_max_dim);
  cond_mean = register_buffer("cond_mean", Tensor::zeros({arch.num_conditions, md}));
  cond_std = register_buffer("cond_std", Tensor::full({arch.num_conditions, md}, 1.0f));
}

void FlowBackbone::set_condition_stats(const std::vector<std::vector<double>>& mean,
                                       const std::vector<std::vector<double>>& std) {
  const int64_t md = cond_mean.size(1);
  cond_mean.fill_(0.0f);
  cond_std.fill_(1.0f);
  for (size_t c = 0; c < mean.size() && int64_t(c) < arch.num_conditions; ++c)
    for (size_t j = 0; j < mean[c].size() && int64_t(j) < md; ++j) {
      cond_mean.data()[c * md + j] = static_cast<float>(mean[c][j]);
      cond_std.data()[c * md + j] = static_cast<float>(std::max(std[c][j], 1e-3));
    }
}

void FlowBackbone::normalize_condition(float* out, const float* phi, int64_t c, int64_t dim) const {
  const int64_t md = cond_mean.size(1);
  for (int64_t j = 0; j < dim; ++j)
    out[j] = (phi[j] - cond_mean.data()[c * md + j]) / cond_std.data()[c * md + j];
}

std::vector<float> FlowBackbone::condition_std(int64_t c, int64_t dim) const {
  const int64_t md = cond_std.size(1);
  return std::vector<float>(cond_std.data() + c * md, cond_std.data() + c * md + dim);
}

void FlowBackbone::condition_input(float* out, int64_t first, int64_t rows, int64_t c, const float* phi,
                                   int64_t dim) const {
  // the error names are built only when throwing: this runs once per row in the trainers' loops
  if (c < 0 || c >= arch.num_conditions)
    throw std::invalid_argument(type_name() + "::condition_input: condition index " + std::to_string(c) +
                                " outside [0, " + std::to_string(arch.num_conditions) + ")");
  if (dim > arch.cond_max_dim)
    throw std::invalid_argument(type_name() + "::condition_input: " + std::to_string(dim) +
                                " features, the model takes at most " + std::to_string(arch.cond_max_dim));
  const int64_t w = cond_input_dim();
  for (int64_t r = 0; r < rows; ++r) {
    float* row = out + (first + r) * w;
    std::fill(row, row + w, 0.0f);
    row[c] = 1.0f;
    if (c != 0 && phi) normalize_condition(row + arch.num_conditions, phi + r * dim, c, dim);
  }
}

void FlowBackbone::set_layers_inference_cache(bool on) {
  for (auto& layer : layers) layer->set_inference_cache(on);
}

Tensor FlowBackbone::encode_inputs(const Tensor& in, const std::vector<float>& q, const FlowConditioning& c) {
  const int64_t B = in.size(0), L = in.size(1), d = arch.d_model;
  Tensor temb = time_mlp->forward(sinusoidal_embedding(q, d, 1000.0));        // [B, d]
  Tensor cemb = cond_mlp->forward(c.cond);                                    // [B, d]
  // e_cond = (1 - m) MLP_cond + m null    (m = null_mask)
  Tensor keep = rsub_scalar(1.0f, c.null_mask);
  Tensor e_cond = add(mul(cemb, keep), mul(c.null_mask, null_condition.reshape({1, d})));
  Tensor per_row = add(add(temb, e_cond), direction_embedding->forward(c.direction));  // [B, d]
  Tensor h = add(add(in, positions.reshape({1, L, d})), per_row.reshape({B, 1, d}));
  for (auto& layer : layers) h = layer->forward(h);
  return h;
}

}  // namespace mf::flow
