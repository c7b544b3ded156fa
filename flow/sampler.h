// The Euler sampler of the discrete flow (Gat et al. 2024, Algorithm 1, for the mixture path):
// from q = 0 (every position holds an input token) to q = 1 in `steps` equal steps. At each
// step the posterior p_{1|q}(. | x_q) [B, L, V] over the output vocabulary is asked for once,
// and each position that still holds an input token jumps to an output token with probability
// lambda = (kappa(q+h) - kappa(q)) / (1 - kappa(q)) (flow/path.h). On the last step lambda = 1:
// every position takes its final token.
//
//   sampled (variations, --samples N --seed S): a position jumps when u < lambda (u uniform)
//     and its new token is drawn from the posterior; on the last step every position draws.
//   most likely (the default): per sequence, the round(lambda m) positions of the m not yet
//     jumped with the most confident posterior jump, to their argmax; on the last step every
//     position takes the argmax of the final posterior ("the most likely tokens at q = 1").
//
// Classifier-free guidance (Eq. 10): v = (1 - g) v(null) + g v(c). The velocity is affine in
// the posterior with the same coefficients, so the guided velocity is that of the mixed
// posterior p = (1 - g) p(null) + g p(c); for g > 1 (or < 0) p can have negative entries: they
// are clipped to 0 and the row renormalised (a row that clips to all zeros falls back to p(c)).
// guided_posterior() does this (core/kernels/guided_posterior.h, which infer/engine.cpp calls
// too); the model posterior function (flow/retarget.h) calls it.
#pragma once
#include <cstdint>
#include <functional>
#include <vector>

#include "core/rng.h"
#include "core/tensor.h"
#include "flow/path.h"

namespace mf::flow {

// Posterior over the output vocabulary given the state x_q (unified ids) at time q: [B, L, V],
// rows summing to 1.
using PosteriorFn = std::function<Tensor(const IndexTensor& x_q, double q)>;

struct SamplerOptions {
  int steps = 16;
  bool sample = false;        // draw jumps and tokens (variations) instead of the most likely
  uint64_t seed = 0;          // for sample = true
  KappaScheduler kappa;
  // Steps before it are skipped: sampling starts at q = first_step / steps (for a state some of
  // whose positions are fixed output tokens: see euler_sample's `fixed`). 0 <= first_step < steps.
  int first_step = 0;
};

// x0 [B, L] unified ids of the input tokens; output tokens are ids [out_offset, out_offset + V)
// in the unified space. Returns the final tokens as indices in [0, V) [B, L]. When `still_input`
// is given it receives, after every step, the fraction of positions still holding input tokens
// (steps - first_step entries). `fixed` [B, L] (optional): output tokens in [0, V) that positions
// hold from the start and keep (inpainting: the sampler only moves the positions where it is -1).
// Throws std::invalid_argument for steps < 1, first_step outside [0, steps), a posterior or
// `fixed` of the wrong shape.
IndexTensor euler_sample(const PosteriorFn& posterior, const IndexTensor& x0, int64_t out_offset, int64_t vocab,
                         const SamplerOptions& options, std::vector<double>* still_input = nullptr,
                         const IndexTensor* fixed = nullptr);

// The first step for a state whose held (fixed) positions are the share `held_share` of all:
// round(kappa^-1(held_share) steps), where the path has jumped that share, capped to
// [0, steps - 1] (token stitching; infer/engine.cpp computes the same).
int first_step_for_held(double held_share, const KappaScheduler& kappa, int steps);

// p = (1 - g) p_null + g p_cond, clipped at 0 and renormalised per row of the last axis when any
// entry is negative (mf::guided_posterior_rows over the rows). p_null, p_cond [..., V], same shape.
Tensor guided_posterior(const Tensor& p_null, const Tensor& p_cond, double guidance);

}  // namespace mf::flow
