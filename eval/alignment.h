// ALI: how well a retargeted motion keeps the condition it was asked to keep, on the condition
// features themselves (kinematics/character/conditions.h, the plain form), window by window:
//   E   = (1 / (N d)) sum_n sum_j ((phi_ret[n, j] - phi_src[n, j]) / sigma_j)^2
//   ALI = 1 / (1 + E)                                   in (0, 1]
// phi_src = Phi(source window, c) with the source term, phi_ret = Phi(retargeted window, c)
// with the target term, sigma_j = the standard deviation of phi_src[:, j] over every held-out
// source window (all categories; floored, see alignment_scale). ALI = 1 for identical
// features, 0.5 when the error is one source standard deviation per feature. Raw features are
// compared, as the flow's coupling and feature loss compare them (one shared scale per
// condition): a half-size robot that walks at half the speed does not keep root-vel.
#pragma once
#include <Eigen/Core>

namespace mf::eval {

// sigma_j of the reference features [N, d]: the population std sd_j, floored at
// max(0.1 mean_k sd_k, 1e-3 max(1, |mean_j|)): a feature that is nearly constant in the source
// (e.g. the roll rate of a synthetic walk) would otherwise turn centimetre-per-second noise
// into a huge E (and dominate the NN baseline's distance).
Eigen::RowVectorXd alignment_scale(const Eigen::MatrixXd& reference);
// E above; throws std::invalid_argument for shape mismatches. NaN for d = 0 (null condition).
double alignment_error(const Eigen::MatrixXd& phi_source, const Eigen::MatrixXd& phi_retargeted,
                       const Eigen::RowVectorXd& sigma);
// The per-feature terms of E: (1 / N) sum_n ((phi_ret[n, j] - phi_src[n, j]) / sigma_j)^2, [d].
Eigen::RowVectorXd alignment_feature_error(const Eigen::MatrixXd& phi_source, const Eigen::MatrixXd& phi_retargeted,
                                           const Eigen::RowVectorXd& sigma);
double alignment(const Eigen::MatrixXd& phi_source, const Eigen::MatrixXd& phi_retargeted,
                 const Eigen::RowVectorXd& sigma);

// Forward-speed agreement of a method's windows with the source's (eval's speed columns):
// means of both, out / source, and the Pearson correlation over windows (NaN when either has
// zero variance or there are fewer than 2 windows). Throws std::invalid_argument on a size mismatch.
struct SpeedAgreement {
  double source = 0, output = 0, ratio = 0, correlation = 0;
};
SpeedAgreement speed_agreement(const Eigen::VectorXd& source, const Eigen::VectorXd& output);

}  // namespace mf::eval
