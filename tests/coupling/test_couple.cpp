// couple(): nearest-neighbour and optimal-transport pseudo-pairs from condition features.
#include <doctest/doctest.h>

#include <algorithm>
#include <cmath>
#include <numeric>
#include <string>
#include <vector>

#include "core/rng.h"
#include "coupling/couple.h"
#include "coupling/lsap.h"

using namespace mf;

namespace {

std::vector<float> normal(Rng& rng, int64_t count) {
  std::vector<float> x(static_cast<size_t>(count));
  for (float& v : x) v = static_cast<float>(rng.normal());
  return x;
}

double assignment_cost(const std::vector<float>& cost, int64_t kt, const std::vector<int32_t>& pi) {
  double s = 0.0;
  for (size_t i = 0; i < pi.size(); ++i) s += cost[i * kt + pi[i]];
  return s;
}

}  // namespace

TEST_CASE("couple: nn is the row-wise argmin of the cost (many-to-one allowed)") {
  Rng rng(1);
  for (const CostMetric metric : {CostMetric::SquaredEuclidean, CostMetric::Cosine}) {
    const int64_t k = 40, kt = 23, d = 6;
    const std::vector<float> src = normal(rng, k * d), tgt = normal(rng, kt * d);
    const std::vector<int32_t> pi = couple(src.data(), k, tgt.data(), kt, d, CouplingMethod::NearestNeighbour, metric);
    std::vector<float> cost(k * kt);
    pairwise_cost(metric, src.data(), k, tgt.data(), kt, d, cost.data());
    REQUIRE(pi.size() == static_cast<size_t>(k));
    for (int64_t i = 0; i < k; ++i) {
      INFO(cost_metric_name(metric), " row ", i);
      REQUIRE((pi[i] >= 0 && pi[i] < kt));
      const float best = *std::min_element(cost.begin() + i * kt, cost.begin() + (i + 1) * kt);
      CHECK(cost[i * kt + pi[i]] == best);
    }
  }
  // One target close to every source: every source picks it.
  const float src[] = {0, 0, 1, 1, -1, 0};
  const float tgt[] = {50, 50, 0.1f, 0.2f, -60, 10};
  const std::vector<int32_t> pi = couple(src, 3, tgt, 3, 2, CouplingMethod::NearestNeighbour);
  CHECK(pi == std::vector<int32_t>{1, 1, 1});
}

TEST_CASE("couple: ot is the optimal permutation (brute force for k <= 7)") {
  Rng rng(2);
  for (int it = 0; it < 200; ++it) {
    const int64_t k = 1 + static_cast<int64_t>(rng.below(7)), kt = k + static_cast<int64_t>(rng.below(2));
    const int64_t d = 1 + static_cast<int64_t>(rng.below(12));
    const CostMetric metric = it % 2 ? CostMetric::Cosine : CostMetric::SquaredEuclidean;
    const std::vector<float> src = normal(rng, k * d), tgt = normal(rng, kt * d);
    const std::vector<int32_t> pi = couple(src.data(), k, tgt.data(), kt, d, CouplingMethod::OptimalTransport, metric);
    std::vector<float> cost(k * kt);
    pairwise_cost(metric, src.data(), k, tgt.data(), kt, d, cost.data());
    const double best = linear_sum_assignment_brute_force(cost.data(), k, kt);
    INFO("instance ", it, " k = ", k, " k' = ", kt, " d = ", d);
    std::vector<int32_t> sorted(pi);
    std::sort(sorted.begin(), sorted.end());
    CHECK(std::adjacent_find(sorted.begin(), sorted.end()) == sorted.end());  // injective
    CHECK((sorted.front() >= 0 && sorted.back() < kt));
    CHECK(assignment_cost(cost, kt, pi) == doctest::Approx(best).epsilon(1e-9).scale(1.0));
  }
}

TEST_CASE("couple: ot recovers a hidden permutation of the same points") {
  Rng rng(3);
  const int64_t k = 256, d = 12;
  const std::vector<float> src = normal(rng, k * d);
  std::vector<int32_t> perm(k);
  std::iota(perm.begin(), perm.end(), 0);
  for (int64_t i = k - 1; i > 0; --i) std::swap(perm[i], perm[rng.below(static_cast<uint64_t>(i + 1))]);
  std::vector<float> tgt(k * d);  // target row perm[i] = source row i
  for (int64_t i = 0; i < k; ++i) std::copy_n(src.begin() + i * d, d, tgt.begin() + perm[i] * d);
  const Tensor s = Tensor::from({k, d}, src.data()), t = Tensor::from({k, d}, tgt.data());
  const IndexTensor pi = couple(s, t, CouplingMethod::OptimalTransport);
  CHECK(pi.shape() == Shape{k});
  bool all = true;
  for (int64_t i = 0; i < k; ++i) all = all && pi.data()[i] == perm[i];
  CHECK(all);
  const IndexTensor nn = couple(s, t, CouplingMethod::NearestNeighbour, CostMetric::Cosine);
  for (int64_t i = 0; i < k; ++i) all = all && nn.data()[i] == perm[i];
  CHECK(all);
}

TEST_CASE("couple: errors name the method, metric and the problem") {
  const float a[6] = {0, 1, 2, 3, 4, 5};
  try {
    couple(a, 3, a, 2, 2, CouplingMethod::OptimalTransport);
    FAIL("expected std::invalid_argument");
  } catch (const std::invalid_argument& e) {
    const std::string msg = e.what();
    CHECK(msg.find("couple(ot, sqeuclidean)") != std::string::npos);
    CHECK(msg.find("k = 3 > k' = 2") != std::string::npos);
  }
  CHECK_NOTHROW(couple(a, 3, a, 2, 2, CouplingMethod::NearestNeighbour));
  float bad[6] = {0, 1, 2, NAN, 4, 5};
  try {
    couple(bad, 3, a, 3, 2, CouplingMethod::NearestNeighbour, CostMetric::Cosine);
    FAIL("expected std::invalid_argument");
  } catch (const std::invalid_argument& e) {
    const std::string msg = e.what();
    CHECK(msg.find("couple(nn, cosine)") != std::string::npos);
    CHECK(msg.find("source feature [1, 1]") != std::string::npos);
  }
  CHECK_THROWS_AS(couple(a, 0, a, 3, 2, CouplingMethod::NearestNeighbour), std::invalid_argument);
  CHECK_THROWS_AS(couple(Tensor::zeros({3, 2}), Tensor::zeros({3, 4}), CouplingMethod::OptimalTransport), ShapeError);
  CHECK(parse_coupling_method("ot") == CouplingMethod::OptimalTransport);
  CHECK(parse_coupling_method("nn") == CouplingMethod::NearestNeighbour);
  try {
    parse_coupling_method("sinkhorn");
    FAIL("expected std::invalid_argument");
  } catch (const std::invalid_argument& e) {
    CHECK(std::string(e.what()).find("nn, ot or random") != std::string::npos);
  }
}

TEST_CASE("couple: random pairs row i with row i whatever the features") {
  Rng rng(7);
  const int64_t k = 9, kt = 12, d = 3;
  const std::vector<float> s = normal(rng, k * d), t = normal(rng, kt * d);
  const std::vector<int32_t> pi = couple(s.data(), k, t.data(), kt, d, CouplingMethod::Random);
  REQUIRE(pi.size() == size_t(k));
  for (int64_t i = 0; i < k; ++i) CHECK(pi[i] == i);
  // Not the nearest neighbours: moving the target rows changes nn but not random.
  std::vector<float> t2 = t;
  std::reverse(t2.begin(), t2.end());
  CHECK(couple(s.data(), k, t2.data(), kt, d, CouplingMethod::Random) == pi);
  CHECK(parse_coupling_method("random") == CouplingMethod::Random);
  CHECK(std::string(coupling_method_name(CouplingMethod::Random)) == "random");
  try {
    couple(t.data(), kt, s.data(), k, d, CouplingMethod::Random);
    FAIL("expected std::invalid_argument");
  } catch (const std::invalid_argument& e) {
    CHECK(std::string(e.what()).find("couple(random, sqeuclidean): random needs") != std::string::npos);
  }
  std::vector<float> bad = s;
  bad[4] = NAN;
  CHECK_THROWS_AS(couple(bad.data(), k, t.data(), kt, d, CouplingMethod::Random), std::invalid_argument);
  const IndexTensor pt = couple(Tensor::from({k, d}, s.data()), Tensor::from({kt, d}, t.data()), CouplingMethod::Random);
  for (int64_t i = 0; i < k; ++i) CHECK(pt.data()[i] == i);
}
