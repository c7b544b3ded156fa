// How well a target dataset covers the source's motion under a condition (issue #15, "target
// data that covers the source"): the share of held-out source windows whose condition features
// Phi have a target window near them,
//   covered(n) = min_m sqrt((1 / d) sum_j ((phi_src[n, j] - phi_pool[m, j]) / sigma_j)^2) <= radius
//   coverage   = (1 / N) sum_n covered(n)
// with sigma the source windows' scale of ALI (alignment_scale) and the pool the NN baseline's
// (every 4th window of the target dataset's target-split clips). The distance is the RMS over
// features in units of sigma, so radius 0.5 means "within half a standard deviation per feature
// on average". A flow trained on coupled pairs can only keep c as well as its target data holds
// windows that share it: low coverage bounds ALI for the flow and NN retrieval alike.
// Not here: the pool (baseline_nn.h), the scale (alignment.h).
#pragma once
#include <Eigen/Core>

#include "eval/baseline_nn.h"

namespace mf::eval {

// The RMS distance above from each query row [N, d] to its nearest pool window, [N]; d = pool.dim.
// Throws std::invalid_argument for shape mismatches or an empty pool.
Eigen::VectorXd nearest_pool_distance(const RetrievalPool& pool, const Eigen::MatrixXd& query,
                                      const Eigen::RowVectorXd& sigma);

// The share of rows of `distances` at most `radius` (NaN for none).
double coverage_share(const Eigen::VectorXd& distances, double radius = 0.5);

}  // namespace mf::eval
