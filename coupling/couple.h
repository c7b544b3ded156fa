// Multi-sample condition coupling (paper §3.3, Appendix A.3, Algorithm 1): every flow training
// step pairs an independently drawn source batch with a target batch by their condition
// features, giving the pseudo-pair index pi[i] (a target row) for each source row i.
//   nn: pi[i] = argmin_j cost[i, j]            (many-to-one allowed)
//   ot: pi = the permutation minimising sum_i cost[i, pi[i]] (exact, coupling/lsap.h); needs
//       k <= k' (every source row gets a distinct target row)
//   random: pi[i] = i, the ablation "random pairing instead of condition coupling": the trainer
//       draws the source and target batches independently, so pairing row i with row i is a
//       uniformly random pairing; the features are checked but not read; needs k <= k'
// cost is the squared Euclidean (Eq. 14) or cosine distance of the features (coupling/cost.h).
#pragma once
#include <cstdint>
#include <string>
#include <vector>

#include "core/tensor.h"
#include "coupling/cost.h"

namespace mf {

enum class CouplingMethod : int {
  NearestNeighbour = 0,  // "nn"
  OptimalTransport,      // "ot"
  Random,                // "random"
};
// "nn" | "ot" | "random"; throws std::invalid_argument naming the accepted values.
CouplingMethod parse_coupling_method(const std::string& name);
const char* coupling_method_name(CouplingMethod method);

// source [k, d], target [kt, d] row-major -> pi [k] (indices into target rows). Throws
// std::invalid_argument for empty sets, d < 1, non-finite features or (ot, random) k > kt.
std::vector<int32_t> couple(const float* source, int64_t k, const float* target, int64_t kt, int64_t d,
                            CouplingMethod method, CostMetric metric = CostMetric::SquaredEuclidean);
// Tensor form: source [k, d], target [k', d] (float, any strides) -> IndexTensor [k].
IndexTensor couple(const Tensor& source, const Tensor& target, CouplingMethod method,
                   CostMetric metric = CostMetric::SquaredEuclidean);

}  // namespace mf
