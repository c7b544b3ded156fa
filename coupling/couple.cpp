// couple(): features -> cost matrix -> nearest neighbours or the optimal permutation.
#include "coupling/couple.h"

#include <stdexcept>

#include "coupling/kernels.h"
#include "coupling/lsap.h"

namespace mf {

CouplingMethod parse_coupling_method(const std::string& name) {
  if (name == "nn") return CouplingMethod::NearestNeighbour;
  if (name == "ot") return CouplingMethod::OptimalTransport;
  if (name == "random") return CouplingMethod::Random;
  throw std::invalid_argument("unknown coupling method '" + name + "' (expected nn, ot or random)");
}

const char* coupling_method_name(CouplingMethod method) {
  switch (method) {
    case CouplingMethod::OptimalTransport: return "ot";
    case CouplingMethod::Random: return "random";
    default: return "nn";
  }
}

std::vector<int32_t> couple(const float* source, int64_t k, const float* target, int64_t kt, int64_t d,
                            CouplingMethod method, CostMetric metric) {
  const std::string who = std::string("couple(") + coupling_method_name(method) + ", " +
                          cost_metric_name(metric) + ")";
  if (k < 1 || kt < 1 || d < 1)
    throw std::invalid_argument(who + ": expected non-empty feature sets [k, d], [k', d], got k = " +
                                std::to_string(k) + ", k' = " + std::to_string(kt) + ", d = " +
                                std::to_string(d));
  if (method != CouplingMethod::NearestNeighbour && k > kt)
    throw std::invalid_argument(who + ": " + coupling_method_name(method) + " needs at least as many target rows as source rows, got k = " +
                                std::to_string(k) + " > k' = " + std::to_string(kt));
  if (!source || !target) throw std::invalid_argument(who + ": null feature pointer");
  if (const int64_t bad = kernels::first_nonfinite(source, k * d); bad >= 0)
    throw std::invalid_argument(who + ": source feature [" + std::to_string(bad / d) + ", " +
                                std::to_string(bad % d) + "] is not finite");
  if (const int64_t bad = kernels::first_nonfinite(target, kt * d); bad >= 0)
    throw std::invalid_argument(who + ": target feature [" + std::to_string(bad / d) + ", " +
                                std::to_string(bad % d) + "] is not finite");
  std::vector<int32_t> pi(static_cast<size_t>(k));
  if (method == CouplingMethod::Random) {
    // The batches were drawn independently: row i with row i is already a random pairing.
    for (int64_t i = 0; i < k; ++i) pi[i] = static_cast<int32_t>(i);
    return pi;
  }
  // [k, kt] from the buffer pool: reused across training steps, never zero-filled.
  const Tensor cost = Tensor::empty({k, kt});
  pairwise_cost(metric, source, k, target, kt, d, cost.data());
  if (method == CouplingMethod::NearestNeighbour) {
    rowwise_argmin(cost.data(), k, kt, pi.data());
  } else {
    // Finite features can still overflow to an infinite squared distance: the solver names it.
    LsapResult r = linear_sum_assignment(cost.data(), k, kt);
    pi = std::move(r.col_for_row);
  }
  return pi;
}

IndexTensor couple(const Tensor& source_in, const Tensor& target_in, CouplingMethod method,
                   CostMetric metric) {
  if (!source_in.defined() || !target_in.defined() || source_in.ndim() != 2 || target_in.ndim() != 2 ||
      source_in.size(1) != target_in.size(1))
    throw_shape_error("couple", "expected source [k, d] and target [k', d] features",
                      source_in.defined() ? source_in.shape() : Shape{},
                      target_in.defined() ? target_in.shape() : Shape{});
  const Tensor source = source_in.contiguous(), target = target_in.contiguous();
  const std::vector<int32_t> pi = couple(source.data(), source.size(0), target.data(), target.size(0),
                                         source.size(1), method, metric);
  return IndexTensor::from({source.size(0)}, pi.data());
}

}  // namespace mf
