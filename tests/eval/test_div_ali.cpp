// DIV (seeded random pairs) and ALI (1 / (1 + normalised squared error)).
#include <doctest/doctest.h>

#include <cmath>

#include "core/rng.h"
#include "eval/alignment.h"
#include "eval/diversity.h"

using namespace mf;
using namespace mf::eval;

namespace {
Eigen::MatrixXd noise(int n, int d, uint64_t seed) {
  Rng rng(seed);
  Eigen::MatrixXd x(n, d);
  for (int i = 0; i < n * d; ++i) x.data()[i] = rng.normal();
  return x;
}
}  // namespace

TEST_CASE("div: seeded and reproducible") {
  const Eigen::MatrixXd x = noise(200, 6, 5);
  const double a = diversity(x, 300, 7), b = diversity(x, 300, 7), c = diversity(x, 300, 8);
  CHECK(a == b);
  CHECK(a != c);
  // mean distance of two independent N(0, I_6) points is about sqrt(2) * E|N(0, I_6)| ~ 3.3
  CHECK(a > 2.5);
  CHECK(a < 4.0);
  CHECK(diversity(2.0 * x, 300, 7) == doctest::Approx(2.0 * a).epsilon(1e-12));
}

TEST_CASE("div: two points give their distance and one point gives NaN") {
  Eigen::MatrixXd two(2, 3);
  two << 0, 0, 0, 3, 4, 0;
  CHECK(diversity(two, 50, 1) == doctest::Approx(5.0));
  CHECK(std::isnan(diversity(Eigen::MatrixXd(1, 3), 50, 1)));
  CHECK_THROWS_AS(diversity(two, 0, 1), std::invalid_argument);
}

TEST_CASE("ali: 1 for identical features and decreasing with the error") {
  const Eigen::MatrixXd phi = noise(100, 3, 9);
  const Eigen::RowVectorXd sigma = alignment_scale(phi);
  CHECK(alignment(phi, phi, sigma) == 1.0);
  const Eigen::MatrixXd dir = noise(100, 3, 10);
  double last = 1.0;
  for (double e : {0.05, 0.2, 0.5, 1.0, 3.0}) {
    const double ali = alignment(phi, phi + e * dir, sigma);
    CHECK(ali < last);
    CHECK(ali > 0.0);
    last = ali;
  }
  // an error of one source standard deviation in every feature gives exactly 0.5
  Eigen::MatrixXd off = phi;
  off.rowwise() += sigma;
  CHECK(alignment(phi, off, sigma) == doctest::Approx(0.5).epsilon(1e-12));
  const Eigen::RowVectorXd fe = alignment_feature_error(phi, off, sigma);
  for (int j = 0; j < 3; ++j) CHECK(fe(j) == doctest::Approx(1.0).epsilon(1e-12));
  // null condition: no features, undefined
  CHECK(std::isnan(alignment(Eigen::MatrixXd(4, 0), Eigen::MatrixXd(4, 0), Eigen::RowVectorXd(0))));
  CHECK_THROWS_AS(alignment(phi, phi.leftCols(2), sigma), std::invalid_argument);
}

TEST_CASE("ali: the scale floors a constant feature") {
  Eigen::MatrixXd phi = noise(50, 2, 3);
  phi.col(1).setConstant(2.0);
  const Eigen::RowVectorXd s = alignment_scale(phi);
  CHECK(s(0) > 0.5);
  CHECK(s(1) == doctest::Approx(0.05 * s(0)));  // 0.1 x the mean of (sd_0, 0)
  // a constant large-valued feature on its own: the relative floor
  const Eigen::MatrixXd c = Eigen::MatrixXd::Constant(10, 1, 300.0);
  CHECK(alignment_scale(c)(0) == doctest::Approx(0.3));
}

TEST_CASE("speed agreement: means, ratio and Pearson correlation over windows") {
  Eigen::VectorXd src(4), out(4);
  src << 0.0, 1.0, 2.0, 3.0;
  out << 0.5, 1.0, 1.5, 2.0;  // half the speed plus 0.5: perfectly correlated
  const SpeedAgreement a = speed_agreement(src, out);
  CHECK(a.source == doctest::Approx(1.5));
  CHECK(a.output == doctest::Approx(1.25));
  CHECK(a.ratio == doctest::Approx(1.25 / 1.5));
  CHECK(a.correlation == doctest::Approx(1.0));
  Eigen::VectorXd flipped(4);
  flipped << 3.0, 2.0, 1.0, 0.0;
  CHECK(speed_agreement(src, flipped).correlation == doctest::Approx(-1.0));
  Eigen::VectorXd still = Eigen::VectorXd::Constant(4, 0.2);  // the target's mean speed for every window
  const SpeedAgreement s = speed_agreement(src, still);
  CHECK(s.ratio == doctest::Approx(0.2 / 1.5));
  CHECK(std::isnan(s.correlation));  // no variance: undefined, not 0
  CHECK_THROWS_AS(speed_agreement(src, Eigen::VectorXd::Zero(3)), std::invalid_argument);
}
