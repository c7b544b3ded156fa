// The part of a Character (character.h) that both concrete characters (skeleton_character.h,
// mjcf_character.h) hold as plain tables: the name, the body tree, the joints, the root's
// reference frame, and what the spec fills in (end-effectors, feet, standing height, leg
// length). A subclass fills the tables while it is built; the getters hand them out as they are.
// Not here: the rest pose, forward kinematics and motion files (each subclass's own).
#pragma once
#include <string>
#include <utility>
#include <vector>

#include "kinematics/character/character.h"

namespace mf::kin {

class TabulatedCharacter : public Character {
 public:
  const std::string& name() const override { return name_; }
  const std::vector<std::string>& body_names() const override { return body_names_; }
  const std::vector<int>& body_parent() const override { return body_parent_; }
  const std::vector<JointInfo>& joints() const override { return joints_; }
  const std::vector<EndEffector>& end_effectors() const override { return end_effectors_; }
  const std::vector<int>& foot_bodies() const override { return foot_bodies_; }
  double standing_root_height() const override { return standing_root_height_; }
  double leg_length() const override { return leg_length_; }
  Eigen::Quaterniond root_reference() const override { return root_reference_; }

  // Filled in once names are resolved against this character (the spec, kinematics/character/spec.cpp,
  // or the MJCF loader).
  void set_end_effectors(std::vector<EndEffector> ees) { end_effectors_ = std::move(ees); }
  void set_foot_bodies(std::vector<int> feet) { foot_bodies_ = std::move(feet); }
  void set_standing_root_height(double h) { standing_root_height_ = h; }
  void set_leg_length(double l) { leg_length_ = l; }

 protected:
  TabulatedCharacter() = default;
  explicit TabulatedCharacter(std::string name) : name_(std::move(name)) {}

  std::string name_;
  std::vector<std::string> body_names_;
  std::vector<int> body_parent_;  // -1 for the root
  std::vector<JointInfo> joints_;
  std::vector<EndEffector> end_effectors_;
  std::vector<int> foot_bodies_;
  double standing_root_height_ = 0, leg_length_ = 0;
  Eigen::Quaterniond root_reference_ = Eigen::Quaterniond::Identity();
};

}  // namespace mf::kin
