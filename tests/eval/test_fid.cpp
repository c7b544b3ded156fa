// FID: the Frechet distance of Gaussians, its Eigen matrix square root, and the sample version.
#include <doctest/doctest.h>

#include <Eigen/Cholesky>
#include <Eigen/Geometry>
#include <cmath>

#include "core/rng.h"
#include "eval/fid.h"

using namespace mf;
using namespace mf::eval;

namespace {

// N samples of N(mean, cov) from a seeded stream.
Eigen::MatrixXd draw(const Eigen::VectorXd& mean, const Eigen::MatrixXd& cov, int n, uint64_t seed) {
  const Eigen::MatrixXd L = cov.llt().matrixL();
  Rng rng(seed);
  Eigen::MatrixXd x(n, mean.size());
  for (int i = 0; i < n; ++i) {
    Eigen::VectorXd z(mean.size());
    for (Eigen::Index j = 0; j < z.size(); ++j) z(j) = rng.normal();
    x.row(i) = (mean + L * z).transpose();
  }
  return x;
}

GaussianStats stats(const Eigen::VectorXd& m, const Eigen::MatrixXd& c) {
  GaussianStats g;
  g.mean = m;
  g.cov = c;
  g.count = 1;
  return g;
}

// 2 x 2 closed form: for a 2 x 2 PSD M, tr sqrt(M) = sqrt(tr M + 2 sqrt(det M)), and with
// M = A^{1/2} B A^{1/2}: tr M = tr(AB), det M = det A det B. No eigen-decomposition involved.
double frechet_2x2(const Eigen::Vector2d& ma, const Eigen::Matrix2d& A, const Eigen::Vector2d& mb, const Eigen::Matrix2d& B) {
  const double tr_sqrt = std::sqrt((A * B).trace() + 2.0 * std::sqrt(A.determinant() * B.determinant()));
  return (ma - mb).squaredNorm() + A.trace() + B.trace() - 2.0 * tr_sqrt;
}

}  // namespace

TEST_CASE("fid: identical sets give 0") {
  Eigen::MatrixXd c(3, 3);
  c << 2.0, 0.3, -0.4, 0.3, 1.0, 0.2, -0.4, 0.2, 0.5;
  const Eigen::MatrixXd x = draw(Eigen::Vector3d(1, -2, 0.5), c, 500, 3);
  CHECK(fid(x, x) < 1e-9);
  // and a shifted copy gives exactly the squared shift
  Eigen::MatrixXd y = x;
  y.col(1).array() += 0.7;
  CHECK(fid(x, y) == doctest::Approx(0.49).epsilon(1e-9));
}

TEST_CASE("fid: non-commuting 2x2 covariances match the closed form") {
  Eigen::Matrix2d A, B;
  A << 2.0, 0.9, 0.9, 1.0;   // correlated
  B << 0.5, -0.3, -0.3, 1.5;  // correlated the other way: AB != BA
  REQUIRE((A * B - B * A).norm() > 0.1);
  const Eigen::Vector2d ma(0.0, 1.0), mb(1.5, -0.5);
  const double expected = frechet_2x2(ma, A, mb, B);
  CHECK(frechet_distance(stats(ma, A), stats(mb, B)) == doctest::Approx(expected).epsilon(1e-10));
  // symmetric in its arguments
  CHECK(frechet_distance(stats(mb, B), stats(ma, A)) == doctest::Approx(expected).epsilon(1e-10));
}

TEST_CASE("fid: rotated diagonal covariances give sum (sqrt a - sqrt b)^2") {
  const Eigen::Matrix3d R = Eigen::AngleAxisd(0.7, Eigen::Vector3d(1, 2, -1).normalized()).toRotationMatrix();
  const Eigen::Vector3d a(4.0, 1.0, 0.25), b(1.0, 9.0, 0.25);
  const Eigen::Matrix3d A = R * a.asDiagonal() * R.transpose(), B = R * b.asDiagonal() * R.transpose();
  const double expected = 1.0 + (a.cwiseSqrt() - b.cwiseSqrt()).squaredNorm();  // means differ by a unit vector
  CHECK(frechet_distance(stats(Eigen::Vector3d(0, 0, 1), A), stats(Eigen::Vector3d::Zero(), B)) ==
        doctest::Approx(expected).epsilon(1e-10));
}

TEST_CASE("fid: sqrtm_psd squares back and clamps rounding negatives") {
  Rng rng(11);
  Eigen::MatrixXd g(5, 5);
  for (int i = 0; i < 25; ++i) g.data()[i] = rng.normal();
  const Eigen::MatrixXd s = g * g.transpose() + 0.1 * Eigen::MatrixXd::Identity(5, 5);
  const Eigen::MatrixXd r = sqrtm_psd(s);
  CHECK((r * r - s).norm() < 1e-10 * s.norm());
  CHECK((r - r.transpose()).norm() < 1e-12);
  // rank-deficient: still a real root
  Eigen::MatrixXd low = g.leftCols(2) * g.leftCols(2).transpose();
  const Eigen::MatrixXd rl = sqrtm_psd(low);
  CHECK(rl.allFinite());
  CHECK((rl * rl - low).norm() < 1e-7 * low.norm());
}

TEST_CASE("fid: samples of two Gaussians approach the closed form") {
  Eigen::Matrix2d A, B;
  A << 1.0, 0.6, 0.6, 0.8;
  B << 2.0, -0.5, -0.5, 0.6;
  const Eigen::Vector2d ma(0.5, 0.0), mb(-0.5, 1.0);
  const double expected = frechet_2x2(ma, A, mb, B);
  const double got = fid(draw(ma, A, 40000, 1), draw(mb, B, 40000, 2));
  CHECK(got == doctest::Approx(expected).epsilon(0.03));
  CHECK_THROWS_AS(gaussian_stats(Eigen::MatrixXd(1, 2)), std::invalid_argument);
  CHECK_THROWS_AS(frechet_distance(stats(ma, A), stats(Eigen::Vector3d::Zero(), Eigen::Matrix3d::Identity())),
                  std::invalid_argument);
}
