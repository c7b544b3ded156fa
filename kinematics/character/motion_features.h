// The per-frame motion representation x_t = [p_t ; r_t ; v_t ; c_t] (MoReFlow sec. 3, after
// the paper's x_t = [p_t ; r_t ; v_t] plus foot contacts) for any Character, encode/decode,
// normalisation statistics and window extraction.
//
// Layout of one frame (offsets from FeatureLayout; docs/kinematics.md lists every character):
//   p  [3 (B-1)]  body positions relative to the root, in the root's heading frame (yaw removed),
//                 bodies 1..B-1 in body order, metres
//   r  [6 + ...]  root tilt (reference frame with the heading removed) in 6-D, then per joint:
//                 Ball 6-D of the local rotation, Hinge angle (rad), Slide position (m)
//   v  [5]        root linear velocity in the heading frame (vx, vy, vz; m/s), yaw rate (rad/s),
//                 root height (m)
//   c  [F]        foot contact flags (0/1), one per foot body
// 6-D is the first two columns of the rotation matrix (rotation.h). Velocities are forward
// differences, v_t = Rz(-yaw_t) (x_{t+1} - x_t) fps and yaw_rate_t = wrap(yaw_{t+1} - yaw_t) fps,
// the last frame repeating the one before, so that decoding (integrating from a start) gives back
// the root trajectory exactly. Heading and tilt come from the character's reference frame
// R_ref = root_rotation * root_reference() (character.h).
//
// A foot is in contact when its body's height is below ContactThresholds::height and its speed
// (forward difference, last frame backward) below ContactThresholds::speed.
//
// Not here: condition features (conditions.h), dataset files (a later issue).
#pragma once
#include <string>
#include <vector>

#include <nlohmann/json.hpp>

#include "core/tensor.h"
#include "kinematics/character/character.h"
#include "kinematics/character/spec.h"

namespace mf::kin {

struct FeatureLayout {
  int num_bodies = 0;
  int position_offset = 0;        // p: body b >= 1 at position_offset + 3 (b - 1)
  int root_tilt_offset = 0;       // 6
  std::vector<int> joint_offset;  // [num joints] first feature of each joint's rotation
  std::vector<int> joint_width;   // [num joints] 6 (Ball) or 1 (Hinge, Slide)
  int rotation_offset = 0, rotation_count = 0;  // r block (root tilt included)
  int root_velocity_offset = 0;   // vx, vy, vz
  int yaw_rate_offset = 0;
  int root_height_offset = 0;
  int contact_offset = 0, contact_count = 0;
  int dim = 0;
  std::vector<std::string> names;  // [dim] e.g. "p.Spine.x", "r.root_tilt.3", "r.Spine.0", "v.vx", "c.Foot_L"

  // Feature index of body b's position component axis (b >= 1); -1 for the root (it is the origin).
  int position_index(int body, int axis) const { return body <= 0 ? -1 : position_offset + 3 * (body - 1) + axis; }
};

FeatureLayout make_feature_layout(const Character& character);

// The layout as the Markdown lines of docs/kinematics.md ("moreflow inspect" prints them):
//   D = 195.
//   - p (x y z each): 0 Spine, 3 Chest, ...
//   - r: 60 root_tilt(6), 66 Spine(6), ... (hinges and slides: offset and name)
//   - v: 186 vx, 187 vy, 188 vz, 189 yaw_rate, 190 root_height
//   - c: 191 Foot_L, ...
// Each line ends with '\n'; a blank line separates "D = ..." from the list.
std::string feature_layout_summary(const Character& character, const FeatureLayout& layout);

// Motion -> features [T, D], double and float. Throws std::invalid_argument for an empty motion
// or poses with the wrong number of joint values.
TensorD encode_motion_double(const Character& character, const Motion& motion, const ContactThresholds& contact);
Tensor encode_motion(const Character& character, const Motion& motion, const ContactThresholds& contact);

// Where decoding starts: world root xy and heading at frame 0.
struct TrajectoryStart {
  double x = 0, y = 0, yaw = 0;
};
// The root's world heading and xy at frame 0 of a motion (to decode back onto it).
TrajectoryStart trajectory_start(const Character& character, const Motion& motion);

// Features [T, D] (float or double, contiguous or not) -> Motion: integrates the root velocity
// and yaw rate from `start`, root height from v, tilt and joint rotations from r (6-D by
// Gram-Schmidt). `fps` is the motion's frame rate. Limited hinge and slide joints are clamped
// into their range (a decoder's output may overshoot it; a robot cannot).
Motion decode_motion(const Character& character, const Tensor& features, double fps, const TrajectoryStart& start = {});
Motion decode_motion(const Character& character, const TensorD& features, double fps, const TrajectoryStart& start = {});
// The root state one frame past the last of features [T, D] integrated from `start` as
// decode_motion integrates it: decoding consecutive pieces of a clip, each from the state after
// the one before, gives the whole clip's trajectory (a stream decodes this way).
TrajectoryStart trajectory_after(const Character& character, const Tensor& features, double fps,
                                 const TrajectoryStart& start);
// World body positions straight from p and the integrated root trajectory: [T][num_bodies].
std::vector<std::vector<Eigen::Vector3d>> decode_world_positions(const Character& character, const TensorD& features,
                                                                 double fps, const TrajectoryStart& start = {});

// --- normalisation (saved with the dataset) ---

struct FeatureStats {
  std::vector<double> mean;  // [D]
  std::vector<double> std;   // [D], channels with std < min_std get 1 (kept in their units)
  nlohmann::json to_json(const FeatureLayout* layout = nullptr) const;  // names included when given
  static FeatureStats from_json(const nlohmann::json& j, const std::string& origin);  // throws naming origin
};
// Mean and (population) standard deviation over every frame of every clip ([T_i, D] each).
FeatureStats compute_feature_stats(const std::vector<Tensor>& clips, double min_std = 1e-3);
void save_feature_stats(const FeatureStats& stats, const std::string& path, const FeatureLayout* layout = nullptr);
FeatureStats load_feature_stats(const std::string& path);
// (x - mean) / std and x * std + mean over the last axis (plain, no autograd; [..., D]).
Tensor normalize_features(const Tensor& x, const FeatureStats& stats);
Tensor denormalize_features(const Tensor& x, const FeatureStats& stats);

// --- windows ---

// Start frames of all `window`-frame windows of a `num_frames` clip: 0, stride, 2 stride, ...
// while start + window <= num_frames.
std::vector<int> window_starts(int num_frames, int window = 32, int stride = 1);
// [T, D] -> [N, window, D] (copies; N may be 0).
Tensor extract_windows(const Tensor& features, int window = 32, int stride = 1);
TensorD extract_windows(const TensorD& features, int window = 32, int stride = 1);

}  // namespace mf::kin
