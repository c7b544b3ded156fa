// The morphology-agnostic window descriptor FID and DIV are computed in (docs/eval.md).
//
// For a (source, target) character pair, one window of W frames of either character gives
//   [ root-vel vx vy vz / leg_length,  wx wy wz,          (6: leg lengths per second, rad/s)
//     world-z mean root height / standing_root_height,     (1)
//     local-ee of every source end-effector that has an image on the target:
//       mean_t Rz(-yaw_t)(x_e - x_anchor) / limb_length ]  (3 each, kinematics/character/conditions.h)
// so a human and a half-size robot walking "the same way" give the same numbers. The columns
// are then standardised with the mean and standard deviation of the held-out SOURCE windows
// (Standardizer), applied to both sets, so every column weighs the same in FID and DIV.
// An end-effector takes part when resolve_condition("local-ee:<name>") finds its image on the
// target (same name, or the target spec's correspondence); the rest are left out on both sides.
//
// Not here: the metrics themselves (fid.h, diversity.h).
#pragma once
#include <Eigen/Core>
#include <string>
#include <vector>

#include "kinematics/character/conditions.h"

namespace mf::eval {

struct DescriptorSpec {
  kin::ConditionTerm source_ee, target_ee;  // LocalEE over the matched end-effectors (same order)
  double source_leg = 1, target_leg = 1;    // leg_length, m
  double source_height = 1, target_height = 1;  // standing_root_height, m
  std::vector<std::string> columns;         // [dim] "vx/leg", ..., "z/height", "left-hand.x", ...
  int dim() const { return static_cast<int>(columns.size()); }
};
DescriptorSpec make_descriptor_spec(const kin::LoadedCharacter& source, const kin::LoadedCharacter& target);

// Descriptors of the windows [s, s + window) for s in `starts` of a motion of the source
// (target_side false) or target character: [starts.size(), dim], one row per window.
Eigen::MatrixXd window_descriptors(const DescriptorSpec& spec, bool target_side, const kin::Character& character,
                                   const kin::Motion& motion, const std::vector<int>& starts, int window);

// Column-wise (x - mean) / std with the statistics of a reference set (std floored at min_std).
struct Standardizer {
  Eigen::RowVectorXd mean, std;
  static Standardizer fit(const Eigen::MatrixXd& reference, double min_std = 1e-6);
  Eigen::MatrixXd apply(const Eigen::MatrixXd& x) const;
};

// Rows of several matrices with the same column count, stacked in order.
Eigen::MatrixXd stack_rows(const std::vector<Eigen::MatrixXd>& parts, int cols);

}  // namespace mf::eval
