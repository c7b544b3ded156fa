// Rotation utilities for kinematics (double precision, Eigen; quaternions are unit, w first in
// every flat array we write): the 6-D rotation representation of Zhou et al. (CVPR 2019),
// SO(3) log/exp maps robust near 0 and near pi, heading (yaw about world Z) extraction, slerp,
// and Euler angles in any Tait-Bryan order (BVH channels).
//
// Not here: batched/differentiable rotation math on tensors (kinematics/character/conditions.cpp builds
// what the differentiable conditions need from core ops).
#pragma once
#include <Eigen/Core>
#include <Eigen/Geometry>

namespace mf::kin {

using Vector6d = Eigen::Matrix<double, 6, 1>;

// 6-D representation: the first two columns of R stacked, [R(:,0) ; R(:,1)] (Zhou et al. eq. 14).
Vector6d rotation_to_6d(const Eigen::Quaterniond& q);
void rotation_to_6d(const Eigen::Quaterniond& q, double* six);  // six: [6]
// Inverse by Gram-Schmidt (Zhou et al. eq. 15): b1 = a1/|a1|, b2 = normalize(a2 - (b1.a2) b1),
// b3 = b1 x b2. Degenerate input (|a1| or the orthogonal part of a2 ~ 0) falls back to a
// completed frame instead of producing NaN.
Eigen::Matrix3d matrix_from_6d(const double* six);
Eigen::Quaterniond rotation_from_6d(const double* six);

// log: unit quaternion -> rotation vector w = angle * axis with angle in [0, pi]. Uses
// angle = 2 atan2(|v|, |w|) (accurate at both ends) and the series 2 v / w near 0.
Eigen::Vector3d so3_log(const Eigen::Quaterniond& q);
Eigen::Vector3d so3_log(const Eigen::Matrix3d& R);  // via a trace-safe matrix->quaternion conversion
// exp: rotation vector -> unit quaternion (cos(t/2), sin(t/2) w/t), series near t = 0.
Eigen::Quaterniond so3_exp(const Eigen::Vector3d& w);

// Wraps an angle to (-pi, pi].
double wrap_angle(double a);

// Heading: the yaw about world Z of the rotated forward axis, atan2((R e_x).y, (R e_x).x).
// When the forward axis is (nearly) vertical the rotated up axis u = R e_z is used instead:
// atan2(u.y, u.x) when leaning forward (forward axis down), atan2(-u.y, -u.x) when leaning back.
double heading_yaw(const Eigen::Quaterniond& q);
Eigen::Quaterniond yaw_rotation(double yaw);  // Rz(yaw)
// q = Rz(heading_yaw(q)) * tilt: the rotation with its heading removed.
Eigen::Quaterniond remove_heading(const Eigen::Quaterniond& q);

// Spherical interpolation along the shorter arc; t in [0, 1]. Falls back to normalised linear
// interpolation when the two are within 1e-6 rad.
Eigen::Quaterniond slerp(const Eigen::Quaterniond& q0, const Eigen::Quaterniond& q1, double t);

// Euler angles for axes order[0], order[1], order[2] (each 0 = X, 1 = Y, 2 = Z, all distinct):
// R = R_order0(a0) * R_order1(a1) * R_order2(a2) (BVH: channels listed left to right, applied to
// column vectors in the joint's frame). Angles in radians.
Eigen::Quaterniond euler_to_quaternion(const double angles[3], const int order[3]);
// The inverse, with the middle angle in [-pi/2, pi/2]; at gimbal lock a2 = 0.
void quaternion_to_euler(const Eigen::Quaterniond& q, const int order[3], double angles[3]);

}  // namespace mf::kin
