// A character: the kinematic model the retargeter sees, whatever its source (a BVH skeleton or
// an MJCF robot), plus what its spec file says about it (end-effectors, anchors, limb lengths,
// feet, correspondence to the human). Everything downstream (motion features, condition
// features, IK, metrics) works through this interface, and so does reading and writing its
// motions: each character kind has a native motion file (BVH for skeletons, qpos CSV for MJCF
// robots) whose frames are rows of numbers.
//
// Conventions (stated once): world frame is Z up, X forward, metres, right-handed. BVH data in
// Y-up centimetres is converted on load. Eigen types here are small fixed-size (no storage-order
// question); joint value arrays are plain std::vector<double>.
#pragma once
#include <Eigen/Core>
#include <Eigen/Geometry>
#include <memory>
#include <string>
#include <vector>

namespace mf::kin {

// How a joint's local rotation is parameterised in a Pose.
enum class JointKind { Ball, Hinge, Slide };

struct JointInfo {
  std::string name;
  JointKind kind = JointKind::Ball;
  int body = -1;           // the body/segment this joint moves
  int value_offset = 0;    // first entry in Pose::joint_values (Ball: 4 = quaternion w,x,y,z; Hinge/Slide: 1)
  bool limited = false;    // Hinge/Slide only
  double lower = 0, upper = 0;  // limits (rad or m)
  Eigen::Vector3d axis{0, 0, 1};  // Hinge/Slide axis in the body frame
};

// A configuration: the floating root plus local joint values.
struct Pose {
  Eigen::Vector3d root_position = Eigen::Vector3d::Zero();                // world, metres
  Eigen::Quaterniond root_rotation = Eigen::Quaterniond::Identity();      // world
  std::vector<double> joint_values;                                       // layout: JointInfo::value_offset
};

// A character's native motion file. BVH: one MOTION line per frame, the skeleton's channels;
// qpos CSV (kinematics/character/qpos_csv.h): a `time` column then the model's qpos in MuJoCo order.
enum class MotionFileFormat { Bvh, QposCsv };
const char* motion_file_extension(MotionFileFormat format);  // ".bvh", ".csv"
const char* motion_file_format_name(MotionFileFormat format);  // "BVH", "qpos CSV"

// Which frame rows motion_to_rows / motion_from_rows mean (one row of numbers per frame, the
// columns of Character::motion_row_columns):
//   File:     the rows of the native file (BVH: the MOTION lines write_motion_file writes, at
//             the character's true size; qpos CSV: the qpos without the time column);
//   RawTrack: a dataset's raw track (kinematics/dataset/dataset.h). BVH: the channels at the skeleton
//             file's own size (lengths before the spec's scale, so a half-human's root
//             translation is twice its File value); qpos: the same as File.
enum class MotionRows { File, RawTrack };

// A clip of poses at a fixed frame rate.
struct Motion {
  double fps = 30.0;
  std::vector<Pose> frames;
  double duration() const { return frames.empty() ? 0.0 : (frames.size() - 1) / fps; }
};

// An end-effector named in the spec: the body whose position is tracked, the anchor it is
// expressed relative to (wrist at shoulder, foot at hip), and the limb length used to normalise.
struct EndEffector {
  std::string name;        // e.g. "left-hand"
  int body = -1;
  int anchor_body = -1;
  double limb_length = 0;  // metres (measured from the rest pose when the spec omits it)
};

// World-space result of forward kinematics: one entry per body.
struct BodyFrames {
  std::vector<Eigen::Vector3d> position;       // [num_bodies]
  std::vector<Eigen::Quaterniond> rotation;    // [num_bodies]
};

class Character {
 public:
  virtual ~Character() = default;
  virtual const std::string& name() const = 0;
  // Bodies (BVH joints / MJCF bodies) in a fixed order; body 0 is the root.
  virtual const std::vector<std::string>& body_names() const = 0;
  virtual const std::vector<int>& body_parent() const = 0;       // -1 for the root
  virtual const std::vector<JointInfo>& joints() const = 0;       // excludes the free root
  virtual int num_joint_values() const = 0;
  virtual Pose rest_pose() const = 0;
  virtual void forward_kinematics(const Pose& pose, BodyFrames& out) const = 0;

  // From the spec.
  virtual const std::vector<EndEffector>& end_effectors() const = 0;
  virtual const std::vector<int>& foot_bodies() const = 0;        // contact bodies
  virtual double standing_root_height() const = 0;                 // metres, rest pose
  virtual double leg_length() const = 0;                           // metres, for scaling root motion

  // The character's reference frame (X forward, Y left, Z up when standing) in the root body's
  // frame: R_reference = pose.root_rotation * root_reference(). The heading (yaw) and the root
  // tilt of the motion features are taken from R_reference. Identity when the root body's own
  // axes are already X forward, Z up (MJCF robots); BVH skeletons set it from the spec's
  // root_forward / root_up.
  virtual Eigen::Quaterniond root_reference() const { return Eigen::Quaterniond::Identity(); }

  // Motion files in the character's native format (see MotionFileFormat).
  virtual MotionFileFormat motion_file_format() const = 0;
  // Reads a motion file; throws naming the file, and the line for a malformed one.
  virtual Motion read_motion_file(const std::string& path) const = 0;
  // Writes `motion` (read_motion_file reads it back up to rounding); throws naming the file.
  virtual void write_motion_file(const Motion& motion, const std::string& path) const = 0;
  // [columns] names of a frame row's numbers: "<joint>.<channel>" ("Hips.Xposition") for BVH,
  // qpos_column_names (kinematics/character/qpos_csv.h) for qpos.
  virtual std::vector<std::string> motion_row_columns() const = 0;
  // [frames, columns] row-major: `motion` as frame rows of `encoding`.
  virtual std::vector<double> motion_to_rows(const Motion& motion, MotionRows encoding) const = 0;
  // The motion of `frames` rows [frames, columns] at `fps`; `source` names them in errors.
  virtual Motion motion_from_rows(const double* rows, int frames, double fps, MotionRows encoding,
                                  const std::string& source) const = 0;

  int body_index(const std::string& name) const;  // -1 if absent
  int num_bodies() const { return static_cast<int>(body_names().size()); }
};

}  // namespace mf::kin
