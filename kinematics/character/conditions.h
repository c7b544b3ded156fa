// Condition features Phi(x, c) (MoReFlow appendix A.4): five families, each aggregated over a
// window by the mean, in two forms that agree —
//   plain:          on a Motion (decoded or source), double precision, forward kinematics;
//   differentiable: on the decoder's normalised feature tensor [B, W, D], built from core ops
//                   (de-normalise, slice channels, cumsum over time, mean), for the feature
//                   loss that back-propagates through the frozen target decoder.
//
// Per window of W frames starting at s (frames s..s+W-1; v_t, yaw rate as in motion_features.h):
//   root-vel          [vx vy vz wx wy wz]: mean_t v_t (heading frame, m/s); wz = mean_t yaw_rate_t;
//                     wx, wy = wrap(roll_{s+W-1} - roll_s) fps / (W-1), likewise pitch, with the
//                     root tilt's up axis u (heading frame): roll = atan2(-u_y, u_z),
//                     pitch = atan2(u_x, u_z) (rad/s; 0 for W = 1). x forward, root-aligned frame.
//   root-vel-planar   [vx vy wz]
//   local-ee:<set>    per end-effector e: mean_t Rz(-yaw_t)(x_e - x_anchor) / limb_length (3 each)
//   world-ee:<set>    per e: mean_t Rz(-yaw_s)(x_e,t - o_s), o_s = (root x_s, root y_s, 0): the
//                     window-start root frame, metres, not normalised (3 each)
//   world-xy          mean_t of the root's xy in the window-start frame, Rz(-yaw_s)(x_t - x_s)_xy
//   world-z           mean_t root height
//   null              nothing (0 dims)
// The differentiable form gets yaw_t - yaw_s and x_t - x_s by an exclusive cumsum of the yaw
// rate and of the heading-rotated velocity, divided by fps.
//
// Names: "<family>[:<set>[><target set>]]". A set is a limb ("both-arms") or one end-effector
// ("right-hand") of the spec. For a (human -> target) pair the target's set is the part after
// '>' if given, else the target spec's correspondence entry for the set, else the target's set
// of the same name, else each end-effector mapped through the correspondence.
#pragma once
#include <string>
#include <vector>

#include "core/tensor.h"
#include "kinematics/character/character.h"
#include "kinematics/character/motion_features.h"
#include "kinematics/character/spec.h"

namespace mf::kin {

enum class ConditionFamily { Null, RootVel, RootVelPlanar, LocalEE, WorldEE, WorldXY, WorldZ };
const char* condition_family_name(ConditionFamily f);  // "root-vel", ...

// One side of a condition: the family plus the end-effectors it reads.
struct ConditionTerm {
  ConditionFamily family = ConditionFamily::Null;
  std::vector<int> end_effectors;  // indices into Character::end_effectors() (LocalEE, WorldEE)
  int dim() const;
  // Column names of the Phi vector: "vx", ..., "left-hand.x", ...
  std::vector<std::string> column_names(const Character& character) const;
};

// "local-ee:right-arm>front-right-leg" -> family LocalEE, set "right-arm", target "front-right-leg".
struct ConditionName {
  ConditionFamily family = ConditionFamily::Null;
  std::string set;         // empty for families without end-effectors
  std::string target_set;  // empty unless '>' was given
};
ConditionName parse_condition_name(const std::string& name);  // throws std::invalid_argument

// The end-effector names of a set (limb or end-effector) in a spec; empty when there is none.
std::vector<std::string> spec_set_members(const CharacterSpec& spec, const std::string& set);

// A named condition for a (source = human, target) pair.
struct PairCondition {
  std::string name;
  ConditionTerm source;
  ConditionTerm target;
};
// `names` empty: the target spec's "conditions" list (or null, root-vel, root-vel-planar,
// world-xy, world-z when it has none); "null" is added first when missing. Throws SpecError
// naming the target spec and the condition when a set cannot be resolved.
std::vector<PairCondition> build_condition_set(const LoadedCharacter& source, const LoadedCharacter& target,
                                               const std::vector<std::string>& names = {});
// The term a name stands for on one character, seen as the target of human -> character.
ConditionTerm resolve_condition(const LoadedCharacter& character, const std::string& name);

// --- plain form ---

// Phi over every window (window_starts(T, window, stride)) of a motion: [N, dim].
TensorD condition_windows(const Character& character, const Motion& motion, const ConditionTerm& term, int window = 32,
                          int stride = 1);
// Phi of the single window [start, start + window).
std::vector<double> condition_window(const Character& character, const Motion& motion, const ConditionTerm& term,
                                     int start, int window);

// The CSV `moreflow features` prints: a header "window,start_frame,<column_names>" (root-vel:
// window,start_frame,vx,vy,vz,wx,wy,wz), then one row per window of condition_windows, numbers in
// the shortest form that reads back to the same double. Throws std::invalid_argument for a
// window or stride below 1 or a motion shorter than one window.
std::string condition_csv(const Character& character, const Motion& motion, const ConditionTerm& term, int window = 32,
                          int stride = 1);

// --- differentiable form ---

// normalized: [B, W, D] (D = layout dim); stats: the dataset's; returns [B, dim]. Gradients
// flow to `normalized`. Instantiated for float and double.
template <class T>
BasicTensor<T> condition_features(const BasicTensor<T>& normalized, const FeatureStats& stats, const Character& character,
                                  const ConditionTerm& term, double fps);

}  // namespace mf::kin
