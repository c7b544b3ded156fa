// A Character built from a BVH skeleton: bodies are the BVH joints of the root body's subtree
// (End Sites are kept in the skeleton for writing but are not bodies), every non-root body has a
// Ball joint (quaternion in Pose::joint_values, 4 values per joint, w x y z), and the root is
// free. `human` is our own assets/skeletons/human.bvh; `half-human` is the same skeleton with
// every bone offset (and root translation) scaled by 0.5.
//
// Units and axes: the BVH file is Y up (or Z up, by option or inferred) in its own units; the character is
// Z up, X forward, metres. Positions map as world = s * P * file with P the cyclic permutation
// (x, y, z)_file -> (z, x, y)_world (file Z = forward becomes world X, file Y = up becomes world
// Z; det P = +1) and s = metres_per_unit * scale. Rotations map as R_world = P R_file P^T, so a
// body's local axes are the file's local axes carried by P.
//
// Translation channels of non-root joints are not represented (their OFFSET is used): Bandai's
// are equal to the offsets; a clip whose joints stretch loses that stretch.
//
// Not here: spec parsing (kinematics/character/spec.h fills end-effectors, feet and heights).
#pragma once
#include <string>
#include <vector>

#include "kinematics/formats/bvh.h"
#include "kinematics/character/tabulated_character.h"

namespace mf::kin {

struct SkeletonOptions {
  std::string name = "skeleton";
  double metres_per_unit = 0;             // 0: infer_bvh_metres_per_unit()
  double scale = 1.0;                     // extra factor on every length (half-human: 0.5)
  std::string up_axis = "y";              // the file's up axis: "y", "z" or "auto" (infer_bvh_up_axis())
  std::string root_joint;                 // empty: the BVH root
  // The root joint's facing and up directions in its local frame, file coordinates; they define
  // the character's reference frame (X forward, Z up) used for the heading.
  Eigen::Vector3d root_forward{0, 0, 1};
  Eigen::Vector3d root_up{0, 1, 0};
};

class SkeletonCharacter final : public TabulatedCharacter {
 public:
  // Throws std::invalid_argument naming the skeleton file for an unknown root joint, parallel or
  // zero forward/up axes, or joints outside the root's subtree that carry channels.
  SkeletonCharacter(const Bvh& skeleton, const SkeletonOptions& options);

  // Character (the tables: TabulatedCharacter).
  int num_joint_values() const override { return 4 * (num_bodies() - 1); }
  Pose rest_pose() const override;
  void forward_kinematics(const Pose& pose, BodyFrames& out) const override;
  // Motion files: BVH (read_bvh + motion_from_bvh, motion_to_bvh + write_bvh). Frame rows: the
  // BVH channels, File = motion_to_bvh's, RawTrack = motion_to_skeleton_channels'.
  MotionFileFormat motion_file_format() const override { return MotionFileFormat::Bvh; }
  Motion read_motion_file(const std::string& path) const override;
  void write_motion_file(const Motion& motion, const std::string& path) const override;
  std::vector<std::string> motion_row_columns() const override;
  std::vector<double> motion_to_rows(const Motion& motion, MotionRows encoding) const override;
  Motion motion_from_rows(const double* rows, int frames, double fps, MotionRows encoding,
                          const std::string& source) const override;

  // A clip on this skeleton (same joint names and parents, bones along the same directions; its
  // offset lengths are not used) as poses. Joints above the root body fold into the root's
  // transform. The root translation is read at the clip's own size: a clip whose bones are
  // about `scale` times the skeleton file's (a file motion_to_bvh wrote, e.g. a half-human
  // clip) is in metres_per_unit; one at the skeleton file's size (a full-size human clip, a
  // dataset's raw track) is scaled like the bones, by length_scale. The two are told apart by
  // the summed bone length, at the geometric midpoint sqrt(scale). Throws naming the clip file.
  Motion motion_from_bvh(const Bvh& clip) const;
  // Poses back to a BVH file at the character's true size: the skeleton file's units, axes and
  // channel layout, with OFFSETs and End Sites times `scale` (file_skeleton()) and the root
  // translation in metres_per_unit, so any BVH reader sees the character as it is (a half-human
  // is 0.85 m tall). Joints above the root get identity rotations and their offsets. Inverse of
  // motion_from_bvh up to rounding.
  Bvh motion_to_bvh(const Motion& motion) const;
  // The channel rows [frames * channels] in the skeleton file's own size (lengths before
  // `scale`): the raw-track encoding of datasets, read back with skeleton() as the header.
  std::vector<double> motion_to_skeleton_channels(const Motion& motion) const;

  const Bvh& skeleton() const { return skeleton_; }
  // The hierarchy motion_to_bvh writes: skeleton() with every OFFSET and End Site times `scale`.
  const Bvh& file_skeleton() const { return file_skeleton_; }
  double metres_per_unit() const { return metres_per_unit_; }  // file units, before `scale`
  char up_axis() const { return up_axis_; }                    // 'y' or 'z', declared or inferred
  // What was inferred rather than declared, one line ("units centimetres (skeleton extent ...);
  // up axis y (posed extent ...)"); empty when both were declared.
  const std::string& inference_note() const { return inference_note_; }
  double length_scale() const { return length_scale_; }        // metres_per_unit * scale
  int body_bvh_joint(int body) const { return body_bvh_joint_[body]; }
  // Body offset from its parent body (metres, world axes in the parent's frame): [num_bodies].
  const std::vector<Eigen::Vector3d>& body_offsets() const { return body_offset_; }

  // File -> world axis map P (positions) and its quaternion.
  const Eigen::Matrix3d& axis_map() const { return axis_map_; }

 private:
  Bvh encode_bvh(const Motion& motion, const Bvh& header, double metres_per_header_unit) const;

  Bvh skeleton_;       // hierarchy only (values cleared)
  Bvh file_skeleton_;  // skeleton_ at the character's size (offsets times `scale`)
  double scale_ = 1;
  double metres_per_unit_ = 1, length_scale_ = 1;
  char up_axis_ = 'y';
  std::string inference_note_;
  Eigen::Matrix3d axis_map_;
  Eigen::Quaterniond axis_map_q_;
  std::vector<int> body_bvh_joint_;          // [num_bodies] BVH joint index
  std::vector<int> bvh_joint_body_;          // [num_bvh_joints] body index or -1
  std::vector<Eigen::Vector3d> body_offset_;  // [num_bodies]
};

}  // namespace mf::kin
