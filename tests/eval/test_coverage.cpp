// Coverage of the source's condition features by a target pool (eval/coverage.h): the nearest
// distance equals a brute-force search in double precision, and the share counts the rows
// within the radius.
#include <doctest/doctest.h>

#include <cmath>
#include <limits>

#include "core/rng.h"
#include "eval/coverage.h"

using namespace mf;
using namespace mf::eval;

TEST_CASE("coverage: nearest pool distances equal brute force, the share counts rows within the radius") {
  Rng rng(17);
  const int d = 3, M = 57, N = 23;
  RetrievalPool pool;
  pool.dim = d;
  pool.refs.resize(M);
  pool.phi.resize(static_cast<size_t>(M * d));
  for (float& v : pool.phi) v = static_cast<float>(rng.uniform(-2, 2));
  Eigen::MatrixXd q(N, d);
  for (int n = 0; n < N; ++n)
    for (int j = 0; j < d; ++j) q(n, j) = rng.uniform(-3, 3);
  Eigen::RowVectorXd sigma(d);
  sigma << 0.5, 1.0, 2.0;
  const Eigen::VectorXd got = nearest_pool_distance(pool, q, sigma);
  REQUIRE(got.size() == N);
  for (int n = 0; n < N; ++n) {
    double best = std::numeric_limits<double>::infinity();
    for (int m = 0; m < M; ++m) {
      double s = 0;
      for (int j = 0; j < d; ++j) s += std::pow((q(n, j) - double(pool.phi[m * d + j])) / sigma(j), 2);
      best = std::min(best, std::sqrt(s / d));
    }
    // the search runs in float (the NN baseline's); the distance of its pick in double
    CHECK(got(n) == doctest::Approx(best).epsilon(1e-5));
  }
  // a query on a pool row is at distance 0
  Eigen::MatrixXd on(1, d);
  for (int j = 0; j < d; ++j) on(0, j) = pool.phi[5 * d + j];
  CHECK(nearest_pool_distance(pool, on, sigma)(0) < 1e-7);
  Eigen::VectorXd dist(4);
  dist << 0.1, 0.5, 0.51, 3.0;
  CHECK(coverage_share(dist, 0.5) == 0.5);
  CHECK(coverage_share(dist, 10) == 1.0);
  CHECK(std::isnan(coverage_share(Eigen::VectorXd(), 0.5)));
  CHECK_THROWS_WITH_AS(nearest_pool_distance(pool, Eigen::MatrixXd(2, d + 1), sigma), doctest::Contains("4 features"),
                       std::invalid_argument);
  RetrievalPool empty;
  empty.dim = d;
  CHECK_THROWS_WITH_AS(nearest_pool_distance(empty, q, sigma), doctest::Contains("empty"), std::invalid_argument);
}
