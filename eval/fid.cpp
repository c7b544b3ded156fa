// Frechet distance of Gaussians (see fid.h).
#include "eval/fid.h"

#include <Eigen/Eigenvalues>
#include <algorithm>
#include <stdexcept>
#include <string>

namespace mf::eval {

GaussianStats gaussian_stats(const Eigen::MatrixXd& x) {
  if (x.rows() < 2) throw std::invalid_argument("gaussian_stats: need at least 2 samples, got " + std::to_string(x.rows()));
  GaussianStats g;
  g.count = x.rows();
  g.mean = x.colwise().mean().transpose();
  const Eigen::MatrixXd c = x.rowwise() - g.mean.transpose();
  g.cov = (c.transpose() * c) / double(x.rows() - 1);
  return g;
}

Eigen::MatrixXd sqrtm_psd(const Eigen::MatrixXd& s) {
  // s = V diag(l) V^T  ->  s^{1/2} = V diag(sqrt(max(l, 0))) V^T
  const Eigen::MatrixXd sym = 0.5 * (s + s.transpose());
  Eigen::SelfAdjointEigenSolver<Eigen::MatrixXd> es(sym);
  if (es.info() != Eigen::Success) throw std::runtime_error("sqrtm_psd: the eigen-decomposition did not converge");
  const Eigen::VectorXd root = es.eigenvalues().cwiseMax(0.0).cwiseSqrt();
  return es.eigenvectors() * root.asDiagonal() * es.eigenvectors().transpose();
}

double frechet_distance(const GaussianStats& a, const GaussianStats& b) {
  if (a.mean.size() != b.mean.size() || a.cov.rows() != a.mean.size() || b.cov.rows() != b.mean.size())
    throw std::invalid_argument("frechet_distance: dimensions differ (" + std::to_string(a.mean.size()) + " vs " +
                                std::to_string(b.mean.size()) + ")");
  const Eigen::MatrixXd ra = sqrtm_psd(a.cov);
  const Eigen::MatrixXd cross = sqrtm_psd(ra * b.cov * ra);
  const double d2 = (a.mean - b.mean).squaredNorm() + a.cov.trace() + b.cov.trace() - 2.0 * cross.trace();
  return std::max(0.0, d2);
}

double fid(const Eigen::MatrixXd& a, const Eigen::MatrixXd& b) {
  return frechet_distance(gaussian_stats(a), gaussian_stats(b));
}

}  // namespace mf::eval
