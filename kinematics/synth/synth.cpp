// The motion synthesiser's assembly (synth.h): kinds and parameters, the human geometry, leg
// and arm two-bone IK, posing a frame plan into joint rotations, BVH output with continuous
// Euler channels, the clips.csv index, and the quality measures. The planners live in
// synth_locomotion.cpp and synth_gestures.cpp.
#include "kinematics/synth/synth.h"

#include <algorithm>
#include <cinttypes>
#include <cmath>
#include <cstdio>
#include <fstream>
#include <sstream>

#include "core/rng.h"
#include "kinematics/character/rotation.h"
#include "kinematics/synth/synth_internal.h"

namespace mf::kin {

using namespace synth_detail;

// --- kinds --------------------------------------------------------------------------------------

namespace {
constexpr const char* kKindNames[kNumSynthKinds] = {"walk",      "run",        "turn",      "side-step", "backward",
                                                    "jump",      "crouch-walk", "wave-left", "wave-right", "wave-both",
                                                    "reach",     "punch",      "lift-box",  "clap"};
std::string all_kind_names() {
  std::string s;
  for (const char* n : kKindNames) s += (s.empty() ? "" : ", ") + std::string(n);
  return s;
}
}  // namespace

const char* synth_kind_name(SynthKind kind) { return kKindNames[static_cast<int>(kind)]; }
SynthKind parse_synth_kind(std::string_view name) {
  for (int i = 0; i < kNumSynthKinds; ++i)
    if (name == kKindNames[i]) return static_cast<SynthKind>(i);
  throw SynthError("synth: unknown motion kind '" + std::string(name) + "' (expected one of: " + all_kind_names() +
                   "; or the groups all, locomotion, upper-body)");
}
bool is_gesture(SynthKind kind) { return static_cast<int>(kind) >= static_cast<int>(SynthKind::WaveLeft); }
SynthCategory synth_kind_category(SynthKind kind) { return is_gesture(kind) ? SynthCategory::UpperBody : SynthCategory::Locomotion; }
const char* synth_category_name(SynthCategory c) { return c == SynthCategory::Locomotion ? "locomotion" : "upper-body"; }

std::vector<SynthRequest> parse_synth_kinds(std::string_view list) {
  std::vector<SynthRequest> out;
  size_t pos = 0;
  while (pos <= list.size()) {
    size_t comma = list.find(',', pos);
    if (comma == std::string_view::npos) comma = list.size();
    std::string_view tok = list.substr(pos, comma - pos);
    while (!tok.empty() && tok.front() == ' ') tok.remove_prefix(1);
    while (!tok.empty() && tok.back() == ' ') tok.remove_suffix(1);
    pos = comma + 1;
    if (tok.empty()) {
      if (comma == list.size() && !out.empty()) break;
      throw SynthError("synth: empty entry in the kind list '" + std::string(list) + "'");
    }
    if (tok == "all" || tok == "locomotion" || tok == "upper-body") {
      for (int i = 0; i < kNumSynthKinds; ++i) {
        const auto k = static_cast<SynthKind>(i);
        if (tok == "all" || (tok == "upper-body") == is_gesture(k)) out.push_back({k, SynthWalking::Random});
      }
      continue;
    }
    SynthRequest r;
    const size_t plus = tok.find('+');
    if (plus != std::string_view::npos) {
      const std::string_view mod = tok.substr(plus + 1);
      r.kind = parse_synth_kind(tok.substr(0, plus));
      if (!is_gesture(r.kind))
        throw SynthError("synth: '" + std::string(tok) + "': only gestures take +walk / +stand");
      if (mod == "walk")
        r.walking = SynthWalking::Walk;
      else if (mod == "stand")
        r.walking = SynthWalking::Stand;
      else
        throw SynthError("synth: '" + std::string(tok) + "': expected the suffix +walk or +stand");
    } else {
      r.kind = parse_synth_kind(tok);
    }
    out.push_back(r);
    if (comma == list.size()) break;
  }
  if (out.empty()) throw SynthError("synth: the kind list is empty");
  return out;
}

// --- parameters -------------------------------------------------------------------------------

namespace {
double uniform(Rng& r, double a, double b) { return a + (b - a) * r.uniform_double(); }
bool is_steady_locomotion(SynthKind k) { return !is_gesture(k) && k != SynthKind::Jump; }
}  // namespace

SynthParams draw_synth_params(SynthKind kind, SynthWalking walking, uint64_t seed, double seconds, double fps) {
  Rng r(seed, 0x504152414dull);  // "PARAM"
  SynthParams p;
  p.kind = kind;
  p.seed = seed;
  p.seconds = seconds;
  p.fps = fps;
  p.heading = uniform(r, -kPi, kPi);
  const double drift = r.uniform_double() < 0.5 ? 0.0 : uniform(r, -1, 1);
  switch (kind) {
    case SynthKind::Walk:
      p.speed = uniform(r, 0.5, 2.0);
      p.curvature = 0.15 * drift;
      break;
    case SynthKind::Run:
      p.speed = uniform(r, 2.0, 3.5);
      p.curvature = 0.08 * drift;
      break;
    case SynthKind::Turn: {
      p.speed = uniform(r, 0.5, 3.0);
      const double kmax = std::min(1.5, 3.0 / (p.speed * p.speed));  // lateral acceleration <= 3 m/s^2
      p.curvature = (r.uniform_double() < 0.5 ? -1 : 1) * uniform(r, 0.25, std::max(0.3, kmax));
      p.turn_sign_changes = r.uniform_double() < 0.5;
      break;
    }
    case SynthKind::SideStep:
      p.speed = uniform(r, 0.3, 0.8);
      p.side = r.uniform_double() < 0.5 ? 1 : -1;
      break;
    case SynthKind::Backward:
      p.speed = uniform(r, 0.4, 1.2);
      p.curvature = 0.1 * drift;
      break;
    case SynthKind::CrouchWalk:
      p.speed = uniform(r, 0.4, 1.2);
      p.crouch_depth = uniform(r, 0.15, 0.35);
      p.curvature = 0.1 * drift;
      break;
    case SynthKind::Jump:
      p.speed = 0;
      p.jumps = 1 + static_cast<int>(r.below(3));
      p.jump_height = uniform(r, 0.1, 0.4);
      p.jump_distance = r.uniform_double() < 0.4 ? 0.0 : uniform(r, 0.2, 0.8);
      break;
    default: break;
  }
  if (is_gesture(kind)) {
    p.walking = walking == SynthWalking::Walk || (walking == SynthWalking::Random && r.uniform_double() < 0.5);
    p.speed = p.walking ? uniform(r, 0.5, 1.5) : 0.0;
    p.curvature = p.walking ? 0.1 * drift : 0.0;
    switch (kind) {
      case SynthKind::WaveLeft:
      case SynthKind::WaveRight:
      case SynthKind::WaveBoth:
        p.repetitions = 3 + static_cast<int>(r.below(6));
        p.target_height = uniform(r, 1.6, 1.85);
        break;
      case SynthKind::Reach:
        p.side = static_cast<int>(r.below(3)) - 1;
        p.repetitions = 1 + static_cast<int>(r.below(3));
        p.target_height = p.walking ? uniform(r, 0.9, 1.9) : uniform(r, 0.3, 2.0);
        p.target_distance = uniform(r, 0.35, 0.6);
        break;
      case SynthKind::Punch:
        p.side = static_cast<int>(r.below(3)) - 1;
        p.repetitions = 2 + static_cast<int>(r.below(7));
        p.target_height = uniform(r, 1.25, 1.55);
        break;
      case SynthKind::LiftBox:
        p.repetitions = 1 + static_cast<int>(r.below(2));
        p.target_height = uniform(r, 0.2, 0.5);
        p.target_distance = uniform(r, 0.3, 0.45);
        break;
      case SynthKind::Clap:
        p.repetitions = 3 + static_cast<int>(r.below(8));
        p.target_height = uniform(r, 1.05, 1.45);
        p.target_distance = uniform(r, 0.28, 0.4);
        break;
      default: break;
    }
  }
  p.arm_swing = uniform(r, 0.8, 1.2);
  return p;
}

void validate_synth_params(const SynthParams& p) {
  auto check = [&](bool ok, const char* field, const std::string& range, double value) {
    if (ok) return;
    char buf[64];
    std::snprintf(buf, sizeof buf, "%g", value);
    throw SynthError(std::string("synth (") + synth_kind_name(p.kind) + "): parameter '" + field + "' must be " + range +
                     ", got " + buf);
  };
  check(static_cast<int>(p.kind) < kNumSynthKinds, "kind", "a SynthKind",  // unsigned underlying type: never < 0
        static_cast<int>(p.kind));
  check(p.seconds >= 2 && p.seconds <= 600, "seconds", "in [2, 600]", p.seconds);
  check(p.fps >= 10 && p.fps <= 240, "fps", "in [10, 240]", p.fps);
  check(std::isfinite(p.heading), "heading", "finite", p.heading);
  if (is_steady_locomotion(p.kind)) {
    check(p.speed >= 0.2 && p.speed <= 4.0, "speed", "in [0.2, 4] m/s", p.speed);
    check(std::fabs(p.curvature) <= 2.0, "curvature", "within [-2, 2] 1/m", p.curvature);
    check(p.speed * p.speed * std::fabs(p.curvature) <= 6.0, "curvature", "at most 6 / speed^2 (lateral acceleration)",
          p.curvature);
  }
  if (p.kind == SynthKind::Turn) check(std::fabs(p.curvature) >= 0.05, "curvature", "at least 0.05 1/m in magnitude for a turn", p.curvature);
  if (p.kind == SynthKind::SideStep) check(p.side == 1 || p.side == -1, "side", "+1 (left) or -1 (right)", p.side);
  if (p.kind == SynthKind::CrouchWalk) check(p.crouch_depth >= 0.05 && p.crouch_depth <= 0.4, "crouch_depth", "in [0.05, 0.4] m", p.crouch_depth);
  if (p.kind == SynthKind::Jump) {
    check(p.jumps >= 1 && p.jumps <= 20, "jumps", "in [1, 20]", p.jumps);
    check(p.jump_height >= 0.05 && p.jump_height <= 0.6, "jump_height", "in [0.05, 0.6] m", p.jump_height);
    check(p.jump_distance >= 0 && p.jump_distance <= 1.2, "jump_distance", "in [0, 1.2] m", p.jump_distance);
  }
  if (is_gesture(p.kind)) {
    if (p.walking) {
      check(p.speed >= 0.3 && p.speed <= 2.0, "speed", "in [0.3, 2] m/s for a walking gesture", p.speed);
      check(std::fabs(p.curvature) <= 0.5, "curvature", "within [-0.5, 0.5] 1/m for a walking gesture", p.curvature);
    }
    check(p.side >= -1 && p.side <= 1, "side", "-1, 0 or +1", p.side);
    check(p.repetitions >= 1 && p.repetitions <= 50, "repetitions", "in [1, 50]", p.repetitions);
    check(p.target_height >= 0.2 && p.target_height <= 2.1, "target_height", "in [0.2, 2.1] m", p.target_height);
    check(p.target_distance >= 0.15 && p.target_distance <= 0.8, "target_distance", "in [0.15, 0.8] m", p.target_distance);
  }
  check(p.arm_swing >= 0 && p.arm_swing <= 2, "arm_swing", "in [0, 2]", p.arm_swing);
}

std::string synth_kind_label(const SynthParams& p) {
  std::string s = synth_kind_name(p.kind);
  if (is_gesture(p.kind) && p.walking) s += "+walk";
  return s;
}
double synth_planned_speed(const SynthParams& p) {
  if (is_steady_locomotion(p.kind) || (is_gesture(p.kind) && p.walking)) return p.speed;
  return 0.0;
}

// --- geometry -------------------------------------------------------------------------------------

namespace synth_detail {

HumanGeometry human_geometry(const SkeletonCharacter& c) {
  HumanGeometry g;
  auto body = [&](const std::string& name) {
    const int b = c.body_index(name);
    if (b < 0)
      throw SynthError("synthesize_motion: character '" + c.name() + "' has no body '" + name +
                       "' (the synthesiser animates the built-in human skeleton, assets/skeletons/human.bvh)");
    return b;
  };
  if (!c.root_reference().isApprox(Eigen::Quaterniond::Identity(), 1e-9) &&
      !c.root_reference().isApprox(Eigen::Quaterniond(-1, 0, 0, 0), 1e-9))
    throw SynthError("synthesize_motion: character '" + c.name() +
                     "' must have its root axes forward = X, up = Z (the human spec's root_forward / root_up)");
  g.hips = body("Hips");
  if (g.hips != 0) throw SynthError("synthesize_motion: character '" + c.name() + "' must have Hips as its root body");
  g.spine = body("Spine"), g.chest = body("Chest"), g.neck = body("Neck"), g.head = body("Head");
  const char* suffix[2] = {"_L", "_R"};
  const auto& off = c.body_offsets();
  for (int s = 0; s < 2; ++s) {
    g.clavicle[s] = body(std::string("Shoulder") + suffix[s]);
    g.upper_arm[s] = body(std::string("UpperArm") + suffix[s]);
    g.lower_arm[s] = body(std::string("LowerArm") + suffix[s]);
    g.hand[s] = body(std::string("Hand") + suffix[s]);
    g.upper_leg[s] = body(std::string("UpperLeg") + suffix[s]);
    g.lower_leg[s] = body(std::string("LowerLeg") + suffix[s]);
    g.foot[s] = body(std::string("Foot") + suffix[s]);
    g.toes[s] = body(std::string("Toes") + suffix[s]);
    g.clavicle_offset[s] = off[g.clavicle[s]];
    g.shoulder_offset[s] = off[g.upper_arm[s]];
    g.hip_offset[s] = off[g.upper_leg[s]];
    const int expect_parent[] = {g.chest, g.clavicle[s], g.upper_arm[s], g.lower_arm[s], g.hips, g.upper_leg[s], g.lower_leg[s], g.foot[s]};
    const int child[] = {g.clavicle[s], g.upper_arm[s], g.lower_arm[s], g.hand[s], g.upper_leg[s], g.lower_leg[s], g.foot[s], g.toes[s]};
    for (int i = 0; i < 8; ++i)
      if (c.body_parent()[child[i]] != expect_parent[i])
        throw SynthError("synthesize_motion: character '" + c.name() + "': body '" + c.body_names()[child[i]] +
                         "' must be a child of '" + c.body_names()[expect_parent[i]] + "' as in the human skeleton");
  }
  g.spine_offset = off[g.spine], g.chest_offset = off[g.chest], g.neck_offset = off[g.neck], g.head_offset = off[g.head];
  g.thigh = off[g.lower_leg[0]].norm();
  g.shank = off[g.foot[0]].norm();
  g.upper_arm_length = off[g.lower_arm[0]].norm();
  g.forearm_length = off[g.hand[0]].norm();
  g.toe_offset = off[g.toes[0]];
  g.toe_offset.y() = 0;
  if (!(g.toe_offset.x() > 0) || !(g.toe_offset.z() < 0) || !(g.thigh > 0) || !(g.shank > 0))
    throw SynthError("synthesize_motion: character '" + c.name() +
                     "': expected legs pointing down and toes forward of and below the ankles in the rest pose");
  g.heel_offset = Vec3(-0.3 * g.toe_offset.x(), 0, g.toe_offset.z());
  g.ankle_height = -g.toe_offset.z();
  g.stand_height = g.ankle_height + g.thigh + g.shank - g.hip_offset[0].z();
  const BvhJoint& hj = c.skeleton().joints[c.body_bvh_joint(g.hand[0])];
  g.hand_length = hj.end_sites.empty() ? 0.7 * g.forearm_length : hj.end_sites[0].norm() * c.length_scale();
  return g;
}

// --- two-bone IK ------------------------------------------------------------------------------

namespace {
// Elbow / knee position: on the circle of the two-bone triangle, displaced toward `hint`.
// d = |target - root| clamped to [|l1 - l2|, 0.9995 (l1 + l2)]; cos(alpha) = (l1^2 + d^2 - l2^2) / (2 l1 d).
void two_bone_points(const Vec3& root, const Vec3& target, const Vec3& hint, double l1, double l2, Vec3& u, Vec3& w,
                     Vec3& mid, Vec3& end) {
  const Vec3 d = target - root;
  u = normalized_or(d, Vec3(0, 0, -1));
  const double dist = std::clamp(d.norm(), std::fabs(l1 - l2) + 1e-6, 0.9995 * (l1 + l2));
  Vec3 perp = hint - hint.dot(u) * u;
  if (perp.norm() < 1e-9) perp = Vec3::UnitX() - u.x() * u;
  if (perp.norm() < 1e-9) perp = Vec3::UnitY() - u.y() * u;
  w = perp.normalized();
  const double ca = std::clamp((l1 * l1 + dist * dist - l2 * l2) / (2 * l1 * dist), -1.0, 1.0);
  const double sa = std::sqrt(std::max(0.0, 1 - ca * ca));
  mid = root + l1 * (ca * u + sa * w);
  end = root + dist * u;
}
Mat3 columns(const Vec3& x, const Vec3& y, const Vec3& z) {
  Mat3 m;
  m.col(0) = x, m.col(1) = y, m.col(2) = z;
  return m;
}
}  // namespace

// Rest: thigh and shank along -z, knee hinge +y. Frames (x' = y' x z', y' = hinge, z' = -bone).
void leg_two_bone(const Vec3& hip, const Vec3& ankle, const Vec3& knee_hint, double thigh, double shank, Mat3& r_thigh,
                  Mat3& r_shank) {
  Vec3 u, w, knee, end;
  two_bone_points(hip, ankle, knee_hint, thigh, shank, u, w, knee, end);
  const Vec3 u1 = (knee - hip).normalized(), u2 = normalized_or(end - knee, u);
  const Vec3 hinge = w.cross(u).normalized();
  r_thigh = columns(hinge.cross(-u1), hinge, -u1);
  r_shank = columns(hinge.cross(-u2), hinge, -u2);
}

// Rest: left arm bones along +y (right -y), elbow hinge +z.
void arm_two_bone(int side, const Vec3& shoulder, const Vec3& wrist, const Vec3& pole, double upper, double fore,
                  Mat3& r_upper, Mat3& r_fore) {
  Vec3 u, w, elbow, end;
  two_bone_points(shoulder, wrist, pole, upper, fore, u, w, elbow, end);
  const Vec3 u1 = (elbow - shoulder).normalized(), u2 = normalized_or(end - elbow, u);
  const double s = side_sign(side);
  const Vec3 hinge = side == 0 ? Vec3(u.cross(w).normalized()) : Vec3(w.cross(u).normalized());
  const Vec3 y1 = s * u1, y2 = s * u2;
  r_upper = columns(y1.cross(hinge), y1, hinge);
  r_fore = columns(y2.cross(hinge), y2, hinge);
}

// --- posing ---------------------------------------------------------------------------------------

Pose pose_from_plan(const SkeletonCharacter& human, const HumanGeometry& g, const FramePlan& f) {
  const int nb = human.num_bodies();
  std::vector<Mat3> R(nb, Mat3::Identity());
  std::vector<char> set(nb, 0);
  auto put = [&](int b, const Mat3& m) { R[b] = m, set[b] = 1; };

  put(g.hips, pelvis_rotation(f));
  put(g.spine, R[g.hips] * rot_zyx(0.4 * f.torso_yaw, 0.4 * f.torso_pitch, 0.4 * f.torso_roll));
  put(g.chest, R[g.spine] * rot_zyx(0.6 * f.torso_yaw, 0.6 * f.torso_pitch, 0.6 * f.torso_roll));
  const Vec3 spine_p = f.pelvis + R[g.hips] * g.spine_offset;
  const Vec3 chest_p = spine_p + R[g.spine] * g.chest_offset;

  // Head: the rotation left from the chest to the gaze, 40% in the neck and 60% in the head.
  {
    const Mat3 goal = rot_z(f.gaze_yaw) * rot_y(f.gaze_pitch);
    Vec3 w = so3_log(Mat3(R[g.chest].transpose() * goal));
    if (w.norm() > 1.2) w *= 1.2 / w.norm();
    put(g.neck, R[g.chest] * so3_exp(0.4 * w).toRotationMatrix());
    put(g.head, R[g.neck] * so3_exp(0.6 * w).toRotationMatrix());
  }

  // Legs.
  const Vec3 pelvis_fwd = normalized_or(Vec3(R[g.hips](0, 0), R[g.hips](1, 0), 0), Vec3::UnitX());
  for (int side = 0; side < 2; ++side) {
    const FootState& fs = f.foot[side];
    const Vec3 hip = f.pelvis + R[g.hips] * g.hip_offset[side];
    const Vec3 foot_fwd(std::cos(fs.yaw), std::sin(fs.yaw), 0);
    const Vec3 out = Vec3(-foot_fwd.y(), foot_fwd.x(), 0) * side_sign(side);
    const Vec3 hint = normalized_or(0.6 * foot_fwd + 0.4 * pelvis_fwd + 0.08 * out, Vec3::UnitX());
    Mat3 rt, rs;
    leg_two_bone(hip, fs.ankle, hint, g.thigh, g.shank, rt, rs);
    put(g.upper_leg[side], rt);
    put(g.lower_leg[side], rs);
    const Mat3 rf = rot_z(fs.yaw) * rot_y(-fs.pitch);
    put(g.foot[side], rf);
    put(g.toes[side], rf * rot_y(std::min(fs.pitch, 0.0) * fs.toe_flat));
  }

  // Arms: the swing pose (in the chest's heading frame: arms hang whatever the trunk's tilt),
  // blended toward the gesture goal.
  const double chest_yaw = std::atan2(R[g.chest](1, 0), R[g.chest](0, 0));
  const Mat3 swing_frame = rot_z(chest_yaw);
  for (int side = 0; side < 2; ++side) {
    const double s = side_sign(side);
    const double w = clamp01(f.goal_weight[side]);
    const ArmGoal& goal = f.goal[side];
    const Mat3 clavicle_local = rot_x(s * w * goal.clavicle_elevation) * rot_z(-s * w * goal.clavicle_protraction);
    put(g.clavicle[side], R[g.chest] * clavicle_local);
    const Vec3 clavicle_p = chest_p + R[g.chest] * g.clavicle_offset[side];
    const Vec3 shoulder = clavicle_p + R[g.clavicle[side]] * g.shoulder_offset[side];

    const double a = f.arm_swing[side], e = f.elbow_flex[side], b = f.arm_abduction[side];
    const Vec3 d1 = rot_y(-a) * rot_x(s * b) * Vec3(0, 0, -1);
    const Vec3 fperp = normalized_or(Vec3::UnitX() - d1.x() * d1, Vec3::UnitX());
    const Vec3 u2 = std::cos(e) * d1 + std::sin(e) * fperp;
    const Vec3 swing_wrist = shoulder + swing_frame * (g.upper_arm_length * d1 + g.forearm_length * u2);
    const Vec3 swing_pole = swing_frame * (-fperp + s * 0.3 * Vec3::UnitY());
    const Vec3 swing_hand = swing_frame * u2;

    const Vec3 wrist = lerp(swing_wrist, goal.wrist, w);
    const Vec3 pole = normalized_or(lerp(swing_pole, goal.pole, w), swing_pole);
    const Vec3 hand_dir = normalized_or(lerp(swing_hand, goal.hand_dir, w), swing_hand);
    Mat3 ru, rf;
    arm_two_bone(side, shoulder, wrist, pole, g.upper_arm_length, g.forearm_length, ru, rf);
    put(g.upper_arm[side], ru);
    put(g.lower_arm[side], rf);
    const Vec3 fore_dir = s * rf.col(1);
    put(g.hand[side], rotation_between(fore_dir, hand_dir, 1.3) * rf);
  }

  // Any other body keeps its rest rotation relative to its parent.
  const auto& parent = human.body_parent();
  for (int b = 1; b < nb; ++b)
    if (!set[b]) R[b] = R[parent[b]];

  Pose pose;
  pose.root_position = f.pelvis;
  pose.root_rotation = Eigen::Quaterniond(R[0]).normalized();
  pose.joint_values.assign(static_cast<size_t>(human.num_joint_values()), 0.0);
  for (int b = 1; b < nb; ++b) {
    Eigen::Quaterniond q(Mat3(R[parent[b]].transpose() * R[b]));
    q.normalize();
    if (q.w() < 0) q.coeffs() *= -1;
    double* v = pose.joint_values.data() + 4 * (b - 1);
    v[0] = q.w(), v[1] = q.x(), v[2] = q.y(), v[3] = q.z();
  }
  return pose;
}

}  // namespace synth_detail

// --- clips ----------------------------------------------------------------------------------------

Motion synthesize_motion(const SkeletonCharacter& human, const SynthParams& p) {
  validate_synth_params(p);
  const HumanGeometry g = human_geometry(human);
  const int frames = static_cast<int>(std::lround(p.seconds * p.fps)) + 1;
  std::vector<FramePlan> plan(frames);
  Rng rng(p.seed, 0x53594e5448ull);  // "SYNTH"
  if (p.kind == SynthKind::Jump) {
    plan_jumps(g, p, rng, plan);
  } else if (!is_gesture(p.kind) || p.walking) {
    plan_locomotion(g, p, rng, plan);
  } else {
    plan_standing(g, p, rng, plan);
  }
  if (is_gesture(p.kind)) plan_gesture(g, p, rng, plan);
  lower_pelvis_to_reach(g, plan, p.fps);
  Motion m;
  m.fps = p.fps;
  m.frames.reserve(frames);
  for (const FramePlan& f : plan) m.frames.push_back(pose_from_plan(human, g, f));
  return m;
}

std::vector<SynthClip> synthesize_clips(const SkeletonCharacter& human, int count, uint64_t seed,
                                        const std::vector<SynthRequest>& kinds, double seconds, double fps) {
  if (count < 1) throw SynthError("synthesize_clips: the clip count must be at least 1, got " + std::to_string(count));
  if (kinds.empty()) throw SynthError("synthesize_clips: no kinds to synthesise");
  const Rng base(seed, 0x434c495053ull);  // "CLIPS"
  std::vector<SynthClip> clips;
  clips.reserve(count);
  for (int i = 0; i < count; ++i) {
    const SynthRequest& req = kinds[i % kinds.size()];
    Rng r = base.split(static_cast<uint64_t>(i));
    SynthClip c;
    c.params = draw_synth_params(req.kind, req.walking, r.next_u64(), seconds, fps);
    c.category = synth_kind_category(req.kind);
    char idx[32];
    std::snprintf(idx, sizeof idx, "%04d", i);
    c.name = "s" + std::to_string(seed) + "_" + idx + "_" + synth_kind_label(c.params);
    c.motion = synthesize_motion(human, c.params);
    clips.push_back(std::move(c));
  }
  return clips;
}

// --- BVH output -------------------------------------------------------------------------------------

void make_bvh_euler_continuous(Bvh& bvh) {
  for (const BvhJoint& j : bvh.joints) {
    int col[3], n = 0;
    for (size_t c = 0; c < j.channels.size(); ++c)
      if (is_rotation(j.channels[c])) {
        if (n < 3) col[n] = j.channel_offset + static_cast<int>(c);
        ++n;
      }
    if (n != 3) continue;
    for (int t = 1; t < bvh.num_frames; ++t) {
      const double* prev = bvh.frame(t - 1);
      double* cur = bvh.frame(t);
      const double a = cur[col[0]], b = cur[col[1]], c = cur[col[2]];
      // R_i(a) R_j(b) R_k(c) = R_i(a + 180) R_j(180 - b) R_k(c + 180) for distinct axes i, j, k.
      const double cand[2][3] = {{a, b, c}, {a + 180, 180 - b, c + 180}};
      double best[3] = {a, b, c}, best_dist = 1e300;
      for (const auto& cd : cand) {
        double x[3], dist = 0;
        for (int k = 0; k < 3; ++k) {
          x[k] = cd[k] + 360.0 * std::round((prev[col[k]] - cd[k]) / 360.0);
          dist += std::fabs(x[k] - prev[col[k]]);
        }
        if (dist < best_dist) best_dist = dist, std::copy(x, x + 3, best);
      }
      for (int k = 0; k < 3; ++k) cur[col[k]] = best[k];
    }
  }
}

Bvh synth_motion_to_bvh(const SkeletonCharacter& human, const Motion& motion) {
  Bvh b = human.motion_to_bvh(motion);
  make_bvh_euler_continuous(b);
  for (double& v : b.values) {
    v = std::round(v * 1e5) / 1e5;
    if (v == 0) v = 0;  // no "-0"
  }
  return b;
}

namespace {
double net_speed(const Motion& m) {
  if (m.frames.size() < 2) return 0;
  const Vec3 d = m.frames.back().root_position - m.frames.front().root_position;
  return std::hypot(d.x(), d.y()) / m.duration();
}
}  // namespace

std::string synth_clips_csv(const std::vector<SynthClip>& clips) {
  std::ostringstream os;
  os << "name,category,kind,speed,duration,seed,frames,file\n";
  for (const SynthClip& c : clips) {
    const double speed = c.params.kind == SynthKind::Jump ? net_speed(c.motion) : synth_planned_speed(c.params);
    char buf[64];
    os << c.name << ',' << synth_category_name(c.category) << ',' << synth_kind_label(c.params) << ',';
    std::snprintf(buf, sizeof buf, "%.3f,%.3f,", speed, c.motion.duration());
    os << buf << c.params.seed << ',' << c.motion.frames.size() << ',' << c.name << ".bvh\n";
  }
  return os.str();
}

void write_synth_clips(const SkeletonCharacter& human, const std::vector<SynthClip>& clips,
                       const std::filesystem::path& dir) {
  std::error_code ec;
  std::filesystem::create_directories(dir, ec);
  if (ec || !std::filesystem::is_directory(dir))
    throw SynthError("write_synth_clips: cannot create the folder '" + dir.string() + "'" + (ec ? ": " + ec.message() : ""));
  for (const SynthClip& c : clips) {
    const std::filesystem::path path = dir / (c.name + ".bvh");
    try {
      write_bvh(synth_motion_to_bvh(human, c.motion), path.string());
    } catch (const std::exception& e) {
      throw SynthError("write_synth_clips: writing '" + path.string() + "' failed: " + e.what());
    }
  }
  const std::filesystem::path csv = dir / "clips.csv";
  const std::filesystem::path tmp = dir / "clips.csv.tmp";
  {
    std::ofstream out(tmp, std::ios::binary);
    out << synth_clips_csv(clips);
    out.flush();
    if (!out) throw SynthError("write_synth_clips: writing '" + tmp.string() + "' failed");
  }
  std::filesystem::rename(tmp, csv, ec);
  if (ec) throw SynthError("write_synth_clips: renaming '" + tmp.string() + "' to '" + csv.string() + "' failed: " + ec.message());
}

// --- quality ----------------------------------------------------------------------------------------

namespace {
double percentile(std::vector<double> v, double q) {
  if (v.empty()) return 0;
  std::sort(v.begin(), v.end());
  const double pos = q * (v.size() - 1);
  const size_t i = static_cast<size_t>(std::floor(pos));
  const double w = pos - i;
  return i + 1 < v.size() ? v[i] * (1 - w) + v[i + 1] * w : v[i];
}
}  // namespace

MotionQuality measure_motion_quality(const Character& c, const Motion& m, double contact_height) {
  MotionQuality q;
  const int F = static_cast<int>(m.frames.size());
  q.frames = F;
  if (F < 2) return q;
  const int nb = c.num_bodies();
  const double fps = m.fps;
  std::vector<std::vector<Vec3>> pos(F);
  BodyFrames bf;
  for (int t = 0; t < F; ++t) {
    c.forward_kinematics(m.frames[t], bf);
    pos[t] = bf.position;
  }
  auto hdist = [](const Vec3& a, const Vec3& b) { return std::hypot(a.x() - b.x(), a.y() - b.y()); };
  double sum = 0;
  for (int t = 0; t + 1 < F; ++t) sum += hdist(pos[t + 1][0], pos[t][0]) * fps;
  q.mean_root_speed = sum / (F - 1);

  const std::vector<int>& feet = c.foot_bodies();
  q.min_foot_height = 1e300;
  std::vector<char> strict(F, 0), loose(F, 0);
  for (int b : feet) {
    double planted = 1e300;
    for (int t = 0; t < F; ++t) planted = std::min(planted, pos[t][b].z()), q.min_foot_height = std::min(q.min_foot_height, pos[t][b].z());
    for (int t = 1; t + 1 < F; ++t) {
      if (pos[t][b].z() < contact_height) {
        q.max_contact_slide = std::max(q.max_contact_slide, hdist(pos[t + 1][b], pos[t - 1][b]) * fps / 2);
        ++q.contact_joint_frames;
      }
      const bool low3 = std::fabs(pos[t - 1][b].z() - planted) < 0.01 && std::fabs(pos[t][b].z() - planted) < 0.01 &&
                        std::fabs(pos[t + 1][b].z() - planted) < 0.01;
      if (low3 && hdist(pos[t][b], pos[t - 1][b]) * fps > 0.75 && hdist(pos[t + 1][b], pos[t][b]) * fps > 0.75) strict[t] = 1;
    }
    for (int t = 0; t + 1 < F; ++t) {
      const bool low2 = std::fabs(pos[t][b].z() - planted) < 0.03 && std::fabs(pos[t + 1][b].z() - planted) < 0.03;
      if (low2 && hdist(pos[t + 1][b], pos[t][b]) * fps > 0.5) loose[t] = 1;
    }
  }
  if (feet.empty()) q.min_foot_height = 0;
  q.slide_strict = static_cast<double>(std::count(strict.begin(), strict.end(), 1)) / F;
  q.slide_loose = static_cast<double>(std::count(loose.begin(), loose.end(), 1)) / F;

  // Joint steps: the angle between consecutive local rotations (and the root's).
  for (int t = 0; t + 1 < F; ++t) {
    const Pose &a = m.frames[t], &b = m.frames[t + 1];
    double worst = a.root_rotation.angularDistance(b.root_rotation);
    for (const JointInfo& j : c.joints()) {
      const double* va = a.joint_values.data() + j.value_offset;
      const double* vb = b.joint_values.data() + j.value_offset;
      if (j.kind == JointKind::Ball) {
        const Eigen::Quaterniond qa(va[0], va[1], va[2], va[3]), qb(vb[0], vb[1], vb[2], vb[3]);
        worst = std::max(worst, qa.normalized().angularDistance(qb.normalized()));
      } else if (j.kind == JointKind::Hinge) {
        worst = std::max(worst, std::fabs(vb[0] - va[0]));
      }
    }
    q.max_joint_step_deg = std::max(q.max_joint_step_deg, worst * 180.0 / kPi);
  }

  // Per-frame largest joint jerk.
  const double fps3 = fps * fps * fps;
  for (int t = 0; t + 3 < F; ++t) {
    double worst = 0;
    for (int b = 0; b < nb; ++b)
      worst = std::max(worst, (pos[t + 3][b] - 3 * pos[t + 2][b] + 3 * pos[t + 1][b] - pos[t][b]).norm() * fps3);
    q.frame_jerk.push_back(worst);
  }
  q.jerk_p50 = percentile(q.frame_jerk, 0.5);
  q.jerk_p90 = percentile(q.frame_jerk, 0.9);
  q.jerk_p99 = percentile(q.frame_jerk, 0.99);
  return q;
}

}  // namespace mf::kin
