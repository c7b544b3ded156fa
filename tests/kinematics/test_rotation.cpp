// Rotation utilities: 6-D representation both ways, SO(3) log/exp near 0 and near pi, heading,
// slerp, Euler angles in every Tait-Bryan order.
#include <doctest/doctest.h>

#include <cmath>

#include "core/rng.h"
#include "kinematics/character/rotation.h"

using namespace mf::kin;

namespace {
constexpr double kPi = 3.14159265358979323846;

Eigen::Quaterniond random_rotation(mf::Rng& rng) {
  Eigen::Quaterniond q(rng.normal(), rng.normal(), rng.normal(), rng.normal());
  q.normalize();
  return q;
}
// Angle between two rotations (rad).
double rotation_distance(const Eigen::Quaterniond& a, const Eigen::Quaterniond& b) {
  return 2.0 * std::acos(std::min(1.0, std::fabs(a.normalized().dot(b.normalized()))));
}
}  // namespace

TEST_CASE("6-D rotation: to and from give the same rotation and Gram-Schmidt repairs a skewed frame") {
  mf::Rng rng(11);
  for (int i = 0; i < 200; ++i) {
    const Eigen::Quaterniond q = random_rotation(rng);
    const Vector6d six = rotation_to_6d(q);
    const Eigen::Matrix3d R = q.toRotationMatrix();
    CHECK(six.head<3>().isApprox(R.col(0), 1e-14));
    CHECK(six.tail<3>().isApprox(R.col(1), 1e-14));
    CHECK(rotation_distance(rotation_from_6d(six.data()), q) < 1e-7);  // acos near 1 limits this
    CHECK((matrix_from_6d(six.data()) - R).norm() < 1e-12);
  }
  // Scaled and skewed columns: b1 keeps a1's direction, b2 lies in span(a1, a2).
  const double six[6] = {2.0, 0.0, 0.0, 0.7, 3.0, 0.0};
  const Eigen::Matrix3d R = matrix_from_6d(six);
  CHECK((R - Eigen::Matrix3d::Identity()).norm() < 1e-14);
  // Degenerate input stays a rotation (no NaN).
  const double zero[6] = {0, 0, 0, 0, 0, 0};
  const Eigen::Matrix3d Z = matrix_from_6d(zero);
  CHECK((Z.transpose() * Z - Eigen::Matrix3d::Identity()).norm() < 1e-12);
  CHECK(Z.determinant() == doctest::Approx(1.0));
  const double parallel[6] = {0, 0, 1, 0, 0, 5};
  const Eigen::Matrix3d P = matrix_from_6d(parallel);
  CHECK((P.transpose() * P - Eigen::Matrix3d::Identity()).norm() < 1e-12);
}

TEST_CASE("SO(3) log/exp: inverse of each other, accurate near 0 and near pi") {
  mf::Rng rng(5);
  // Generic rotation vectors with angle in (0, pi).
  for (int i = 0; i < 200; ++i) {
    Eigen::Vector3d axis(rng.normal(), rng.normal(), rng.normal());
    axis.normalize();
    const double angle = 0.01 + (kPi - 0.02) * rng.uniform_double();
    const Eigen::Vector3d w = angle * axis;
    CHECK((so3_log(so3_exp(w)) - w).norm() < 1e-12);
    CHECK((so3_log(so3_exp(w).toRotationMatrix()) - w).norm() < 1e-10);
    const Eigen::Quaterniond ref(Eigen::AngleAxisd(angle, axis));
    CHECK(rotation_distance(so3_exp(w), ref) < 1e-7);
  }
  // Near 0: tiny angles keep full relative precision.
  for (double angle : {1e-3, 1e-6, 1e-9, 1e-12, 1e-15}) {
    const Eigen::Vector3d axis = Eigen::Vector3d(1, -2, 0.5).normalized();
    const Eigen::Quaterniond q(Eigen::AngleAxisd(angle, axis));
    const Eigen::Vector3d w = so3_log(q);
    CHECK((w - angle * axis).norm() <= 1e-12 * angle);
    const Eigen::Quaterniond back = so3_exp(angle * axis);
    CHECK((back.vec() - q.vec()).norm() <= 1e-12 * angle);
    CHECK(std::fabs(back.w() - q.w()) < 1e-15);
  }
  CHECK(so3_log(Eigen::Quaterniond::Identity()).norm() == 0.0);
  // Near pi: the angle is pi - d, also from the matrix (trace ~ -1).
  for (double d : {1e-2, 1e-5, 1e-8, 0.0}) {
    const Eigen::Vector3d axis = Eigen::Vector3d(0.3, 0.9, -0.3).normalized();
    const double angle = kPi - d;
    const Eigen::Quaterniond q(Eigen::AngleAxisd(angle, axis));
    const Eigen::Vector3d wq = so3_log(q);
    const Eigen::Vector3d wm = so3_log(q.toRotationMatrix());
    CHECK(std::fabs(wq.norm() - angle) < 1e-12);
    CHECK(std::fabs(wm.norm() - angle) < 1e-7);
    // At pi the axis sign is arbitrary (w and -w are the same rotation).
    CHECK(std::min((wq - angle * axis).norm(), (wq + angle * axis).norm()) < 1e-9);
    CHECK(std::min((wm - angle * axis).norm(), (wm + angle * axis).norm()) < 1e-7);
  }
  // The log picks the shorter rotation: 1.5 pi about z is -0.5 pi about z.
  const Eigen::Vector3d w = so3_log(Eigen::Quaterniond(Eigen::AngleAxisd(1.5 * kPi, Eigen::Vector3d::UnitZ())));
  CHECK((w - Eigen::Vector3d(0, 0, -0.5 * kPi)).norm() < 1e-12);
}

TEST_CASE("heading: yaw of the forward axis, remove_heading leaves the tilt") {
  for (double yaw : {-3.0, -1.2, 0.0, 0.4, 2.9}) {
    for (double pitch : {-0.6, 0.0, 0.3}) {
      const Eigen::Quaterniond tilt(Eigen::AngleAxisd(pitch, Eigen::Vector3d::UnitY()) *
                                    Eigen::AngleAxisd(0.2, Eigen::Vector3d::UnitX()));
      const Eigen::Quaterniond q = yaw_rotation(yaw) * tilt;
      CHECK(heading_yaw(q) == doctest::Approx(yaw).epsilon(1e-12));
      const Eigen::Quaterniond t = remove_heading(q);
      const Eigen::Vector3d f = t.toRotationMatrix().col(0);
      CHECK(std::fabs(f.y()) < 1e-12);
      CHECK(f.x() > 0);
      CHECK(rotation_distance(yaw_rotation(heading_yaw(q)) * t, q) < 1e-7);
    }
  }
  // Forward axis vertical (leaning forward by 90 deg): the up axis gives the heading.
  const Eigen::Quaterniond down = yaw_rotation(0.7) * Eigen::Quaterniond(Eigen::AngleAxisd(kPi / 2, Eigen::Vector3d::UnitY()));
  CHECK(heading_yaw(down) == doctest::Approx(0.7).epsilon(1e-9));
  const Eigen::Quaterniond back = yaw_rotation(0.7) * Eigen::Quaterniond(Eigen::AngleAxisd(-kPi / 2, Eigen::Vector3d::UnitY()));
  CHECK(heading_yaw(back) == doctest::Approx(0.7).epsilon(1e-9));
  CHECK(wrap_angle(3 * kPi) == doctest::Approx(kPi));
  CHECK(wrap_angle(-kPi) == doctest::Approx(kPi));
  CHECK(wrap_angle(-0.5) == doctest::Approx(-0.5));
  CHECK(wrap_angle(2 * kPi + 0.25) == doctest::Approx(0.25));
}

TEST_CASE("slerp: endpoints, constant angular speed, shorter arc") {
  const Eigen::Quaterniond a(Eigen::AngleAxisd(0.2, Eigen::Vector3d(1, 1, 0).normalized()));
  const Eigen::Quaterniond b(Eigen::AngleAxisd(1.7, Eigen::Vector3d(0, 1, 1).normalized()));
  CHECK(rotation_distance(slerp(a, b, 0.0), a) < 1e-7);
  CHECK(rotation_distance(slerp(a, b, 1.0), b) < 1e-7);
  const double total = rotation_distance(a, b);
  for (double t : {0.1, 0.25, 0.5, 0.9}) {
    const Eigen::Quaterniond m = slerp(a, b, t);
    CHECK(rotation_distance(a, m) == doctest::Approx(t * total).epsilon(1e-9));
    CHECK(rotation_distance(m, b) == doctest::Approx((1 - t) * total).epsilon(1e-9));
  }
  // b and -b are the same rotation: slerp takes the short way either way.
  Eigen::Quaterniond nb = b;
  nb.coeffs() = -nb.coeffs();
  CHECK(rotation_distance(slerp(a, nb, 0.5), slerp(a, b, 0.5)) < 1e-7);
  // Nearly equal inputs (nlerp branch) stay unit and between them.
  const Eigen::Quaterniond c(Eigen::AngleAxisd(0.2 + 1e-9, Eigen::Vector3d(1, 1, 0).normalized()));
  const Eigen::Quaterniond m = slerp(a, c, 0.5);
  CHECK(std::fabs(m.norm() - 1.0) < 1e-15);
  CHECK(rotation_distance(m, a) < 1e-7);
}

TEST_CASE("Euler angles: every Tait-Bryan order round-trips, gimbal lock keeps the rotation") {
  const int orders[6][3] = {{0, 1, 2}, {0, 2, 1}, {1, 0, 2}, {1, 2, 0}, {2, 0, 1}, {2, 1, 0}};
  mf::Rng rng(3);
  for (const auto& order : orders) {
    for (int i = 0; i < 50; ++i) {
      const double angles[3] = {(2 * rng.uniform_double() - 1) * 3.0, (2 * rng.uniform_double() - 1) * 1.5,
                                (2 * rng.uniform_double() - 1) * 3.0};
      const Eigen::Quaterniond q = euler_to_quaternion(angles, order);
      // Matches the explicit product R_o0 R_o1 R_o2.
      const Eigen::Matrix3d R = (Eigen::AngleAxisd(angles[0], Eigen::Vector3d::Unit(order[0])) *
                                 Eigen::AngleAxisd(angles[1], Eigen::Vector3d::Unit(order[1])) *
                                 Eigen::AngleAxisd(angles[2], Eigen::Vector3d::Unit(order[2])))
                                    .toRotationMatrix();
      CHECK((q.toRotationMatrix() - R).norm() < 1e-12);
      double back[3];
      quaternion_to_euler(q, order, back);
      for (int k = 0; k < 3; ++k) CHECK(back[k] == doctest::Approx(angles[k]).epsilon(1e-9));
    }
    // Gimbal lock: middle angle +-90 deg.
    for (double mid : {kPi / 2, -kPi / 2}) {
      const double angles[3] = {0.4, mid, -0.9};
      const Eigen::Quaterniond q = euler_to_quaternion(angles, order);
      double back[3];
      quaternion_to_euler(q, order, back);
      CHECK(rotation_distance(euler_to_quaternion(back, order), q) < 1e-6);
      CHECK(back[2] == 0.0);
    }
  }
}
