// DIV: the mean Euclidean distance between random pairs of windows in descriptor space
// (the diversity of Guo et al. 2020, Action2Motion): `pairs` pairs (i, j), i != j, drawn
// uniformly with replacement from a Philox stream seeded with `seed`, so a table is
// reproducible. Returns NaN for fewer than 2 windows.
#pragma once
#include <Eigen/Core>
#include <cstdint>

namespace mf::eval {

double diversity(const Eigen::MatrixXd& descriptors, int pairs = 300, uint64_t seed = 0);

}  // namespace mf::eval
