// The continuous-latent variant's Euler ODE sampler (see continuous_sampler.h).
#include "flow/continuous_sampler.h"

#include <algorithm>
#include <memory>
#include <stdexcept>
#include <string>

#include "core/autograd.h"

namespace mf::flow {

Tensor euler_integrate(const VelocityFn& velocity, const Tensor& x0, int steps) {
  if (steps < 1) throw std::invalid_argument("euler_integrate: steps must be >= 1 (got " + std::to_string(steps) + ")");
  Tensor x = x0.contiguous().clone();
  const double h = 1.0 / double(steps);
  for (int k = 0; k < steps; ++k) {
    const Tensor v = velocity(x, double(k) * h).contiguous();
    if (v.shape() != x.shape())
      throw_shape_error("euler_integrate", "the velocity must have the state's shape", v.shape(), x.shape());
    // x <- x + h v
    float* xs = x.data();
    const float* vs = v.data();
    const float hf = static_cast<float>(h);
    for (int64_t i = 0; i < x.numel(); ++i) xs[i] += hf * vs[i];
  }
  return x;
}

VelocityFn model_velocity(ContinuousFlowModel& model, bool reverse, int64_t c, const Tensor& phi_in, double guidance,
                          int64_t rows) {
  const char* who = "model_velocity";
  const int64_t N = rows;
  if (N < 1) throw std::invalid_argument(std::string(who) + ": rows must be >= 1 (got " + std::to_string(N) + ")");
  if (c != 0) {
    if (!phi_in.defined())
      throw std::invalid_argument(std::string(who) + ": condition " + std::to_string(c) +
                                  " needs its input-side features phi [N, dim_c] (got none)");
    if (phi_in.ndim() != 2 || phi_in.size(0) != N || phi_in.size(1) < 1 || phi_in.size(1) > model.arch.cond_max_dim)
      throw std::invalid_argument(std::string(who) + ": phi must be [N = " + std::to_string(N) +
                                  ", dim_c] with 1 <= dim_c <= " + std::to_string(model.arch.cond_max_dim) + " (got " +
                                  phi_in.shape().str() + ")");
  }
  const bool need_null = c == 0 || guidance != 1.0, need_cond = c != 0 && guidance != 0.0;
  const int64_t copies = (need_null ? 1 : 0) + (need_cond ? 1 : 0), R = copies * N;
  // Everything but x and t is the same at every Euler step: built once here.
  auto in = std::make_shared<ContinuousFlowInput>();
  in->t.resize(static_cast<size_t>(R));
  in->cond = Tensor::empty({R, model.cond_input_dim()});
  in->null_mask = Tensor::empty({R, 1});
  in->direction = IndexTensor::full({R}, reverse ? 1 : 0);
  const Tensor phi = c != 0 ? phi_in.contiguous() : Tensor();
  const int64_t dim = c != 0 ? phi.size(1) : 0;
  for (int64_t k = 0; k < copies; ++k) {
    const bool is_null = need_null && k == 0;
    model.condition_input(in->cond.data(), k * N, N, is_null ? 0 : c, is_null ? nullptr : phi.data(), is_null ? 0 : dim);
    std::fill(in->null_mask.data() + k * N, in->null_mask.data() + (k + 1) * N, is_null ? 1.0f : 0.0f);
  }
  ContinuousFlowModel* m = &model;
  return [m, reverse, guidance, N, copies, R, in](const Tensor& x_in, double t) {
    NoGradGuard ng;
    if (x_in.ndim() != 3 || x_in.size(0) != N)
      throw std::invalid_argument("model_velocity: the state must be [N = " + std::to_string(N) + ", L, C] (got " +
                                  x_in.shape().str() + ")");
    const Tensor x = x_in.contiguous();
    const int64_t LC = x.size(1) * x.size(2);
    if (!in->x.defined() || in->x.size(1) != x.size(1) || in->x.size(2) != x.size(2))
      in->x = Tensor::empty({R, x.size(1), x.size(2)});  // once per sampler (the state's shape is fixed)
    for (int64_t k = 0; k < copies; ++k) std::copy(x.data(), x.data() + N * LC, in->x.data() + k * N * LC);
    std::fill(in->t.begin(), in->t.end(), static_cast<float>(t));
    Tensor h = m->encode(*in);
    Tensor v = (reverse ? m->velocity_source(h) : m->velocity_target(h)).contiguous();  // [R, L, C]
    if (copies == 1) return v;
    // v = v_null + g (v_c - v_null)
    Tensor out = Tensor::empty({N, x.size(1), x.size(2)});
    const float g = static_cast<float>(guidance);
    const float* vn = v.data();
    const float* vc = v.data() + N * LC;
    for (int64_t i = 0; i < N * LC; ++i) out.data()[i] = vn[i] + g * (vc[i] - vn[i]);
    return out;
  };
}

Tensor transport_latents(ContinuousFlowModel& model, const Tensor& z, int64_t c, const Tensor& phi, bool reverse,
                         double guidance, int steps) {
  NoGradGuard ng;
  const Tensor x0 = model.standardize(z, /*target_side=*/reverse);
  const Tensor x1 =
      euler_integrate(model_velocity(model, reverse, c, c == 0 ? Tensor() : phi, guidance, x0.size(0)), x0, steps);
  return model.destandardize(x1, /*target_side=*/!reverse);
}

}  // namespace mf::flow
