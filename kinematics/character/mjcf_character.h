// A Character (character.h) backed by an MJCF robot loaded with MuJoCo (mjcf_model.h): the
// root body's subtree in MuJoCo's body order, its non-root joints as the pose's joint values
// (hinge/slide 1 value, ball 4 = w,x,y,z), forward kinematics through mj_kinematics, and what
// the character spec adds (end-effectors, feet, standing height, leg length).
//
// Rest pose: the spec's "rest_keyframe" if given, else MuJoCo's qpos0 with every limited joint
// clamped into its range; a free root is then placed at x = y = 0 and lifted so the lowest
// point of its collision geoms touches z = 0. standing_root_height defaults to that root
// height; leg_length to the longest rest-pose chain from the root to a foot body (the same
// rule as the skeleton characters), else the standing root height.
//
// Sites as bodies: options.sites names MuJoCo sites (existing ones, or ones the loader adds
// with MjcfLoadOptions::extra_sites, e.g. a hand tip the model has no body for) that join the
// body list after the MuJoCo bodies, as joint-less leaves of the body they sit on. A spec can
// then name them as end-effectors or feet (spec field "sites", see docs/mjcf.md).
//
// Built-in robots: load_mjcf_model("small-humanoid") / ("quadruped-arm") use the MJCF compiled
// into the binary (embedded_assets.h), so they work without the source tree.
#pragma once
#include <memory>
#include <mutex>
#include <string>
#include <vector>

#include "kinematics/character/mjcf_model.h"
#include "kinematics/character/tabulated_character.h"

namespace mf::kin {

struct CharacterSpec;  // kinematics/character/spec.h

struct MjcfCharacterOptions {
  std::string name;           // "" = the model's file name without extension
  std::string root_body;      // "" = the first body below the world
  std::string rest_keyframe;  // "" = qpos0 clamped into the joint limits
  // The character's reference frame in the root body's frame (Character::root_reference):
  // forward = its X axis, up = its Z axis. Default: the root body's own axes.
  Eigen::Vector3d root_forward{1, 0, 0};
  Eigen::Vector3d root_up{0, 0, 1};
  std::vector<std::string> sites;  // MuJoCo sites that become leaf bodies (see above)
};

// An end-effector named by body names (for building without a spec file).
struct MjcfEndEffectorSpec {
  std::string name;          // e.g. "left-hand"
  std::string body;          // MuJoCo body name
  std::string anchor;        // MuJoCo body name (shoulder, hip...)
  double limb_length = 0;    // metres; 0 = measured along the rest-pose chain
};

class MjcfCharacter final : public TabulatedCharacter {
 public:
  // Throws MjcfError naming the model for an unknown root body or keyframe.
  MjcfCharacter(MjcfModel model, const MjcfCharacterOptions& options);

  // Character (the tables: TabulatedCharacter).
  int num_joint_values() const override { return static_cast<int>(map_.value_qpos.size()); }
  Pose rest_pose() const override { return rest_pose_; }
  void forward_kinematics(const Pose& pose, BodyFrames& out) const override;
  // Motion files: qpos CSV (read_motion_qpos_csv / write_motion_qpos_csv, qpos_csv.h). Frame
  // rows: qpos [nq] in MuJoCo order, File and RawTrack alike.
  MotionFileFormat motion_file_format() const override { return MotionFileFormat::QposCsv; }
  Motion read_motion_file(const std::string& path) const override;
  void write_motion_file(const Motion& motion, const std::string& path) const override;
  std::vector<std::string> motion_row_columns() const override;
  std::vector<double> motion_to_rows(const Motion& motion, MotionRows encoding) const override;
  Motion motion_from_rows(const double* rows, int frames, double fps, MotionRows encoding,
                          const std::string& source) const override;

  // MJCF specifics.
  const MjcfModel& model() const { return model_; }
  const MjcfPoseMap& pose_map() const { return map_; }
  int mujoco_body(int body) const { return mujoco_body_.at(body); }  // character body -> MuJoCo body id
  int mujoco_site(int body) const { return mujoco_site_.at(body); }  // MuJoCo site id, -1 for a real body
  int character_body(int mujoco_body) const;                         // -1 outside the root's subtree
  void pose_to_qpos(const Pose& pose, double* qpos) const { mf::kin::pose_to_qpos(map_, pose, qpos); }  // qpos [nq]
  Pose qpos_to_pose(const double* qpos) const;                                                        // qpos [nq]
  // Forward kinematics straight from a qpos row [nq].
  void forward_kinematics_qpos(const double* qpos, BodyFrames& out) const;
  // After mjcf_kinematics on `data`: Jacobians of a character body's point (a body's origin
  // or a site), jacp/jacr [3, nv] row-major as in mjcf_jacobian_body; either may be nullptr.
  void jacobian(const MjcfData& data, int body, double* jacp, double* jacr) const;
  // After mjcf_kinematics on `data`: a character body's world position (site-bodies: the site).
  Eigen::Vector3d position(const MjcfData& data, int body) const;

 private:
  // One MjcfData per concurrent caller of the const FK functions, created on demand.
  std::unique_ptr<MjcfData> take_data() const;
  void give_data(std::unique_ptr<MjcfData> d) const;
  void fill_frames(const MjcfData& d, BodyFrames& out) const;

  MjcfModel model_;
  MjcfPoseMap map_;
  std::vector<int> mujoco_body_;  // [num_bodies] MuJoCo body (a site-body: the body it sits on)
  std::vector<int> mujoco_site_;  // [num_bodies] MuJoCo site id, -1 for real bodies
  Pose rest_pose_;
  mutable std::mutex pool_mutex_;
  mutable std::vector<std::unique_ptr<MjcfData>> pool_;
};

// MJCF from a file path, or one of the built-in robots by name ("small-humanoid",
// "quadruped-arm", or an embedded asset such as "models/small_humanoid.xml" /
// "embedded:models/small_humanoid.xml") from the copy compiled into the binary.
MjcfModel load_mjcf_model(const std::string& path_or_name, const MjcfLoadOptions& options = {});

// A character from an MJCF file or built-in name, end-effectors and feet given by body names.
// Throws MjcfError naming the model and the unknown body.
std::unique_ptr<MjcfCharacter> load_mjcf_character(const std::string& path_or_name, const MjcfCharacterOptions& options,
                                                   const std::vector<MjcfEndEffectorSpec>& end_effectors = {},
                                                   const std::vector<std::string>& feet = {},
                                                   const MjcfLoadOptions& load = {});

// The factory the spec loader (spec.h, load_character) calls for MJCF sources: loads
// spec.resolved_source (a file, or "embedded:<asset>"), roots the character at
// spec.root_body, and resolves end-effectors, feet, standing height and leg length from the
// spec. Errors are SpecError naming the spec file and field (MuJoCo's own text included).
// Reads one MJCF-only field: "rest_keyframe" (top level, optional).
std::unique_ptr<Character> load_mjcf_character(const CharacterSpec& spec);

}  // namespace mf::kin
