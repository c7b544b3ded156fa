// Shared by the viz tests: a scratch folder removed at the end of a test, and short motions
// made in the test itself (a synthesised human walk; a small-humanoid motion written as a qpos
// CSV and read back), so no file outside the build is needed.
#pragma once
#include <unistd.h>

#include <Eigen/Geometry>
#include <cmath>
#include <filesystem>
#include <string>

#include "kinematics/character/character.h"
#include "kinematics/character/mjcf_character.h"
#include "kinematics/character/qpos_csv.h"
#include "kinematics/character/skeleton_character.h"
#include "kinematics/character/spec.h"
#include "kinematics/synth/synth.h"

namespace mf::viz::test {

namespace fs = std::filesystem;

struct ScratchDir {
  fs::path path;
  explicit ScratchDir(const std::string& tag) {
    path = fs::temp_directory_path() / ("mf_viz_" + tag + "_" + std::to_string(::getpid()));
    fs::remove_all(path);
    fs::create_directories(path);
  }
  ~ScratchDir() {
    std::error_code ec;
    fs::remove_all(path, ec);
  }
  std::string file(const std::string& name) const { return (path / name).string(); }
};

inline const kin::SkeletonCharacter& human(const kin::LoadedCharacter& lc) {
  return dynamic_cast<const kin::SkeletonCharacter&>(*lc.character);
}

// A synthesised walk on the built-in human: `seconds` at 30 fps.
inline kin::Motion human_walk(const kin::SkeletonCharacter& h, double seconds, double speed = 1.2) {
  kin::SynthParams p;
  p.kind = kin::SynthKind::Walk;
  p.seed = 3;
  p.seconds = seconds;
  p.speed = speed;
  return kin::synthesize_motion(h, p);
}

// A robot motion: the rest pose walking forward at `speed` along x, every hinge swinging inside
// its limits (sin(2t + 0.7j) about the middle of its range, a quarter of the half-range).
inline kin::Motion robot_motion(const kin::Character& c, int frames, double fps, double speed = 0.5) {
  kin::Motion m;
  m.fps = fps;
  const kin::Pose rest = c.rest_pose();
  for (int t = 0; t < frames; ++t) {
    kin::Pose pose = rest;
    pose.root_position.x() += speed * t / fps;
    for (size_t j = 0; j < c.joints().size(); ++j) {
      const kin::JointInfo& ji = c.joints()[j];
      if (ji.kind == kin::JointKind::Ball) continue;
      const double s = std::sin(2.0 * t / fps + 0.7 * static_cast<double>(j));
      double& v = pose.joint_values[ji.value_offset];
      v = ji.limited ? 0.5 * (ji.lower + ji.upper) + 0.25 * (ji.upper - ji.lower) * s : v + 0.3 * s;
    }
    m.frames.push_back(pose);
  }
  return m;
}

}  // namespace mf::viz::test
