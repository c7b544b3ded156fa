// Internals of the motion synthesiser (kinematics/synth/synth.h), shared by synth.cpp (clip assembly,
// parameters, BVH/CSV output, quality measures), synth_locomotion.cpp (root path, footstep
// planner, foot timelines, pelvis, jumps) and synth_gestures.cpp (arm targets). Not a public
// API: nothing outside kinematics/synth*.cpp includes it.
//
// Frames: the world (X forward, Y left, Z up, metres). Every body's local frame at rest is
// aligned with the world (the human skeleton's rest pose is a T-pose with identity rotations),
// so a body's world rotation R_b is also "the rotation from its rest pose", and the local
// joint rotation written to the Pose is R_parent^T R_b. Side index 0 is left (sign +1), 1 is
// right (sign -1).
#pragma once
#include <Eigen/Core>
#include <Eigen/Geometry>
#include <array>
#include <vector>

#include "core/rng.h"
#include "kinematics/character/skeleton_character.h"
#include "kinematics/synth/synth.h"

namespace mf::kin::synth_detail {

using Vec3 = Eigen::Vector3d;
using Mat3 = Eigen::Matrix3d;
constexpr double kPi = 3.14159265358979323846;
constexpr double kGravity = 9.81;

inline double side_sign(int side) { return side == 0 ? 1.0 : -1.0; }
inline double clamp01(double s) { return s < 0 ? 0 : (s > 1 ? 1 : s); }
// Minimum-jerk ease 10 s^3 - 15 s^4 + 6 s^5 on [0, 1] (zero velocity and acceleration at both ends).
inline double min_jerk(double s) {
  s = clamp01(s);
  return s * s * s * (10 + s * (-15 + 6 * s));
}
// Cycloidal ease s - sin(2 pi s) / (2 pi): zero velocity and acceleration at both ends, peak
// jerk 4 pi^2 (vs 60 for min_jerk) per unit distance and unit time cubed.
double cycloid(double s);
// Ease-out 1 - (1 - s)^3 (1 + 3 s): starts at rest, ends slowly with zero velocity and acceleration.
double ease_out(double s);
// min_jerk of (x - a) / (b - a).
inline double ramp(double x, double a, double b) { return b > a ? min_jerk((x - a) / (b - a)) : (x >= b ? 1.0 : 0.0); }
inline double lerp(double a, double b, double s) { return a + (b - a) * s; }
inline Vec3 lerp(const Vec3& a, const Vec3& b, double s) { return a + (b - a) * s; }

Mat3 rot_x(double a);
Mat3 rot_y(double a);
Mat3 rot_z(double a);
// R = Rz(yaw) Ry(pitch) Rx(roll).
Mat3 rot_zyx(double yaw, double pitch, double roll);
// The smallest rotation taking unit vector a to unit vector b (angle limited to max_angle).
Mat3 rotation_between(const Vec3& a, const Vec3& b, double max_angle = kPi);
Vec3 normalized_or(const Vec3& v, const Vec3& fallback);

// Bone lengths and offsets of the human skeleton, in metres, rest (world-aligned) frames.
struct HumanGeometry {
  int hips = 0, spine = -1, chest = -1, neck = -1, head = -1;
  std::array<int, 2> clavicle{}, upper_arm{}, lower_arm{}, hand{}, upper_leg{}, lower_leg{}, foot{}, toes{};
  Vec3 spine_offset, chest_offset, neck_offset, head_offset;
  std::array<Vec3, 2> clavicle_offset, shoulder_offset, hip_offset;  // Shoulder_* from Chest, UpperArm_* from Shoulder_*, UpperLeg_* from Hips
  double thigh = 0, shank = 0, upper_arm_length = 0, forearm_length = 0, hand_length = 0;
  Vec3 toe_offset;    // Toes joint in the foot frame (0.13, 0, -0.06)
  Vec3 heel_offset;   // virtual heel point of the sole in the foot frame (same height as the toe joint)
  double ankle_height = 0;   // ankle above the ground with the foot flat (toe joint at z = 0)
  double stand_height = 0;   // Hips height standing straight on flat feet
  double leg_length() const { return thigh + shank; }
};
HumanGeometry human_geometry(const SkeletonCharacter& human);  // throws SynthError

// --- per-frame plan -------------------------------------------------------------------------

struct FootState {
  Vec3 ankle = Vec3::Zero();  // target of the Foot_* joint
  double yaw = 0;             // foot heading
  double pitch = 0;           // toes up positive: R_foot = Rz(yaw) Ry(-pitch)
  double toe_flat = 0;        // 1: the Toes_* segment lies flat (toe-rocker), 0: straight with the foot
  bool in_contact = false;
};

// Where an arm's hand should be (world), used by the gesture planner; blended with the swing pose.
struct ArmGoal {
  Vec3 wrist = Vec3::Zero();     // Hand_* joint target
  Vec3 pole = Vec3(-1, 0, -1);   // direction the elbow should point
  Vec3 hand_dir = Vec3(0, 0, -1);  // direction of the hand segment
  double clavicle_elevation = 0; // rad
  double clavicle_protraction = 0;
};

struct FramePlan {
  Vec3 pelvis = Vec3::Zero();
  double pelvis_yaw = 0, pelvis_pitch = 0, pelvis_roll = 0;  // Hips world rotation Rz Ry Rx
  double torso_yaw = 0, torso_pitch = 0, torso_roll = 0;     // Spine + Chest relative to the pelvis
  double gaze_yaw = 0, gaze_pitch = 0;                       // head world heading and pitch (+ = down)
  // The body frame gestures are defined in: origin on the ground, heading body_yaw.
  Vec3 body_origin = Vec3::Zero();
  double body_yaw = 0;
  std::array<FootState, 2> foot;
  // Swing arm pose: shoulder flexion (+ forward), elbow flexion, abduction (rad).
  std::array<double, 2> arm_swing{}, elbow_flex{}, arm_abduction{};
  std::array<ArmGoal, 2> goal;      // gesture goal, world
  std::array<double, 2> goal_weight{};  // 0 = swing pose, 1 = goal
};

// --- foot timelines -------------------------------------------------------------------------

enum class PitchShape : uint8_t { MinJerk, EaseOut, Hold };
struct PitchKey {
  double t = 0, pitch = 0;
  PitchShape shape = PitchShape::MinJerk;  // of the segment from the previous key to this one
};
// One contact of a foot: its toe joint held at `toe` (z = 0), the foot yawed `yaw`, pitching by
// `keys` (first key at t_on, last at t_off) about the heel (pitch > 0) or the toe (pitch <= 0).
struct Stance {
  double t_on = 0, t_off = 0;
  Vec3 toe = Vec3::Zero();
  double yaw = 0;
  std::vector<PitchKey> keys;
};
// How the foot travels between two stances.
struct SwingStyle {
  double clearance = 0.06;  // m, peak lift of the sole
  double lift_time = 0.05;  // s: vertical lift before the foot moves horizontally
  double set_time = 0.05;   // s: vertical set-down after it stops
  bool flight = false;      // jump: the sole follows the pelvis height above take-off
  double flight_base = 0;   // jump: pelvis height at take-off and landing
};
struct FootTimeline {
  std::vector<Stance> stances;   // in time order, non-overlapping
  std::vector<SwingStyle> swings;  // [stances - 1]: swing i goes from stance i to i + 1
};
double stance_pitch(const Stance& s, double t);
// The foot state at time t (pelvis_z: the planned pelvis height at t, for flight swings).
FootState evaluate_foot(const HumanGeometry& g, const FootTimeline& line, double t, double pelvis_z);
// Ankle position of a foot with its toe joint at `toe`, yaw, pitch (pivoting as in Stance).
Vec3 ankle_from_toe(const HumanGeometry& g, const Vec3& toe, double yaw, double pitch);

// --- planners -------------------------------------------------------------------------------

// Fills pelvis, torso, gaze, body frame, feet and swing arm pose for every frame.
// Locomotion kinds (and walking gestures) and standing (for standing gestures and jumps'
// neighbours) are in synth_locomotion.cpp.
void plan_locomotion(const HumanGeometry& g, const SynthParams& p, Rng& rng, std::vector<FramePlan>& plan);
void plan_standing(const HumanGeometry& g, const SynthParams& p, Rng& rng, std::vector<FramePlan>& plan);
void plan_jumps(const HumanGeometry& g, const SynthParams& p, Rng& rng, std::vector<FramePlan>& plan);
// Gesture goals (and the squat / trunk flexion / gaze they need) over an existing plan.
void plan_gesture(const HumanGeometry& g, const SynthParams& p, Rng& rng, std::vector<FramePlan>& plan);

// Lowers the pelvis where a leg cannot reach its ankle target (with the knee at least slightly
// bent): per frame the needed drop, dilated and blurred over time so the result is smooth and
// never less than needed.
void lower_pelvis_to_reach(const HumanGeometry& g, std::vector<FramePlan>& plan, double fps);

// Hip joint position for a pelvis pose.
Vec3 hip_position(const HumanGeometry& g, const FramePlan& f, int side);
Mat3 pelvis_rotation(const FramePlan& f);

// --- posing ---------------------------------------------------------------------------------

// Two-bone IK of a leg: hip H, ankle target A (clamped to reach), knee direction hint. Writes
// the thigh and shank world rotations (hinge = knee axis, local +y).
void leg_two_bone(const Vec3& hip, const Vec3& ankle, const Vec3& knee_hint, double thigh, double shank, Mat3& r_thigh,
                  Mat3& r_shank);
// Two-bone IK of an arm: shoulder S, wrist target W (clamped), elbow pole. Left arm bones lie
// along +y at rest, right along -y; the elbow hinge is local z.
void arm_two_bone(int side, const Vec3& shoulder, const Vec3& wrist, const Vec3& pole, double upper, double fore,
                  Mat3& r_upper, Mat3& r_fore);

// The pose of one frame.
Pose pose_from_plan(const SkeletonCharacter& human, const HumanGeometry& g, const FramePlan& f);

}  // namespace mf::kin::synth_detail
