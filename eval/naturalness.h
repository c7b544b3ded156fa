// NAT: the percentage of natural frames of a motion. A frame is unnatural when any of these
// holds (thresholds in NaturalnessThresholds, chosen with ../shared/METRICS-NOTES.md, measured
// on the real Bandai capture at 30 fps; docs/eval.md):
//   foot slide   a foot body f (Character::foot_bodies()) is in contact — its height stays
//                within contact_height of its planted height h_f (the lowest height f reaches in
//                the clip) at frames t-1, t and t+1 — and its horizontal speed is above
//                slide_speed on both sides of t: |xy_t - xy_{t-1}| fps and |xy_{t+1} - xy_t| fps.
//                (Notes: 1 cm / 3 frames / 0.75 m/s both sides flags ~4.5 % of real walking
//                frames and < 0.1 % of upper-body frames; a height-only rule flags 24-45 %.)
//   penetration  a body's origin is lower than penetration below its ground clearance c_b:
//                z_b < c_b - penetration, with the ground at z = 0 (every dataset stands on
//                z = 0), c_f = the foot body's height above the lowest foot body in the
//                character's reference standing pose (kin::ik_reference_pose), c_b = 0 for
//                other bodies.
//   jerk         the largest body jerk |x_{t+2} - 3 x_{t+1} + 3 x_t - x_{t-1}| fps^3 (world
//                positions, every body) is above `jerk` (notes: real capture has median 220,
//                p90 900, p99 2,000 m/s^3 at 30 fps; we flag above the p99). A spike at one
//                frame k therefore flags the frames whose stencil holds k: k-2 .. k+1.
//   joint limit  a limited hinge or slide joint is outside [lower - tol, upper + tol].
// Frames lacking a stencil's neighbours (the first, the last two for jerk) are only judged by
// the tests they have. The jerk test assumes the motion is at ~30 fps (the datasets are).
#pragma once
#include <cstdint>
#include <vector>

#include "kinematics/character/character.h"
#include "kinematics/character/motion_jerk.h"

namespace mf::eval {

struct NaturalnessThresholds {
  double contact_height = 0.01;  // m above the planted height, at t-1, t, t+1
  double slide_speed = 0.75;     // m/s, horizontal, before and after t
  double penetration = 0.03;     // m below the body's ground clearance
  double jerk = 2000.0;          // m/s^3
  double joint_limit_tolerance = 0.0175;  // rad (1 degree) or m, beyond a limit
};

enum NaturalnessFlag : uint8_t { kFootSlide = 1, kPenetration = 2, kJerk = 4, kJointLimit = 8 };

struct NaturalnessReport {
  std::vector<uint8_t> flags;  // [frames] OR of NaturalnessFlag
  // [frames] largest_body_jerk (m/s^3; NaN without a stencil) over all, distal, proximal bodies
  std::vector<double> jerk_per_frame, jerk_per_frame_distal, jerk_per_frame_proximal;
  int64_t frames = 0, unnatural = 0;
  int64_t slide = 0, penetration = 0, jerk = 0, joint_limit = 0;  // frames with each flag
  double natural_percent() const { return frames ? 100.0 * double(frames - unnatural) / double(frames) : 0.0; }
  void add(const NaturalnessReport& other);  // totals (flags and jerks concatenated)
};

// The per-frame largest body jerk and its percentiles: kinematics/character/motion_jerk.h.
using kin::largest_body_jerk;
using kin::percentile;

// The jerk report's body groups: distal[b] = 1 for the end-effector and foot bodies (hands, feet:
// the ends of the chains, where decoded motion jitters most), 0 for the rest (root, spine, limbs).
std::vector<uint8_t> distal_bodies(const kin::Character& character);


// Ground clearances c_b [num_bodies] from a standing pose (see the header comment).
std::vector<double> ground_clearances(const kin::Character& character, const kin::Pose& standing);

NaturalnessReport naturalness(const kin::Character& character, const kin::Motion& motion,
                              const std::vector<double>& clearances, const NaturalnessThresholds& thresholds = {});

}  // namespace mf::eval
