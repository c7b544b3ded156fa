// The mixture probability path of discrete flow matching (Gat et al. 2024, "Discrete Flow
// Matching", §2; Lipman et al. 2024, "Flow Matching Guide and Code", §7) between source tokens
// x0 and coupled target tokens x1, per position independently:
//   p_q(x | x0, x1) = kappa(q) delta_{x1}(x) + (1 - kappa(q)) delta_{x0}(x),   kappa(q) = q^a
// (a = 1: the linear scheduler). The model learns the posterior p_{1|q}(x1 | x_q) by
// cross-entropy (L_FM); its velocity is u_q(x | z) = kappa'(q) / (1 - kappa(q)) [p_{1|q}(x | z) -
// delta_z(x)], affine in the posterior, which is what makes guidance a mix of posteriors.
// docs/flow.md states the exact losses.
#pragma once
#include <cmath>

namespace mf::flow {

struct KappaScheduler {
  double exponent = 1.0;
  double kappa(double q) const { return q <= 0 ? 0.0 : (q >= 1 ? 1.0 : std::pow(q, exponent)); }
  // d kappa / dq
  double derivative(double q) const { return exponent * std::pow(std::max(q, 0.0), exponent - 1.0); }
  // The probability that a position still holding x0 at q jumps to x1 by q + h under the path:
  // (kappa(q + h) - kappa(q)) / (1 - kappa(q)) (the step the Euler sampler takes; equal to
  // h kappa'(q) / (1 - kappa(q)) to first order, and exactly 1 on the last step).
  double jump_probability(double q, double h) const {
    const double k0 = kappa(q), k1 = kappa(q + h);
    if (k0 >= 1.0) return 1.0;
    const double p = (k1 - k0) / (1.0 - k0);
    return p < 0 ? 0.0 : (p > 1 ? 1.0 : p);
  }
};

}  // namespace mf::flow
