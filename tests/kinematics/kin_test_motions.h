// Synthetic motions for the kinematics tests that work on any Character (BVH skeletons with
// ball joints, MJCF robots with hinges, slides and balls): a root that walks and turns at known
// rates while bobbing and tilting, and every joint swinging smoothly inside its limits.
// Header-only; used by the kinematics tests and by the flow tests (straight_walk).
#pragma once
#include <Eigen/Geometry>
#include <cmath>

#include "kinematics/character/character.h"
#include "kinematics/character/rotation.h"

namespace mf::kin::test_motions {

// The rest pose walking straight along +x at 1.2 m/s, 0.5 m to the left of the origin, 30 fps.
inline Motion straight_walk(const Character& c, int frames) {
  Motion m;
  m.fps = 30;
  for (int f = 0; f < frames; ++f) {
    Pose p = c.rest_pose();
    p.root_position.x() += 1.2 * f / 30.0;
    p.root_position.y() += 0.5;
    m.frames.push_back(p);
  }
  return m;
}

struct RobotWalkOptions {
  double speed = 0.8;     // m/s along the heading
  double side = 0.1;      // m/s to the left
  double yaw_rate = 0.6;  // rad/s
  double yaw0 = 0.4;      // rad, heading at frame 0
  double bob = 0.02;      // m, root height oscillation amplitude
  double tilt = 0.1;      // rad, root tilt oscillation amplitude
  double swing = 0.4;     // joint swing: rad for ball joints, fraction of the half-range for limited hinges/slides
};

// The root follows p_{t+1} = p_t + Rz(yaw_t) (speed, side, 0) / fps, yaw_{t+1} = yaw_t + yaw_rate / fps,
// starting from the rest pose's height. Joint j swings as sin(2 time + 0.7 j): a ball joint about
// its own axis from the rest rotation; a limited hinge/slide about the middle of its range, an
// unlimited one about its rest value.
inline Motion robot_walk(const Character& c, int frames, double fps, const RobotWalkOptions& o = {}) {
  Motion m;
  m.fps = fps;
  Eigen::Vector3d p(0.2, -0.3, 0);
  double yaw = o.yaw0;
  const Pose rest = c.rest_pose();
  for (int t = 0; t < frames; ++t) {
    Pose pose = rest;
    const double time = t / fps;
    pose.root_position = Eigen::Vector3d(p.x(), p.y(), rest.root_position.z() + o.bob * std::sin(5.0 * time));
    const Eigen::Quaterniond tilt(Eigen::AngleAxisd(o.tilt * std::sin(3.0 * time), Eigen::Vector3d(0.3, 1, 0).normalized()));
    pose.root_rotation = yaw_rotation(yaw) * tilt * c.root_reference().conjugate();
    for (size_t j = 0; j < c.joints().size(); ++j) {
      const JointInfo& ji = c.joints()[j];
      const double s = std::sin(2.0 * time + 0.7 * static_cast<double>(j));
      double* v = pose.joint_values.data() + ji.value_offset;
      if (ji.kind == JointKind::Ball) {
        const Eigen::Vector3d axis = Eigen::Vector3d(std::sin(1.0 + j), std::cos(2.0 * j), 0.5).normalized();
        const Eigen::Quaterniond r(v[0], v[1], v[2], v[3]);
        const Eigen::Quaterniond q = (r * Eigen::Quaterniond(Eigen::AngleAxisd(o.swing * s, axis))).normalized();
        v[0] = q.w(), v[1] = q.x(), v[2] = q.y(), v[3] = q.z();
      } else if (ji.limited) {
        v[0] = 0.5 * (ji.lower + ji.upper) + o.swing * 0.5 * (ji.upper - ji.lower) * s;
      } else {
        v[0] += o.swing * s;
      }
    }
    m.frames.push_back(pose);
    p += yaw_rotation(yaw) * Eigen::Vector3d(o.speed / fps, o.side / fps, 0);
    yaw += o.yaw_rate / fps;
  }
  return m;
}

}  // namespace mf::kin::test_motions
