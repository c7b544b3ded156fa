// The continuous-latent flow transformer (see continuous_model.h).
#include "flow/continuous_model.h"

#include <algorithm>
#include <stdexcept>
#include <string>

#include "core/ops/elementwise.h"

namespace mf::flow {

ContinuousFlowModel::ContinuousFlowModel(const FlowArch& a, uint64_t seed) : FlowBackbone("ContinuousFlowModel", a) {
  if (arch.code_dim < 1)
    throw std::invalid_argument("ContinuousFlowModel: arch field 'code_dim' must be >= 1 (got " +
                                std::to_string(arch.code_dim) + ")");
  Rng rng(seed);
  const int64_t d = arch.d_model, C = arch.code_dim;
  input_projection = register_module("input_projection", std::make_shared<Linear>(rng, C, d));
  build_conditioning(rng);
  build_layers(rng, seed);
  head_velocity_target = register_module("head_velocity_target", std::make_shared<Linear>(rng, d, C));
  head_velocity_source = register_module("head_velocity_source", std::make_shared<Linear>(rng, d, C));
  build_buffers();
  latent_mean_source = register_buffer("latent_mean_source", Tensor::zeros({C}));
  latent_std_source = register_buffer("latent_std_source", Tensor::full({C}, 1.0f));
  latent_mean_target = register_buffer("latent_mean_target", Tensor::zeros({C}));
  latent_std_target = register_buffer("latent_std_target", Tensor::full({C}, 1.0f));
}

void ContinuousFlowModel::set_latent_stats(bool target_side, const std::vector<double>& mean,
                                           const std::vector<double>& std) {
  const int64_t C = arch.code_dim;
  if (int64_t(mean.size()) != C || int64_t(std.size()) != C)
    throw std::invalid_argument("ContinuousFlowModel::set_latent_stats: expected " + std::to_string(C) +
                                " channels, got " + std::to_string(mean.size()) + " means and " +
                                std::to_string(std.size()) + " stds");
  Tensor& m = target_side ? latent_mean_target : latent_mean_source;
  Tensor& s = target_side ? latent_std_target : latent_std_source;
  for (int64_t c = 0; c < C; ++c) {
    m.data()[c] = static_cast<float>(mean[c]);
    s.data()[c] = static_cast<float>(std::max(std[c], 1e-3));
  }
}

Tensor ContinuousFlowModel::standardize(const Tensor& z_in, bool target_side) const {
  const int64_t C = arch.code_dim;
  if (z_in.ndim() != 3 || z_in.size(1) != C)
    throw_shape_error("ContinuousFlowModel::standardize", "expected z [N, " + std::to_string(C) + ", L]", z_in.shape());
  const Tensor z = z_in.contiguous();
  const int64_t N = z.size(0), L = z.size(2);
  const float* m = (target_side ? latent_mean_target : latent_mean_source).data();
  const float* s = (target_side ? latent_std_target : latent_std_source).data();
  Tensor x = Tensor::empty({N, L, C});
  for (int64_t n = 0; n < N; ++n)
    for (int64_t c = 0; c < C; ++c)
      for (int64_t l = 0; l < L; ++l)
        x.data()[(n * L + l) * C + c] = (z.data()[(n * C + c) * L + l] - m[c]) / s[c];
  return x;
}

Tensor ContinuousFlowModel::destandardize(const Tensor& x, bool target_side) const {
  const int64_t C = arch.code_dim;
  if (x.ndim() != 3 || x.size(2) != C)
    throw_shape_error("ContinuousFlowModel::destandardize", "expected x [N, L, " + std::to_string(C) + "]", x.shape());
  const Tensor& m = target_side ? latent_mean_target : latent_mean_source;
  const Tensor& s = target_side ? latent_std_target : latent_std_source;
  // z = x * std + mean, then [N, L, C] -> [N, C, L]
  Tensor z = add(mul(x, s.reshape({1, 1, C})), m.reshape({1, 1, C}));
  return z.transpose_last2().contiguous();
}

Tensor ContinuousFlowModel::encode(const ContinuousFlowInput& in) {
  const int64_t B = in.x.ndim() == 3 ? in.x.size(0) : -1;
  if (in.x.ndim() != 3 || in.x.size(1) != arch.seq_len || in.x.size(2) != arch.code_dim || int64_t(in.t.size()) != B ||
      in.cond.shape() != Shape{B, cond_input_dim()} || in.null_mask.shape() != Shape{B, 1} ||
      in.direction.shape() != Shape{B})
    throw_shape_error("ContinuousFlowModel::encode",
                      "expected x [B, " + std::to_string(arch.seq_len) + ", " + std::to_string(arch.code_dim) +
                          "], t [B], cond [B, " + std::to_string(cond_input_dim()) + "], null_mask [B, 1], direction [B]",
                      in.x.shape(), in.cond.shape());
  Tensor proj = input_projection->forward(in.x);  // [B, L, d]
  return encode_inputs(proj, in.t, in);
}

Tensor ContinuousFlowModel::velocity_target(const Tensor& hidden) { return head_velocity_target->forward(hidden); }
Tensor ContinuousFlowModel::velocity_source(const Tensor& hidden) { return head_velocity_source->forward(hidden); }

void ContinuousFlowModel::prepare_inference() { set_layers_inference_cache(true); }

void ContinuousFlowModel::on_mode_change() {
  if (is_training()) set_layers_inference_cache(false);
}

}  // namespace mf::flow
