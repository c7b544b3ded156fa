// ALI (see alignment.h).
#include "eval/alignment.h"

#include <algorithm>
#include <cmath>
#include <limits>
#include <stdexcept>
#include <string>

namespace mf::eval {

Eigen::RowVectorXd alignment_scale(const Eigen::MatrixXd& x) {
  Eigen::RowVectorXd s = Eigen::RowVectorXd::Ones(x.cols());
  if (x.rows() < 1 || x.cols() < 1) return s;
  const Eigen::RowVectorXd mean = x.colwise().mean();
  Eigen::RowVectorXd sd(x.cols());
  for (Eigen::Index j = 0; j < x.cols(); ++j) sd(j) = std::sqrt((x.col(j).array() - mean(j)).square().mean());
  const double shared = 0.1 * sd.mean();  // a near-constant feature must not dominate E
  for (Eigen::Index j = 0; j < x.cols(); ++j)
    s(j) = std::max({sd(j), shared, 1e-3 * std::max(1.0, std::abs(mean(j)))});
  return s;
}

double alignment_error(const Eigen::MatrixXd& a, const Eigen::MatrixXd& b, const Eigen::RowVectorXd& sigma) {
  if (a.rows() != b.rows() || a.cols() != b.cols() || sigma.size() != a.cols())
    throw std::invalid_argument("alignment: features [" + std::to_string(a.rows()) + ", " + std::to_string(a.cols()) +
                                "] and [" + std::to_string(b.rows()) + ", " + std::to_string(b.cols()) + "], scale [" +
                                std::to_string(sigma.size()) + "] do not match");
  if (a.cols() == 0 || a.rows() == 0) return std::numeric_limits<double>::quiet_NaN();
  return (((b - a).array().rowwise() / sigma.array()).square().sum()) / double(a.rows() * a.cols());
}

Eigen::RowVectorXd alignment_feature_error(const Eigen::MatrixXd& a, const Eigen::MatrixXd& b,
                                           const Eigen::RowVectorXd& sigma) {
  alignment_error(a, b, sigma);  // checks the shapes
  if (a.rows() == 0) return Eigen::RowVectorXd::Constant(a.cols(), std::numeric_limits<double>::quiet_NaN());
  return ((b - a).array().rowwise() / sigma.array()).square().colwise().mean().matrix();
}

double alignment(const Eigen::MatrixXd& a, const Eigen::MatrixXd& b, const Eigen::RowVectorXd& sigma) {
  return 1.0 / (1.0 + alignment_error(a, b, sigma));
}

SpeedAgreement speed_agreement(const Eigen::VectorXd& source, const Eigen::VectorXd& output) {
  if (source.size() != output.size())
    throw std::invalid_argument("speed_agreement: " + std::to_string(source.size()) + " source windows but " +
                                std::to_string(output.size()) + " output windows");
  const double nan = std::numeric_limits<double>::quiet_NaN();
  SpeedAgreement a;
  const Eigen::Index n = source.size();
  if (n == 0) return {nan, nan, nan, nan};
  a.source = source.mean(), a.output = output.mean();
  a.ratio = a.source != 0 ? a.output / a.source : nan;
  const Eigen::VectorXd ds = source.array() - a.source, dout = output.array() - a.output;
  const double ss = ds.squaredNorm(), so = dout.squaredNorm();
  a.correlation = n >= 2 && ss > 0 && so > 0 ? ds.dot(dout) / std::sqrt(ss * so) : nan;
  return a;
}

}  // namespace mf::eval
