// NAT (see naturalness.h).
#include "eval/naturalness.h"

#include <algorithm>
#include <cmath>
#include <limits>
#include <stdexcept>
#include <string>

namespace mf::eval {

void NaturalnessReport::add(const NaturalnessReport& o) {
  flags.insert(flags.end(), o.flags.begin(), o.flags.end());
  jerk_per_frame.insert(jerk_per_frame.end(), o.jerk_per_frame.begin(), o.jerk_per_frame.end());
  jerk_per_frame_distal.insert(jerk_per_frame_distal.end(), o.jerk_per_frame_distal.begin(), o.jerk_per_frame_distal.end());
  jerk_per_frame_proximal.insert(jerk_per_frame_proximal.end(), o.jerk_per_frame_proximal.begin(),
                                 o.jerk_per_frame_proximal.end());
  frames += o.frames;
  unnatural += o.unnatural;
  slide += o.slide;
  penetration += o.penetration;
  jerk += o.jerk;
  joint_limit += o.joint_limit;
}

std::vector<uint8_t> distal_bodies(const kin::Character& character) {
  std::vector<uint8_t> d(static_cast<size_t>(character.num_bodies()), 0);
  for (const kin::EndEffector& e : character.end_effectors())
    if (e.body >= 0 && e.body < character.num_bodies()) d[e.body] = 1;
  for (int f : character.foot_bodies()) d[f] = 1;
  return d;
}

std::vector<double> ground_clearances(const kin::Character& character, const kin::Pose& standing) {
  kin::BodyFrames f;
  character.forward_kinematics(standing, f);
  std::vector<double> c(static_cast<size_t>(character.num_bodies()), 0.0);
  const std::vector<int>& feet = character.foot_bodies();
  if (feet.empty()) return c;
  double lowest = f.position[feet[0]].z();
  for (int b : feet) lowest = std::min(lowest, f.position[b].z());
  for (int b : feet) c[b] = f.position[b].z() - lowest;
  return c;
}

NaturalnessReport naturalness(const kin::Character& character, const kin::Motion& motion,
                              const std::vector<double>& clearance, const NaturalnessThresholds& th) {
  const int T = static_cast<int>(motion.frames.size()), B = character.num_bodies();
  if (int(clearance.size()) != B)
    throw std::invalid_argument("naturalness: " + std::to_string(clearance.size()) + " clearances for " +
                                std::to_string(B) + " bodies of " + character.name());
  if (!(motion.fps > 0)) throw std::invalid_argument("naturalness: fps must be > 0");
  NaturalnessReport r;
  r.frames = T;
  r.flags.assign(static_cast<size_t>(T), 0);
  if (T == 0) return r;
  // world body positions [T][B]
  const std::vector<Eigen::Vector3d> x = kin::body_positions(character, motion);
  auto at = [&](int t, int b) -> const Eigen::Vector3d& { return x[size_t(t) * B + b]; };
  const double fps = motion.fps;
  // foot slide
  for (int f : character.foot_bodies()) {
    double planted = at(0, f).z();
    for (int t = 1; t < T; ++t) planted = std::min(planted, at(t, f).z());
    const double top = planted + th.contact_height;
    for (int t = 1; t + 1 < T; ++t) {
      if (at(t - 1, f).z() > top || at(t, f).z() > top || at(t + 1, f).z() > top) continue;
      const double before = (at(t, f) - at(t - 1, f)).head<2>().norm() * fps;
      const double after = (at(t + 1, f) - at(t, f)).head<2>().norm() * fps;
      if (before > th.slide_speed && after > th.slide_speed) r.flags[t] |= kFootSlide;
    }
  }
  // penetration
  for (int t = 0; t < T; ++t)
    for (int b = 0; b < B; ++b)
      if (at(t, b).z() < clearance[b] - th.penetration) {
        r.flags[t] |= kPenetration;
        break;
      }
  // jerk: third difference over t-1 .. t+2
  std::vector<uint8_t> distal = distal_bodies(character), proximal(distal.size());
  for (size_t b = 0; b < distal.size(); ++b) proximal[b] = !distal[b];
  r.jerk_per_frame_distal = largest_body_jerk(x, T, B, fps, distal);
  r.jerk_per_frame_proximal = largest_body_jerk(x, T, B, fps, proximal);
  // every body's largest: the larger of the two groups' (they partition the bodies; NaN at the
  // same frames in both, or one group empty: the other's)
  r.jerk_per_frame.resize(r.jerk_per_frame_distal.size());
  for (size_t t = 0; t < r.jerk_per_frame.size(); ++t) {
    const double a = r.jerk_per_frame_distal[t], b = r.jerk_per_frame_proximal[t];
    r.jerk_per_frame[t] = std::isnan(a) ? b : std::isnan(b) ? a : std::max(a, b);
  }
  for (int t = 0; t < T; ++t)
    if (r.jerk_per_frame[t] > th.jerk) r.flags[t] |= kJerk;
  // joint limits
  const auto& joints = character.joints();
  for (int t = 0; t < T; ++t) {
    const std::vector<double>& q = motion.frames[t].joint_values;
    for (const kin::JointInfo& j : joints) {
      if (!j.limited || j.kind == kin::JointKind::Ball) continue;
      if (j.value_offset >= int(q.size()))
        throw std::invalid_argument("naturalness: frame " + std::to_string(t) + " has " + std::to_string(q.size()) +
                                    " joint values, joint " + j.name + " needs index " + std::to_string(j.value_offset));
      const double v = q[j.value_offset];
      if (v < j.lower - th.joint_limit_tolerance || v > j.upper + th.joint_limit_tolerance) {
        r.flags[t] |= kJointLimit;
        break;
      }
    }
  }
  for (uint8_t fl : r.flags) {
    r.unnatural += fl != 0;
    r.slide += (fl & kFootSlide) != 0;
    r.penetration += (fl & kPenetration) != 0;
    r.jerk += (fl & kJerk) != 0;
    r.joint_limit += (fl & kJointLimit) != 0;
  }
  return r;
}

}  // namespace mf::eval
