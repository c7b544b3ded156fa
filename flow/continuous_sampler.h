// The continuous-latent variant's sampler: the flow ODE dx/dt = v(x, t) integrated by Euler from
// t = 0 (x0 = the standardised input latent) to t = 1 in `steps` equal steps,
//   x_{k+1} = x_k + h v(x_k, t_k),   t_k = k h,   h = 1 / steps,
// with classifier-free guidance (Eq. 10 on velocities) v = v(null) + gamma (v(c) - v(null)):
// gamma = 1 asks the model once with c, gamma = 0 (or c = null) once with null, otherwise both in
// one batch of 2N rows. Deterministic (no draws): the same input gives the same output.
// Not here: the discrete flow's sampler (flow/sampler.h).
#pragma once
#include <cstdint>
#include <functional>

#include "core/tensor.h"
#include "flow/continuous_model.h"

namespace mf::flow {

// Velocity of the state x [N, L, C] at time t: [N, L, C].
using VelocityFn = std::function<Tensor(const Tensor& x, double t)>;

// Euler integration of dx/dt = v(x, t) over [0, 1]; x0 [N, L, C] -> x(1). Throws
// std::invalid_argument for steps < 1 or a velocity of the wrong shape.
Tensor euler_integrate(const VelocityFn& velocity, const Tensor& x0, int steps);

// The guided velocity of the model in direction `reverse` (the source head when true) for
// condition c with raw input-side features phi [N, dim_c] (undefined for null), for states of
// N = rows windows. The condition input, null mask and direction are built here, once; each call
// fills only x and t of that one input buffer (so one VelocityFn is not for concurrent calls). Throws std::invalid_argument when c != null and phi is missing or not
// [rows, dim_c] with 1 <= dim_c <= arch.cond_max_dim (the model does not know each condition's
// width), and, from the returned function, for a state that is not [rows, L, C].
VelocityFn model_velocity(ContinuousFlowModel& model, bool reverse, int64_t c, const Tensor& phi, double guidance,
                          int64_t rows);

// Raw latents z [N, C, L] of the direction's input character -> raw latents [N, C, L] of its
// output character: standardise (input side), integrate, de-standardise (output side).
Tensor transport_latents(ContinuousFlowModel& model, const Tensor& z, int64_t c, const Tensor& phi, bool reverse,
                         double guidance, int steps);

}  // namespace mf::flow
