// Procedural human motion on the built-in human skeleton (assets/skeletons/human.bvh): the
// default data a fresh user trains on when there is no motion capture. docs/datasets.md ("Procedural human
// motion") has the model and measured quality numbers.
//
// A clip is planned first and posed per frame:
// - locomotion (walk, run, turn, side-step, backward, crouch-walk): a root path (speed,
//   curvature), a gait phase (cadence and duty factor from the speed), a footstep planner that
//   places each stance's foothold where it minimises the peak leg extension, and per foot a
//   timeline of stances (the toe or heel joint held fixed in world space, the foot pitching
//   about it: heel rocker, flat, toe rocker) and swings (the foot lifted vertically before it
//   moves, set down vertically after); pelvis bob, sway and rotation from the phase, lowered
//   where a leg cannot reach; legs by analytic two-bone IK (hip, knee, ankle) to the planned
//   ankle; counter-phase arm swing; trunk counter-rotation; head stabilised on the path.
// - jump: countermovement, propulsion, ballistic flight and landing, feet planted on the ground.
// - gestures (wave-left/right/both, reach, punch, lift-box, clap), standing or over a walk:
//   hand targets from minimum-jerk keyframes, arms by two-bone IK with an elbow pole, blended
//   in and out of the idle/swing arm pose; squat and trunk flexion for low targets.
// Everything is a pure function of SynthParams (and their seed): the same params give the
// same bits.
//
// Conventions: the character's world frame (Z up, X forward, metres); the ground is z = 0 at
// the toe joints of a flat, planted foot (the spec's standing_root_height convention), so the
// ankle of a flat foot is 6 cm up and a foot in stance has its Toes_* joint at z = 0.
//
// Not here: writing datasets (kinematics/dataset/dataset.h reads the clips.csv written here), IK to
// other characters.
#pragma once
#include <cstdint>
#include <filesystem>
#include <stdexcept>
#include <string>
#include <string_view>
#include <vector>

#include "kinematics/formats/bvh.h"
#include "kinematics/character/character.h"
#include "kinematics/character/skeleton_character.h"

namespace mf::kin {

// Bad synthesiser input (unknown kind, out-of-range parameter, wrong skeleton).
struct SynthError : std::invalid_argument {
  using std::invalid_argument::invalid_argument;
};

enum class SynthKind : uint8_t {
  Walk, Run, Turn, SideStep, Backward, Jump, CrouchWalk,            // locomotion
  WaveLeft, WaveRight, WaveBoth, Reach, Punch, LiftBox, Clap,       // upper body
};
constexpr int kNumSynthKinds = 14;
enum class SynthCategory : uint8_t { Locomotion, UpperBody };

// "walk", "run", "turn", "side-step", "backward", "jump", "crouch-walk", "wave-left",
// "wave-right", "wave-both", "reach", "punch", "lift-box", "clap".
const char* synth_kind_name(SynthKind kind);
SynthKind parse_synth_kind(std::string_view name);  // throws SynthError listing the names
SynthCategory synth_kind_category(SynthKind kind);
const char* synth_category_name(SynthCategory category);  // "locomotion", "upper-body"
bool is_gesture(SynthKind kind);  // the upper-body kinds

// Whether a gesture is performed standing or over a walk.
enum class SynthWalking : uint8_t { Random, Stand, Walk };
struct SynthRequest {
  SynthKind kind = SynthKind::Walk;
  SynthWalking walking = SynthWalking::Random;  // gestures only
};
// A comma-separated list of kinds; a gesture may carry "+walk" or "+stand" ("wave-left+walk");
// the groups "all", "locomotion" and "upper-body" expand to their kinds. Throws SynthError.
std::vector<SynthRequest> parse_synth_kinds(std::string_view list);

// Everything one clip depends on. draw_synth_params() fills them at random from a seed; a test
// or a user may set any of them. `seed` still drives the small variations (gait phase, sway
// amplitudes, timing jitter) so that params + seed give the clip exactly.
struct SynthParams {
  SynthKind kind = SynthKind::Walk;
  bool walking = false;        // gestures: the legs and root walk at `speed`
  uint64_t seed = 0;
  double seconds = 6.0;        // duration (>= 2)
  double fps = 30.0;
  double heading = 0;          // initial facing yaw, rad
  // Locomotion. speed: m/s along the path (walk 0.5-2.0, run 2.0-3.5, side-step 0.3-0.8,
  // backward 0.4-1.2, crouch-walk 0.4-1.2; a walking gesture 0.5-1.5). curvature: 1/m, + turns
  // left; a walk/run/... drifts with this constant curvature, a turn reaches it (its peak) in
  // smooth turn segments alternating with straight ones (turn_sign_changes: S-bends).
  double speed = 1.2;
  double curvature = 0;
  bool turn_sign_changes = false;
  double crouch_depth = 0;     // crouch-walk: pelvis lowered by this (m, 0.15-0.35)
  int side = 1;                // side-step direction; reach/punch arm: +1 left, -1 right, 0 both
  double arm_swing = 1.0;      // arm swing amplitude scale
  // Jump: count, apex height of the pelvis above take-off (m), forward distance per jump (m).
  int jumps = 1;
  double jump_height = 0.25;
  double jump_distance = 0.3;
  // Gestures: repetitions (wave cycles, claps, punches, reaches), target height (reach: wrist
  // height in m; lift-box: box height), target distance forward of the shoulders (m).
  int repetitions = 3;
  double target_height = 1.2;
  double target_distance = 0.45;
};

// Random parameters for a kind from a seed (the ranges above), for `seconds` at `fps`.
SynthParams draw_synth_params(SynthKind kind, SynthWalking walking, uint64_t seed, double seconds = 6.0,
                              double fps = 30.0);
// Checks ranges; throws SynthError naming the field, the range and the value.
void validate_synth_params(const SynthParams& params);

// The human character the synthesiser animates: load_character_by_name("human") as a
// SkeletonCharacter. synthesize_motion() accepts any SkeletonCharacter with the human's joint
// names and axes (Hips, Spine, Chest, Neck, Head, Shoulder_L, UpperArm_L, LowerArm_L, Hand_L,
// UpperLeg_L, LowerLeg_L, Foot_L, Toes_L and the _R side) and throws SynthError otherwise.
Motion synthesize_motion(const SkeletonCharacter& human, const SynthParams& params);

// "wave-left", "wave-left+walk" (a walking gesture), "walk", ...
std::string synth_kind_label(const SynthParams& params);
// The planned mean horizontal root speed (m/s): locomotion speed, jump distance per second, 0
// for a standing gesture.
double synth_planned_speed(const SynthParams& params);

struct SynthClip {
  std::string name;            // "s<seed>_<index>_<label>", also the file stem
  SynthParams params;
  SynthCategory category = SynthCategory::Locomotion;
  Motion motion;
};

// `count` clips cycling through `kinds` in order; clip i draws its params from seed
// split(i) of `seed`. Deterministic for (count, seed, kinds, seconds, fps).
std::vector<SynthClip> synthesize_clips(const SkeletonCharacter& human, int count, uint64_t seed,
                                        const std::vector<SynthRequest>& kinds, double seconds = 6.0,
                                        double fps = 30.0);

// The BVH of a motion on the skeleton's own hierarchy (same file layout as its source), with
// every Euler channel made continuous over time (equivalent angle triples and 360-degree
// unwrapping chosen nearest to the previous frame, so no channel jumps) and values rounded to
// 1e-5 (degrees, file units).
Bvh synth_motion_to_bvh(const SkeletonCharacter& human, const Motion& motion);
// In place: per joint with three rotation channels, replaces each frame's angles (a, b, c) by
// the equivalent triple (a, b, c) or (a + 180, 180 - b, c + 180), shifted by multiples of 360,
// closest to the previous frame. The rotation each row describes is unchanged.
void make_bvh_euler_continuous(Bvh& bvh);

// Writes <dir>/<name>.bvh for every clip and <dir>/clips.csv with the header
// name,category,kind,speed,duration,seed,frames,file (one row per clip; category is
// "locomotion" or "upper-body"; a dataset category list). Creates `dir`. Throws SynthError
// naming the path on an I/O failure.
void write_synth_clips(const SkeletonCharacter& human, const std::vector<SynthClip>& clips,
                       const std::filesystem::path& dir);
std::string synth_clips_csv(const std::vector<SynthClip>& clips);

// --- quality measures (used by the tests, `moreflow synth` and docs/datasets.md) ---

// Measured from world joint positions (forward kinematics) of a motion whose ground is z = 0.
struct MotionQuality {
  int frames = 0;
  double mean_root_speed = 0;        // m/s: mean horizontal root speed (forward differences)
  // Planted feet: over foot joints (Character::foot_bodies) below contact_height, the largest
  // horizontal speed (central differences, m/s), and how many joint-frames were in contact.
  double max_contact_slide = 0;
  int contact_joint_frames = 0;
  double min_foot_height = 0;        // m, lowest foot joint over the clip
  double max_joint_step_deg = 0;     // largest frame-to-frame rotation of any joint (local), deg
  // Per frame the largest joint jerk |third difference| * fps^3 over all bodies (m/s^3):
  // median, 90th and 99th percentile over frames (METRICS-NOTES: real capture 220 / 900 / 2000).
  double jerk_p50 = 0, jerk_p90 = 0, jerk_p99 = 0;
  std::vector<double> frame_jerk;    // [frames - 3] the per-frame values
  // Foot-sliding rules of METRICS-NOTES, fractions of frames flagged (any foot joint), with the
  // planted height of a joint = its lowest height in the clip:
  // strict: within 1 cm of planted height at t-1, t, t+1 and faster than 0.75 m/s on both sides;
  // loose: within 3 cm at t and t+1 and faster than 0.5 m/s between them.
  double slide_strict = 0, slide_loose = 0;
};
MotionQuality measure_motion_quality(const Character& character, const Motion& motion, double contact_height = 0.02);

}  // namespace mf::kin
