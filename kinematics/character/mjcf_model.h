// MuJoCo (2.2.2) wrapper for kinematics: load an MJCF model (through mjcf_rewrite.h), list its
// joints and limits, map a Pose to qpos and back, forward kinematics (mj_kinematics) to world
// body/site frames, Jacobians (mj_jacBody / mj_jacSite) and self-contacts (mj_collision).
// It is not a simulator: nothing here steps dynamics.
//
// MuJoCo naming kept: a model (immutable after load) and a data (scratch state). Kinematics
// functions take (const MjcfModel&, MjcfData&) and write into the data; one MjcfData per
// thread, reused from call to call (MuJoCo allocates it once; no allocation per call), so the
// IK builder can run thousands of frames per second per core.
//
// Conventions: MuJoCo's world (Z up, metres), quaternions (w, x, y, z); all arrays row-major as
// MuJoCo stores them (a Jacobian is [3, nv], entry (r, c) at r*nv + c). The free joint's qpos
// is [x y z qw qx qy qz] and its 6 dofs are [linear velocity in world; angular velocity in the
// body frame] (MuJoCo's convention).
#pragma once
#include <Eigen/Core>
#include <Eigen/Geometry>
#include <iosfwd>
#include <memory>
#include <string>
#include <string_view>
#include <vector>

#include "kinematics/character/character.h"
#include "kinematics/formats/mjcf_rewrite.h"

struct mjModel_;
struct mjData_;

namespace mf::kin {

enum class MjcfJointType { Free = 0, Ball = 1, Slide = 2, Hinge = 3 };  // MuJoCo's mjtJoint values

struct MjcfJoint {
  std::string name;          // "" for an unnamed joint (MuJoCo allows it)
  MjcfJointType type = MjcfJointType::Hinge;
  int body = -1;             // MuJoCo body id
  int qpos_adr = 0;          // first qpos entry (free: 7, ball: 4, slide/hinge: 1)
  int dof_adr = 0;           // first dof (free: 6, ball: 3, slide/hinge: 1)
  bool limited = false;
  double lower = 0, upper = 0;  // hinge rad, slide m; ball: lower 0, upper = max rotation angle
  Eigen::Vector3d axis{0, 0, 1};  // slide/hinge axis in the body frame
};

struct MjcfLoadOptions {
  bool print_warnings = true;      // print the rewrite's one line per kind of change
  std::ostream* warnings = nullptr;  // where to print them (nullptr = std::cerr)
  std::vector<MjcfExtraSite> extra_sites;  // sites to add to named bodies before compiling
};

class MjcfModel {
 public:
  // Reads, rewrites for 2.2.2 and compiles. Throws MjcfError naming the file: unreadable file,
  // bad XML, or MuJoCo's own error text (its line numbers translated to the original file).
  static MjcfModel load_file(const std::string& path, const MjcfLoadOptions& options = {});
  // The same for MJCF held in memory (e.g. an embedded asset); `label` names it in messages,
  // relative asset paths resolve against `base_dir`.
  static MjcfModel load_text(std::string_view xml, const std::string& label, const std::string& base_dir = "",
                             const MjcfLoadOptions& options = {});

  MjcfModel(MjcfModel&&) noexcept;
  MjcfModel& operator=(MjcfModel&&) noexcept;
  MjcfModel(const MjcfModel&) = delete;
  MjcfModel& operator=(const MjcfModel&) = delete;
  ~MjcfModel();

  const std::string& label() const { return label_; }  // file name used in messages
  const std::string& path() const { return path_; }    // "" when loaded from text
  const std::vector<MjcfRewriteNote>& rewrite_notes() const { return notes_; }

  int nq() const;
  int nv() const;
  int nbody() const;  // including the world body 0
  int nsite() const;
  int ngeom() const;
  const std::vector<MjcfJoint>& joints() const { return joints_; }  // MuJoCo's joint order
  int count_joints(MjcfJointType type) const;

  // Name lookups: -1 when absent.
  int body_id(std::string_view name) const;
  int site_id(std::string_view name) const;
  int joint_id(std::string_view name) const;
  int geom_id(std::string_view name) const;
  int keyframe_id(std::string_view name) const;
  std::string body_name(int body) const;
  std::string site_name(int site) const;
  std::string geom_name(int geom) const;
  int body_parent(int body) const;   // -1 for the world
  int site_body(int site) const;
  int geom_body(int geom) const;
  int first_body_below_world() const;  // the usual robot root (-1 if the model has no body)

  const double* qpos0() const;                 // [nq] MuJoCo's reference configuration
  const double* keyframe_qpos(int key) const;  // [nq]

  const mjModel_* raw() const { return m_; }

 private:
  MjcfModel() = default;
  static MjcfModel compile(MjcfRewrite rw, const MjcfLoadOptions& options);
  void index_joints();
  mjModel_* m_ = nullptr;
  std::string label_, path_;
  std::vector<MjcfRewriteNote> notes_;
  std::vector<MjcfJoint> joints_;
};

// Scratch state for one thread: MuJoCo's mjData, allocated once.
class MjcfData {
 public:
  explicit MjcfData(const MjcfModel& model);
  MjcfData(MjcfData&&) noexcept;
  MjcfData& operator=(MjcfData&&) noexcept;
  MjcfData(const MjcfData&) = delete;
  MjcfData& operator=(const MjcfData&) = delete;
  ~MjcfData();

  double* qpos();              // [nq] input of mjcf_kinematics
  const double* qpos() const;  // [nq]
  mjData_* raw() { return d_; }
  const mjData_* raw() const { return d_; }

 private:
  mjData_* d_ = nullptr;
};

// data.qpos -> world frames of every body, site and geom (mj_kinematics), then the com-based
// quantities the Jacobians need (mj_comPos).
void mjcf_kinematics(const MjcfModel& model, MjcfData& data);
// Only the world frames (mj_kinematics): cheaper when no Jacobian follows.
void mjcf_frames(const MjcfModel& model, MjcfData& data);

// World frames after mjcf_kinematics.
Eigen::Vector3d mjcf_body_position(const MjcfModel& model, const MjcfData& data, int body);
Eigen::Quaterniond mjcf_body_rotation(const MjcfModel& model, const MjcfData& data, int body);
Eigen::Vector3d mjcf_site_position(const MjcfModel& model, const MjcfData& data, int site);
Eigen::Matrix3d mjcf_site_rotation(const MjcfModel& model, const MjcfData& data, int site);

// Jacobians after mjcf_kinematics: jacp = d(world point)/d(qvel), jacr = d(world angular
// velocity)/d(qvel), each [3, nv] row-major; either may be nullptr. The point is the body's
// frame origin (mj_jacBody) or the site (mj_jacSite).
void mjcf_jacobian_body(const MjcfModel& model, const MjcfData& data, int body, double* jacp, double* jacr);
void mjcf_jacobian_site(const MjcfModel& model, const MjcfData& data, int site, double* jacp, double* jacr);

// qpos <- qpos (+) dq * scale, quaternions moved on the sphere (mj_integratePos); dq is [nv].
void mjcf_integrate(const MjcfModel& model, double* qpos, const double* dq, double scale);

// Clamps every limited hinge/slide entry of qpos [nq] into its range.
void mjcf_clamp_to_limits(const MjcfModel& model, double* qpos);

// A contact between two geoms of the same robot (neither on the world body).
struct MjcfContact {
  int geom1 = -1, geom2 = -1;
  int body1 = -1, body2 = -1;
  double distance = 0;  // metres; negative = penetration depth
  Eigen::Vector3d position = Eigen::Vector3d::Zero();  // world, midpoint between the geoms
  Eigen::Vector3d normal = Eigen::Vector3d::UnitZ();   // world, from geom1 to geom2
};

// After mjcf_kinematics: runs mj_collision and keeps the contacts between the robot's own
// geoms (both geoms on bodies of one kinematic tree, not the world). MuJoCo's own filters
// apply: contype/conaffinity, parent-child, <exclude>. Clears and fills `out` (reserve it
// once to avoid allocation). Returns out.size().
int mjcf_self_contacts(const MjcfModel& model, MjcfData& data, std::vector<MjcfContact>& out);

// Lowest world z of a geom's surface after mjcf_kinematics (sphere, capsule, cylinder, box,
// ellipsoid exactly; a mesh from its vertices; a plane or height field: +infinity).
double mjcf_geom_lowest_z(const MjcfModel& model, const MjcfData& data, int geom);
// Lowest point over the collision geoms (contype or conaffinity nonzero) of the bodies in the
// subtree of `root_body` (all geoms of the subtree when none collides).
double mjcf_lowest_z(const MjcfModel& model, const MjcfData& data, int root_body);

// How a Pose (character.h) lays out in qpos for one root body: the root's free joint carries
// root_position / root_rotation; every other joint of the root's subtree, in MuJoCo order,
// takes its slice of Pose::joint_values (ball 4 = w,x,y,z; hinge/slide 1). qpos entries of
// joints outside the subtree keep their qpos0 values.
struct MjcfPoseMap {
  int root_body = -1;           // MuJoCo body id of the character's root
  int root_qpos = -1;           // qpos address of the root's free joint; -1: fixed base
  std::vector<int> joints;      // MuJoCo joint ids of the pose's joints (root free joint excluded)
  std::vector<int> value_qpos;  // [num_joint_values]: qpos index of each joint_values entry
  std::vector<double> qpos0;    // [nq] values for entries the pose does not set
  Eigen::Vector3d fixed_root_position = Eigen::Vector3d::Zero();          // fixed base only
  Eigen::Quaterniond fixed_root_rotation = Eigen::Quaterniond::Identity();  // fixed base only
};

// Throws MjcfError when root_body is out of range, a joint between the world and the root
// (other than its own free joint) would move it, or the subtree holds another free joint.
MjcfPoseMap mjcf_pose_map(const MjcfModel& model, int root_body);
// qpos [nq] from a pose; throws MjcfError when the pose has the wrong number of joint values.
void pose_to_qpos(const MjcfPoseMap& map, const Pose& pose, double* qpos);
// The pose held in qpos [nq] (a fixed base reports its fixed root frame).
void qpos_to_pose(const MjcfPoseMap& map, const double* qpos, Pose& pose);

}  // namespace mf::kin
