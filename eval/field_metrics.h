// The metrics robotics retargeting papers report, beside FID / DIV / ALI / NAT (issue #17;
// docs/eval.md "Field metrics"). All per frame of a retargeted clip, the ground at z = 0 (every
// dataset stands on it), thresholds in FieldThresholds:
//
//   foot height h_f(t)  MJCF robots: the lowest point of the collision geoms (contype or
//                       conaffinity nonzero; all geoms if none collides) of the MuJoCo subtree of
//                       foot body f (a site-foot: of the body the site sits on), from MuJoCo's
//                       geometry after mj_kinematics — boxes, capsules, spheres, cylinders,
//                       ellipsoids exactly, meshes from their vertices (mjcf_geom_lowest_z).
//                       Skeletons (no geometry): the foot joint's height minus its ground
//                       clearance c_f (naturalness.h: its height above the lowest foot joint in
//                       the reference standing pose) minus the sole offset s: how high the
//                       lowest foot joint sits when planted (a joint centre is above the floor:
//                       4.2 cm for the Bandai capture's toes), the median over reference clips
//                       of each clip's lowest foot joint height (sole_clearances). A foot of a
//                       contact pair is the lowest of the foot joints at or below the pair's body.
//   contact(f, t)       NAT's rule (naturalness.h; ../shared/METRICS-NOTES.md): foot body f's
//                       origin stays within contact_height (1 cm) of its planted height (its
//                       lowest origin height in the clip) at t-1, t and t+1.
//   penetration         share of frames with min_f h_f(t) < -penetration (1 cm), and the
//                       maximum depth max_t max(0, -min_f h_f(t)) (m).
//   foot sliding        share of frames t >= 1 where some foot f with contact(f, t) moved more
//                       than `slide` (1 cm) horizontally since t-1: |xy_f(t) - xy_f(t-1)| (the
//                       foot body's origin), and the largest such move over contact frames (m).
//                       At 30 fps, 1 cm per frame = 0.3 m/s (NAT's slide test: 0.75 m/s on both
//                       sides of t).
//   contact kept        over FootPairs (a target foot and the source feet that drive it: the
//                       IK config's ground tasks, kin::make_ik_config) and frames where a source
//                       foot of the pair is in contact (NAT's rule, on the source clip), the
//                       share where the target foot's h is at most contact_kept (2 cm).
//   joint limit         share of frames with a limited hinge / slide joint outside
//                       [lower - tol, upper + tol] (MJCF <joint range>); tol = 1e-4 rad / m,
//                       above the float rounding of a stored value clamped to its limit. NaN
//                       (n/a) for a character without limited joints (skeletons).
//   joint velocity      share of frames t >= 1 (denominator: frames with a previous frame) where
//                       some joint moves faster than joint_velocity_limit: |q_t - q_{t-1}| fps for
//                       hinges (rad/s) and slides (m/s), the angle of q_{t-1}^-1 q_t times fps for
//                       ball joints (skeletons included). MJCF has no velocity-limit field: one
//                       limit for every joint, by default 20 rad/s — the IK baseline's own
//                       per-dof velocity box (kin::IkOptions::velocity_limit), not a datasheet
//                       value; `moreflow eval --joint-velocity-limit` changes it.
//   self-collision      share of frames with a contact between two geoms of the robot (MuJoCo's
//                       mj_collision: contype / conaffinity, the model's <exclude> pairs and its
//                       parent-child filter apply; parent-child pairs are also skipped here
//                       whatever the model's flags) deeper than self_collision_depth (0: any
//                       overlap, MuJoCo distance < 0; the IK report's rule). NaN (n/a) for
//                       skeletons.
//
// Not here: a whole-body ground test (only feet are judged: a kneeling pose's knee below z = 0
// is not counted), dynamics (torques, balance).
#pragma once
#include <cstdint>
#include <vector>

#include "kinematics/character/character.h"

namespace mf::kin {
struct LoadedCharacter;  // kinematics/character/spec.h
}

namespace mf::eval {

struct FieldThresholds {
  double contact_height = 0.01;          // m above the planted height at t-1, t, t+1 (NAT's)
  double penetration = 0.01;             // m below the ground
  double slide = 0.01;                   // m horizontal between consecutive contact frames
  double contact_kept = 0.02;            // m: a target foot this near the ground keeps a contact
  double joint_limit_tolerance = 1e-4;   // rad or m beyond a limit
  double joint_velocity_limit = 20.0;    // rad/s (hinge, ball) or m/s (slide)
  double self_collision_depth = 0.0;     // m: contacts with distance < -this count
};

// A target foot and the source feet whose contact it should keep.
struct FootPair {
  int target_body = -1;          // target character body
  std::vector<int> source_feet;  // source character bodies
};

struct FieldReport {
  int64_t frames = 0;
  int64_t penetration = 0;     // frames
  double penetration_max = 0;  // m
  int64_t slide = 0;           // frames
  double slide_max = 0;        // m per frame
  int64_t contact_frames = 0, contact_kept = 0;  // (pair, frame)s with source contact; kept ones
  bool has_limits = false;     // a limited hinge / slide joint exists
  int64_t joint_limit = 0;     // frames
  bool has_joints = false;     // a non-root joint exists
  int64_t velocity_frames = 0, joint_velocity = 0;  // frames with a previous frame; over the limit
  double joint_speed_max = 0;  // rad/s (m/s for slides): the fastest joint step
  bool has_collision = false;  // MJCF: self-collision is defined
  int64_t self_collision = 0;  // frames
  void add(const FieldReport& other);  // sums; maxima; "has" flags OR-ed
  // Percentages (NaN where undefined: no frames, no contact, n/a for the character).
  double penetration_percent() const;
  double slide_percent() const;
  double contact_kept_percent() const;
  double joint_limit_percent() const;
  double joint_velocity_percent() const;
  double self_collision_percent() const;
};

// Heights above the ground of `bodies` [T * bodies.size()] (frame-major): the foot height h above
// (MJCF geometry, skeletons joint height minus clearances[b]); clearances [num_bodies].
std::vector<double> ground_heights(const kin::Character& character, const kin::Motion& motion,
                                   const std::vector<int>& bodies, const std::vector<double>& clearances);

// The clearances the field metrics use: `clearances` (ground_clearances, naturalness.h) for an
// MJCF character (its heights come from geometry); for a skeleton each raised by the sole offset
// s = the median over `reference` clips of each clip's lowest foot joint height z_f - c_f.
// True for a character whose foot heights come from collision geometry (MJCF).
bool heights_from_geometry(const kin::Character& character);
std::vector<double> sole_clearances(const kin::Character& character, const std::vector<double>& clearances,
                                    const std::vector<kin::Motion>& reference);

// NAT's contact rule for `bodies` [T * bodies.size()] (frame-major, 1 = in contact).
std::vector<uint8_t> foot_contacts(const kin::Character& character, const kin::Motion& motion,
                                   const std::vector<int>& bodies, double contact_height);

// Per frame [T], 1 where the MJCF character has a self-contact deeper than `depth` (see the
// header comment); empty for a character that is not MJCF.
std::vector<uint8_t> self_collision_flags(const kin::Character& character, const kin::Motion& motion, double depth);

// Pairs of a character's own feet (each foot body with itself): the source row.
std::vector<FootPair> identity_foot_pairs(const kin::Character& character);
// The IK config's ground tasks with source feet (kin::make_ik_config): target end-effector body
// <- the source feet at or below its source body.
std::vector<FootPair> ik_foot_pairs(const kin::LoadedCharacter& source, const kin::LoadedCharacter& target);

// Source contact of each pair [T * pairs.size()] (frame-major): some source foot of the pair
// is in contact (NAT's rule) in `source_motion`.
std::vector<uint8_t> pair_source_contacts(const kin::Character& source, const kin::Motion& source_motion,
                                          const std::vector<FootPair>& pairs, double contact_height);

// The field metrics of `motion` on `character`. `source_contact` [T * pairs.size()] from
// pair_source_contacts on the clip `motion` retargets (same frame count). Throws
// std::invalid_argument for sizes that do not match or fps <= 0.
FieldReport field_metrics(const kin::Character& character, const kin::Motion& motion,
                          const std::vector<double>& clearances, const std::vector<FootPair>& pairs,
                          const std::vector<uint8_t>& source_contact, const FieldThresholds& thresholds = {});

}  // namespace mf::eval
