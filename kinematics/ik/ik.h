// IK retargeting: human motion -> a target character, frame by frame (the dataset builder of
// MoReFlow App. A.5: each target domain is made by IK from human clips). MINK-like
// differential IK on the MuJoCo model of an MJCF robot; a direct rotation copy for skeleton
// (BVH) targets. docs/ik.md has the method and the spec's "ik" section; docs/datasets.md the measured numbers.
//
// Per frame, for an MJCF target (kinematics/ik/ik_solver.cpp):
//   targets from the source frame (kinematics/ik/ik_tasks.cpp): the root (pelvis position scaled by
//   the root scale, heading and tilt), points on the robot ("ground" tasks: the feet, world
//   positions scaled, with the rest-pose offset; "anchor" tasks: the hands, relative to the
//   shoulders and scaled by the limb-length ratio), body orientations (torso, head, feet);
//   then Gauss-Newton steps dq = argmin sum_i w_i |J_i dq - e_i|^2 + w_posture |q + dq - q_rest|^2
//   + w_smooth |q + dq - q_prev|^2 + lambda |dq|^2 subject to the box
//   max(lower - q, -v dt - (q - q_prev)) <= dq <= min(upper - q, v dt - (q - q_prev))
//   (joint limits and a velocity limit), solved exactly by a small active-set method on the
//   normal equations; warm-started from the previous frame; feet below the ground are pushed up
//   by a unilateral task; after the steps, MuJoCo's contacts between the robot's own geoms are
//   pushed apart by a collision task (a few rounds, each kept only if it does not deepen the
//   deepest penetration); feet lower than the stance foot are pushed up to its height (stance
//   rounds); finally the root is shifted vertically so that a foot in stance touches z = 0 and
//   no collision geom is below it.
// Joint values in the output always lie within their limits (clamped after every step).
//
// Conventions: world Z up, metres; qpos/dof layout is MuJoCo's (mjcf_model.h). Jacobians are
// built from MuJoCo's joint axes and anchors (xaxis, xanchor) on the dofs of a body's chain
// only, row-major [3, nv] like mj_jacBody.
//
// Not here: reading clips and writing datasets (cli/cmd_prepare.cpp with kinematics/dataset/dataset.h).
#pragma once
#include <Eigen/Core>
#include <Eigen/Geometry>
#include <memory>
#include <string>
#include <vector>

#include "kinematics/character/character.h"
#include "kinematics/character/mjcf_model.h"
#include "kinematics/character/spec.h"

namespace mf::kin {

// How a point task's target is formed from the source.
enum class IkPointFrame {
  Ground,  // world position, scaled about the origin, heights relative to the ground
  Anchor,  // position relative to an anchor body (shoulder, hip), scaled by the limb ratio
};
// What the source vector is measured from before scaling (see IkPointTask).
enum class IkNeutral { None, Rest, Vector };

// A point of the target character that follows a point of the source.
//   Ground: target.xy = s p_src.xy + Rz(yaw_src) (c_tgt - s c_src)
//           target.z  = z_tgt_rest + s (z_src - z_src_rest)            (heights above the ground)
//     with c the body's rest offset from the root in the rest heading frame (Neutral Rest; c = 0
//     and rest heights 0 for None) and yaw_src the heading of the source body relative to its
//     rest orientation (so a planted foot's offset does not turn with the pelvis).
//   Anchor: (p_tgt - p_tgt_anchor) = Rz(yaw_root) (n_tgt + s (Rz(-yaw_root) (p_src - p_src_anchor) - n_src))
//     with n the neutral relative vector: 0 (None), the rest pose's (Rest), or n_src =
//     neutral_vector * source limb length and n_tgt the target's rest vector (Vector).
struct IkPointTask {
  std::string name;              // for reports: "<target> <- <source>"
  int target_body = -1;          // target character body
  int target_anchor = -1;        // Anchor only
  int source_body = -1;          // source character body
  int source_anchor = -1;        // Anchor only
  IkPointFrame frame = IkPointFrame::Ground;
  IkNeutral neutral = IkNeutral::Rest;
  Eigen::Vector3d neutral_vector = Eigen::Vector3d::Zero();  // Vector only: source limb lengths, heading frame
  double scale = 1.0;            // s (resolved: root, leg, height or limb ratio, or a number)
  double position_weight = 1.0;
  double orientation_weight = 0;  // > 0: also track the source body's orientation (rest-relative)
  bool primary = true;           // counted in the end-effector error
  std::vector<int> source_feet;  // Ground: source foot bodies at or below source_body (stance flags)

  // Resolved from the rest poses (make_ik_config).
  Eigen::Vector2d rest_offset_xy = Eigen::Vector2d::Zero();  // Ground: c_tgt - s c_src
  double target_rest_z = 0, source_rest_z = 0;                // Ground: heights above the ground
  Eigen::Vector3d target_neutral = Eigen::Vector3d::Zero();   // Anchor: n_tgt
  Eigen::Vector3d source_neutral = Eigen::Vector3d::Zero();   // Anchor: n_src
  Eigen::Quaterniond source_heading_map = Eigen::Quaterniond::Identity();  // R_src_rest^T Q_src
  Eigen::Quaterniond rotation_map = Eigen::Quaterniond::Identity();        // R_src_rest^T Q_src Q_tgt^T R_tgt_rest
};

// A body orientation of the target that follows a source body: R_tgt = R_src(t) M with
// M = R_src_rest^T Q_src Q_tgt^T R_tgt_rest (Q = the rest reference frame): the source's
// rotation since its rest pose applied to the target's rest orientation, about the facing
// direction.
struct IkOrientationTask {
  std::string name;
  int target_body = -1;
  int source_body = -1;
  double weight = 1.0;
  Eigen::Quaterniond rotation_map = Eigen::Quaterniond::Identity();  // M
};

// The root: position from `position_source` (default the source root), orientation from
// `orientation_source`: target root xy = s p.xy, z = target_rest_height + s (z - source_rest_height),
// R_root = R_ref Q_tgt^T R_tgt_root_rest with R_ref = R_src_o(t) R_src_o_rest^T Q_src (its yaw
// only when upright).
struct IkRootTask {
  double scale = 1.0;            // resolved root scale (xy and height changes)
  double position_weight = 10;
  double heading_weight = 5;     // world z component of the orientation error
  double tilt_weight = 2;        // world x, y components
  bool upright = false;          // true: the target stays upright (heading only), e.g. quadrupeds
  int position_source = 0, orientation_source = 0;  // source bodies
  double source_rest_height = 0, target_rest_height = 0;  // root heights above the ground at rest
  Eigen::Quaterniond source_map = Eigen::Quaterniond::Identity();  // R_src_o_rest^T Q_src
  Eigen::Quaterniond target_map = Eigen::Quaterniond::Identity();  // Q_tgt^T R_tgt_root_rest
};

struct IkOptions {
  int iterations = 4;                 // Gauss-Newton steps per frame (warm-started)
  int first_frame_iterations = 40;    // from the rest pose
  double step_tolerance = 1e-5;       // stop a frame's steps when max |dq| falls below
  // Regularisation (raised from 1e-4 / 2e-3, issue #22: with 1e-4 a joint at a limit or a
  // straight knee acted as a singularity and the converged frame-to-frame solution spiked).
  double damping = 1e-2;              // lambda (Levenberg-Marquardt)
  double posture_weight = 2e-3;       // toward the rest posture, per joint dof
  double smoothness_weight = 1e-2;    // toward the previous frame, per joint dof
  // A Ground task's orientation weight times this while its source foot is in swing: the target
  // ankle's range cannot follow a human toe-off's pitch, and at full weight the rest of it went
  // into the knee (issue #22). 1: no change.
  double swing_orientation_factor = 0.3;
  double velocity_limit = 20.0;       // rad/s (m/s for slides) per joint dof; <= 0: none
  bool self_collision = true;
  double collision_margin = 0.005;    // m: penetrating contacts are pushed apart to this distance
  double collision_weight = 200;
  int collision_rounds = 3;           // solve-and-recheck rounds per frame
  bool ground = true;                 // unilateral ground task + final vertical shift
  double ground_weight = 200;
  // On stance frames the ground rule puts the lowest foot on z = 0, not the lowest stance foot
  // (a landing foot that reaches the ground before its source foot's stance flag is not lifted by
  // extra stance-round steps on just those frames, issue #22). false: the lowest stance foot.
  bool ground_from_lowest_foot = true;
  double flight_shift_decay = 0.5;    // per frame, of the last stance shift while no foot is in stance
  bool source_ground_from_clip = true;  // the source's ground = its lowest foot height in the clip
  int source_contact_smoothing = 1;   // stance flags: a frame's flag is the majority over +-this
};

// Everything the retargeter does for one (source, target) pair, resolved to body indices.
struct IkConfig {
  IkRootTask root;
  std::vector<IkPointTask> points;
  std::vector<IkOrientationTask> orientations;
  std::string rest_keyframe;          // target posture: this keyframe ("" = the character's rest pose)
  std::vector<double> rest_qpos;      // [nq] MJCF targets: the posture, on the ground (lowest geom at z = 0)
  double source_rest_ground = 0;      // lowest source foot body height in its rest pose
  ContactThresholds source_contact;   // stance detection on the source (its spec's thresholds)
  IkOptions options;
};

// The config for retargeting `source` motion to `target`, from the target spec's "ik" section
// (docs/ik.md; every field optional) with defaults: point tasks for the target end-effectors
// that share a name with a source end-effector (or are named by the spec's "correspondence" as
// the image of one), Ground for those on a source foot, Anchor otherwise. Throws SpecError
// naming the spec file and the field for an unknown body, end-effector or value.
IkConfig make_ik_config(const LoadedCharacter& source, const LoadedCharacter& target);

// What the solver tracks for one clip, per frame (make_ik_targets).
struct IkTargets {
  int frames = 0;
  double fps = 30;
  double source_ground = 0;                        // z of the source's ground (0 unless from the clip)
  std::vector<Eigen::Vector3d> root_position;      // [T] world
  std::vector<Eigen::Quaterniond> root_rotation;   // [T] world
  std::vector<Eigen::Vector3d> point;              // [T, P] world (Ground) or relative vector (Anchor)
  std::vector<Eigen::Quaterniond> point_rotation;  // [T, P] world (tasks with orientation_weight > 0)
  std::vector<Eigen::Quaterniond> orientation;     // [T, O] world
  std::vector<uint8_t> stance;                     // [T, P] 1: a Ground task's source foot is in contact
};
// Throws std::invalid_argument for an empty motion or poses of the wrong size.
IkTargets make_ik_targets(const Character& source, const IkConfig& config, const Motion& motion);

// The yaw [T] that turns Ground point task i's rest offset (the target foot's offset from the
// source foot) at each frame: on stance frames the source foot's own heading foot_yaw[t * P + i];
// in swing the root's heading root_yaw[t] plus the foot-root difference interpolated (the short
// way round) between the stance frames before and after, held before the first and after the
// last stance frame (the root's heading when the foot is never in stance). A foot's heading is
// ill-conditioned as its forward axis turns vertical at toe-off (and flips by 180 degrees when
// a runner's heel kicks up): it swung the offset by up to 80 degrees within 4 frames, the main
// source of the IK result's jerk (issue #22).
std::vector<double> ground_offset_yaws(const std::vector<double>& foot_yaw, const std::vector<double>& root_yaw,
                                       const std::vector<uint8_t>& stance, int point, int num_points);

// What retargeting one clip measured.
struct IkReport {
  int frames = 0;
  // Position errors of the primary point tasks (metres; Anchor tasks: of the relative vector).
  double ee_error_mean = 0, ee_error_p95 = 0, ee_error_max = 0;
  std::vector<double> ee_errors;       // [frames * num primary tasks], frame-major
  // Jitter: sum over frames and primary tasks of |x(t+1) - 2 x(t) + x(t-1)| of the output's
  // tracked points over the same sum of their targets (1: as smooth as the scaled source).
  double jitter_ratio = 0;
  int64_t joint_frames = 0;            // frames * limited joints
  int64_t limit_hits = 0;              // output joint values at a limit (within 1e-6)
  int64_t limit_violations = 0;        // outside a limit by more than 1e-9 (always 0)
  int frames_with_penetration_before = 0;  // self-contacts with distance < 0 before the collision task
  int frames_with_penetration = 0;     // ... remaining in the output
  double max_penetration = 0;          // m, deepest remaining self-penetration
  int stance_frames = 0;               // frames with a source foot in stance
  double max_stance_gap = 0;           // m: over stance frames, lowest stance foot's height above z = 0
  double min_lowest_z = 0;             // m: lowest collision geom over the clip (>= 0 up to rounding)
  int nonfinite_steps = 0;             // steps rejected because the solve gave NaN/Inf
  double seconds = 0;                  // wall time of retarget()
  double cpu_seconds = 0;              // CPU time of the calling thread during retarget()
  // Frames per second per core: frames / cpu_seconds (wall time when the CPU clock is unavailable).
  double frames_per_second() const {
    const double s = cpu_seconds > 0 ? cpu_seconds : seconds;
    return s > 0 ? frames / s : 0;
  }
};

struct IkResult {
  Motion motion;                       // on the target character, at the source's fps
  std::vector<double> qpos;            // [frames, nq] MJCF targets (empty for skeleton targets)
  int nq = 0;
  IkReport report;
};

// Retargets clips of one source character to one target character. Holds one MjcfData and
// every scratch buffer (sized in the constructor): retarget() does not allocate per frame. Not
// thread-safe: one retargeter per thread. Both characters must outlive it.
class IkRetargeter {
 public:
  IkRetargeter(const LoadedCharacter& source, const LoadedCharacter& target);
  IkRetargeter(const LoadedCharacter& source, const LoadedCharacter& target, IkConfig config);
  ~IkRetargeter();
  IkRetargeter(IkRetargeter&&) noexcept;
  IkRetargeter& operator=(IkRetargeter&&) noexcept;

  // Throws std::invalid_argument("IkRetargeter::retarget: ...") for an empty motion, fps <= 0
  // or poses with the wrong number of joint values.
  IkResult retarget(const Motion& source_motion);
  const IkConfig& config() const;
  bool target_is_mjcf() const;

  struct Impl;

 private:
  std::unique_ptr<Impl> impl_;
};

// One-shot helper: make_ik_config + IkRetargeter::retarget.
IkResult retarget_motion(const LoadedCharacter& source, const LoadedCharacter& target, const Motion& source_motion);

// The posture the retargeter treats as a character's rest (kinematics/ik/ik_reference_pose.cpp):
// MJCF characters and skeletons whose zero pose is already a T-pose like the built-in human's
// (every bone within 10 degrees) -> Character::rest_pose(); other skeletons (the Bandai Namco
// capture's zero pose is a straight line) -> a T-pose built from the built-in human's bone
// directions, with the twist of the nearest frame of the character's own source clip, standing
// on z = 0.
Pose ik_reference_pose(const LoadedCharacter& character);

// --- pieces exposed for tests and benchmarks ---

// Point Jacobian of a world point on MuJoCo body `mj_body` after mj_kinematics on `data`:
// jacp [3, nv] row-major (d point / d qvel), jacr [3, nv] (world angular velocity), either may
// be null; the columns off the body's chain are zeroed. Matches mj_jacBody / mj_jac.
void ik_point_jacobian(const MjcfModel& model, const MjcfData& data, int mj_body, const Eigen::Vector3d& point,
                       double* jacp, double* jacr);

// x = argmin 0.5 x^T H x - g^T x subject to lo <= x <= hi (lo <= 0 <= hi), H [n, n] row-major
// symmetric positive definite, by a primal active-set method (start x = 0, equality-constrained
// Cholesky solves, blocking steps, release by multiplier sign). `work` holds at least
// n * n + 4 n doubles, `state` n ints (0 free, -1 at lo, +1 at hi on return). Returns the number
// of solves, or -1 if H is not positive definite on the free set (x is then 0).
int ik_box_qp(int n, const double* H, const double* g, const double* lo, const double* hi, double* x, double* work,
              int* state);

}  // namespace mf::kin
