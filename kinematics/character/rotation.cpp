// Rotation utilities (see rotation.h for conventions).
#include "kinematics/character/rotation.h"

#include <cmath>

namespace mf::kin {

namespace {
constexpr double kPi = 3.14159265358979323846;

// Any unit vector orthogonal to the unit vector a.
Eigen::Vector3d any_orthogonal(const Eigen::Vector3d& a) {
  const Eigen::Vector3d trial = std::fabs(a.x()) < 0.9 ? Eigen::Vector3d::UnitX() : Eigen::Vector3d::UnitY();
  return (trial - a.dot(trial) * a).normalized();
}
}  // namespace

// six = [R(:,0) ; R(:,1)]
void rotation_to_6d(const Eigen::Quaterniond& q, double* six) {
  const Eigen::Matrix3d R = q.normalized().toRotationMatrix();
  for (int i = 0; i < 3; ++i) {
    six[i] = R(i, 0);
    six[3 + i] = R(i, 1);
  }
}

Vector6d rotation_to_6d(const Eigen::Quaterniond& q) {
  Vector6d v;
  rotation_to_6d(q, v.data());
  return v;
}

// R = [b1 b2 b1xb2], b1 = a1/|a1|, b2 = (a2 - (b1.a2) b1) / |.|
Eigen::Matrix3d matrix_from_6d(const double* six) {
  Eigen::Vector3d a1(six[0], six[1], six[2]);
  Eigen::Vector3d a2(six[3], six[4], six[5]);
  const double n1 = a1.norm();
  Eigen::Vector3d b1 = n1 > 1e-12 ? Eigen::Vector3d(a1 / n1) : Eigen::Vector3d::UnitX();
  Eigen::Vector3d u2 = a2 - b1.dot(a2) * b1;
  const double n2 = u2.norm();
  Eigen::Vector3d b2 = n2 > 1e-12 ? Eigen::Vector3d(u2 / n2) : any_orthogonal(b1);
  Eigen::Matrix3d R;
  R.col(0) = b1;
  R.col(1) = b2;
  R.col(2) = b1.cross(b2);
  return R;
}

Eigen::Quaterniond rotation_from_6d(const double* six) {
  Eigen::Quaterniond q(matrix_from_6d(six));
  q.normalize();
  if (q.w() < 0) q.coeffs() = -q.coeffs();
  return q;
}

// w = 2 atan2(|v|, qw) v/|v|, qw >= 0 (the shorter rotation)
Eigen::Vector3d so3_log(const Eigen::Quaterniond& q_in) {
  Eigen::Quaterniond q = q_in.normalized();
  if (q.w() < 0) q.coeffs() = -q.coeffs();
  const Eigen::Vector3d v = q.vec();
  const double s = v.norm();
  if (s < 1e-8) {
    // angle/s = 2 atan2(s, w)/s = (2/w)(1 - s^2/(3 w^2) + ...); the s^2 term is below 1e-16 here.
    return (2.0 / q.w()) * v;
  }
  const double angle = 2.0 * std::atan2(s, q.w());
  return (angle / s) * v;
}

Eigen::Vector3d so3_log(const Eigen::Matrix3d& R) {
  // Eigen's matrix->quaternion uses the largest of trace and diagonal (Shepperd), accurate at pi.
  return so3_log(Eigen::Quaterniond(R));
}

// q = (cos(t/2), sin(t/2) w/t), t = |w|
Eigen::Quaterniond so3_exp(const Eigen::Vector3d& w) {
  const double t = w.norm();
  double c, k;  // cos(t/2), sin(t/2)/t
  if (t < 1e-8) {
    c = 1.0 - t * t / 8.0;
    k = 0.5 - t * t / 48.0;
  } else {
    c = std::cos(0.5 * t);
    k = std::sin(0.5 * t) / t;
  }
  Eigen::Quaterniond q(c, k * w.x(), k * w.y(), k * w.z());
  q.normalize();
  return q;
}

double wrap_angle(double a) {
  a = std::fmod(a + kPi, 2.0 * kPi);
  if (a <= 0) a += 2.0 * kPi;
  return a - kPi;
}

double heading_yaw(const Eigen::Quaterniond& q) {
  const Eigen::Matrix3d R = q.normalized().toRotationMatrix();
  const Eigen::Vector3d f = R.col(0);
  if (f.x() * f.x() + f.y() * f.y() > 1e-12) return std::atan2(f.y(), f.x());
  const Eigen::Vector3d u = R.col(2);
  return f.z() < 0 ? std::atan2(u.y(), u.x()) : std::atan2(-u.y(), -u.x());
}

Eigen::Quaterniond yaw_rotation(double yaw) {
  return Eigen::Quaterniond(std::cos(0.5 * yaw), 0.0, 0.0, std::sin(0.5 * yaw));
}

// tilt = Rz(-yaw) q
Eigen::Quaterniond remove_heading(const Eigen::Quaterniond& q) {
  Eigen::Quaterniond t = yaw_rotation(-heading_yaw(q)) * q.normalized();
  t.normalize();
  return t;
}

// q(t) = q0 (q0^-1 q1)^t along the shorter arc
Eigen::Quaterniond slerp(const Eigen::Quaterniond& q0_in, const Eigen::Quaterniond& q1_in, double t) {
  const Eigen::Quaterniond q0 = q0_in.normalized();
  Eigen::Quaterniond q1 = q1_in.normalized();
  double d = q0.dot(q1);
  if (d < 0) {
    q1.coeffs() = -q1.coeffs();
    d = -d;
  }
  Eigen::Quaterniond r;
  if (d > 1.0 - 1e-12) {  // within ~1e-6 rad: nlerp is exact to rounding
    r.coeffs() = (1.0 - t) * q0.coeffs() + t * q1.coeffs();
  } else {
    const double theta = std::acos(std::min(1.0, d));
    const double s = std::sin(theta);
    r.coeffs() = (std::sin((1.0 - t) * theta) / s) * q0.coeffs() + (std::sin(t * theta) / s) * q1.coeffs();
  }
  r.normalize();
  return r;
}

Eigen::Quaterniond euler_to_quaternion(const double angles[3], const int order[3]) {
  Eigen::Quaterniond q = Eigen::Quaterniond::Identity();
  for (int i = 0; i < 3; ++i) q = q * Eigen::Quaterniond(Eigen::AngleAxisd(angles[i], Eigen::Vector3d::Unit(order[i])));
  q.normalize();
  return q;
}

// For R = R_i(a) R_j(b) R_k(c) with s = +1 for cyclic (i,j,k) and -1 otherwise:
//   b = asin(s R(i,k)), a = atan2(-s R(j,k), R(k,k)), c = atan2(-s R(i,j), R(i,i)).
void quaternion_to_euler(const Eigen::Quaterniond& q, const int order[3], double angles[3]) {
  const int i = order[0], j = order[1], k = order[2];
  const double s = ((j - i + 3) % 3 == 1) ? 1.0 : -1.0;
  const Eigen::Matrix3d R = q.normalized().toRotationMatrix();
  const double sb = std::max(-1.0, std::min(1.0, s * R(i, k)));
  if (std::fabs(sb) < 1.0 - 1e-12) {
    angles[1] = std::asin(sb);
    angles[0] = std::atan2(-s * R(j, k), R(k, k));
    angles[2] = std::atan2(-s * R(i, j), R(i, i));
  } else {
    // Gimbal lock: only a +- c is defined; take c = 0, so R e_j = R_i(a) e_j = cos a e_j + s sin a e_k.
    angles[1] = sb > 0 ? 0.5 * kPi : -0.5 * kPi;
    angles[2] = 0.0;
    angles[0] = std::atan2(s * R(k, j), R(j, j));
  }
}

}  // namespace mf::kin
