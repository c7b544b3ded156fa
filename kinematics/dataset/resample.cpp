// Motion resampling (see resample.h).
#include "kinematics/dataset/resample.h"

#include <cmath>
#include <stdexcept>
#include <string>

#include "kinematics/character/rotation.h"

namespace mf::kin {

// p = (1 - alpha) a + alpha b; q = slerp(a, b, alpha)
Pose interpolate_pose(const Character& c, const Pose& a, const Pose& b, double alpha) {
  const int n = c.num_joint_values();
  if (static_cast<int>(a.joint_values.size()) != n || static_cast<int>(b.joint_values.size()) != n)
    throw std::invalid_argument("interpolate_pose(" + c.name() + "): poses must have " + std::to_string(n) +
                                " joint values");
  Pose p;
  p.root_position = (1.0 - alpha) * a.root_position + alpha * b.root_position;
  p.root_rotation = slerp(a.root_rotation, b.root_rotation, alpha);
  p.joint_values.resize(static_cast<size_t>(n));
  for (const JointInfo& j : c.joints()) {
    const int o = j.value_offset;
    if (j.kind == JointKind::Ball) {
      const Eigen::Quaterniond qa(a.joint_values[o], a.joint_values[o + 1], a.joint_values[o + 2], a.joint_values[o + 3]);
      const Eigen::Quaterniond qb(b.joint_values[o], b.joint_values[o + 1], b.joint_values[o + 2], b.joint_values[o + 3]);
      const Eigen::Quaterniond q = slerp(qa, qb, alpha);
      p.joint_values[o] = q.w();
      p.joint_values[o + 1] = q.x();
      p.joint_values[o + 2] = q.y();
      p.joint_values[o + 3] = q.z();
    } else {
      p.joint_values[o] = (1.0 - alpha) * a.joint_values[o] + alpha * b.joint_values[o];
    }
  }
  return p;
}

Motion resample_motion(const Character& c, const Motion& m, double target_fps) {
  if (!(target_fps > 0) || !(m.fps > 0))
    throw std::invalid_argument("resample_motion(" + c.name() + "): fps must be positive (motion " + std::to_string(m.fps) +
                                ", target " + std::to_string(target_fps) + ")");
  Motion out;
  out.fps = target_fps;
  if (m.frames.empty()) return out;
  const int last = static_cast<int>(m.frames.size()) - 1;
  // Frames at k / target_fps for k / target_fps <= duration (1e-6 frame of slack for rounding).
  const int n = static_cast<int>(std::floor(m.duration() * target_fps + 1e-6)) + 1;
  out.frames.reserve(static_cast<size_t>(n));
  for (int k = 0; k < n; ++k) {
    const double src = k * m.fps / target_fps;  // position in input frames
    int i = static_cast<int>(std::floor(src));
    double alpha = src - i;
    if (i >= last) {
      i = last;
      alpha = 0;
    }
    if (alpha < 1e-9) {
      out.frames.push_back(m.frames[i]);
    } else {
      out.frames.push_back(interpolate_pose(c, m.frames[i], m.frames[i + 1], alpha));
    }
  }
  return out;
}

}  // namespace mf::kin
