// Coverage of the source's condition features by a target dataset (see coverage.h).
#include "eval/coverage.h"

#include <cmath>
#include <limits>
#include <stdexcept>
#include <string>

namespace mf::eval {

Eigen::VectorXd nearest_pool_distance(const RetrievalPool& pool, const Eigen::MatrixXd& query,
                                      const Eigen::RowVectorXd& sigma) {
  if (query.cols() != pool.dim || sigma.size() != pool.dim)
    throw std::invalid_argument("nearest_pool_distance: query has " + std::to_string(query.cols()) + " features, scale " +
                                std::to_string(sigma.size()) + ", the pool " + std::to_string(pool.dim));
  if (pool.size() == 0) throw std::invalid_argument("nearest_pool_distance: the pool is empty");
  // the NN baseline's retrieval picks the nearest window; its distance, in double
  const std::vector<int32_t> idx = retrieve_nearest(pool, query, sigma);
  const int64_t d = pool.dim;
  Eigen::VectorXd out(query.rows());
  for (int64_t n = 0; n < query.rows(); ++n) {
    const float* p = pool.phi.data() + static_cast<int64_t>(idx[static_cast<size_t>(n)]) * d;
    double s = 0;
    for (int64_t j = 0; j < d; ++j) s += std::pow((query(n, j) - double(p[j])) / sigma(j), 2);
    out(n) = std::sqrt(s / double(d));
  }
  return out;
}

double coverage_share(const Eigen::VectorXd& distances, double radius) {
  if (distances.size() == 0) return std::numeric_limits<double>::quiet_NaN();
  int64_t n = 0;
  for (int64_t i = 0; i < distances.size(); ++i) n += distances(i) <= radius;
  return double(n) / double(distances.size());
}

}  // namespace mf::eval
