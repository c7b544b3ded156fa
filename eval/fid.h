// Frechet distance between two sets of descriptors, each summarised by a Gaussian (the FID of
// Heusel et al. 2017, on our descriptor instead of Inception features):
//   d^2 = |mu_a - mu_b|^2 + tr(S_a) + tr(S_b) - 2 tr( (S_a^{1/2} S_b S_a^{1/2})^{1/2} )
// The last trace equals tr((S_a S_b)^{1/2}) but is taken on a symmetric positive semi-definite
// matrix, so both square roots come from Eigen's SelfAdjointEigenSolver (eigenvalues below 0,
// rounding only, are clamped to 0). Covariances use 1 / (N - 1) (numpy's np.cov, pytorch-fid).
#pragma once
#include <Eigen/Core>
#include <cstdint>

namespace mf::eval {

struct GaussianStats {
  Eigen::VectorXd mean;  // [d]
  Eigen::MatrixXd cov;   // [d, d]
  int64_t count = 0;
};
// rows = samples [N, d]; throws std::invalid_argument for N < 2.
GaussianStats gaussian_stats(const Eigen::MatrixXd& samples);

// The principal square root of a symmetric positive semi-definite matrix.
Eigen::MatrixXd sqrtm_psd(const Eigen::MatrixXd& s);

// d^2 above (>= 0 up to rounding; clamped at 0). Throws for mismatched dimensions.
double frechet_distance(const GaussianStats& a, const GaussianStats& b);
// frechet_distance of the two sample sets' Gaussians.
double fid(const Eigen::MatrixXd& a, const Eigen::MatrixXd& b);

}  // namespace mf::eval
