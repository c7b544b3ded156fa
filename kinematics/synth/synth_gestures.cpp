// Upper-body gestures of the motion synthesiser: wave (left, right, both), reach, punch,
// lift-box (carry when walking) and clap, as minimum-jerk keyframe tracks of hand goals in the
// body frame (origin on the ground under the body, heading body_yaw), plus the squat, trunk
// flexion, twist and gaze they need. The arms reach the goals by two-bone IK in synth.cpp,
// blended with the idle / swing arm pose by goal_weight.
#include <algorithm>
#include <cmath>

#include "kinematics/synth/synth_internal.h"

namespace mf::kin::synth_detail {

namespace {

// A scalar track: values at key times, min-jerk between keys, held outside.
struct Track {
  std::vector<double> t, v;
  void key(double time, double value) {
    t.push_back(time);
    v.push_back(value);
  }
  double last() const { return v.empty() ? 0.0 : v.back(); }
  double at(double time) const {
    if (t.empty()) return 0.0;
    if (time <= t.front()) return v.front();
    for (size_t i = 1; i < t.size(); ++i)
      if (time <= t[i]) return lerp(v[i - 1], v[i], t[i] > t[i - 1] ? min_jerk((time - t[i - 1]) / (t[i] - t[i - 1])) : 1.0);
    return v.back();
  }
};
struct Track3 {
  std::vector<double> t;
  std::vector<Vec3> v;
  void key(double time, const Vec3& value) {
    t.push_back(time);
    v.push_back(value);
  }
  Vec3 at(double time, const Vec3& fallback) const {
    if (t.empty()) return fallback;
    if (time <= t.front()) return v.front();
    for (size_t i = 1; i < t.size(); ++i)
      if (time <= t[i]) return lerp(v[i - 1], v[i], t[i] > t[i - 1] ? min_jerk((time - t[i - 1]) / (t[i] - t[i - 1])) : 1.0);
    return v.back();
  }
};

enum class Oscillation { None, Wave, Clap };

// Everything a gesture contributes, in the body frame.
struct Tracks {
  std::array<Track3, 2> wrist, pole, hand_dir;
  std::array<Track, 2> weight, elevation, protraction;
  // Oscillation added to the wrist: wave (forearm swinging about the elbow in the frontal
  // plane, amplitude in rad) or clap (hands parted sideways, amplitude in m).
  Oscillation osc = Oscillation::None;
  std::array<Track, 2> osc_amp;
  double osc_hz = 2, osc_t0 = 0, forearm = 0.26;
  Track trunk, squat, back, torso_yaw, torso_roll, pelvis_yaw, gaze_yaw, gaze_pitch, gaze_weight;
};

// Shoulder (UpperArm joint) position of the standing body in the body frame.
Vec3 shoulder_rest(const HumanGeometry& g, int side) {
  return Vec3(-0.01, g.clavicle_offset[side].y() + g.shoulder_offset[side].y(),
              g.stand_height - 0.015 + g.spine_offset.z() + g.chest_offset.z() + g.clavicle_offset[side].z());
}
double head_height(const HumanGeometry& g) {
  return g.stand_height + g.spine_offset.z() + g.chest_offset.z() + g.neck_offset.z() + g.head_offset.z() + 0.08;
}

// Trunk flexion (rad), squat (m) and hips-back shift (m) so that a standing body brings its
// shoulders within a comfortable reach of a target at height z.
struct Bend {
  double trunk = 0, squat = 0, back = 0;
};
Bend bend_for(const HumanGeometry& g, double z) {
  const double shoulder = shoulder_rest(g, 0).z();
  const double torso = g.spine_offset.z() + g.chest_offset.z() + g.clavicle_offset[0].z();
  const double drop = std::max(0.0, shoulder - (z + 0.42));
  Bend b;
  b.trunk = std::clamp(1.3 * drop, 0.0, 0.85);
  b.squat = std::clamp(drop - torso * (1 - std::cos(b.trunk)) - 0.1 * b.trunk, 0.0, 0.42);
  b.back = 0.3 * b.squat + 0.06 * b.trunk;
  return b;
}

void gaze_at(Tracks& k, const HumanGeometry& g, double time, const Vec3& target, double squat) {
  const double hz = head_height(g) - squat;
  const double dist = std::hypot(target.x(), target.y());
  k.gaze_yaw.key(time, std::atan2(target.y(), std::max(0.05, target.x())));
  k.gaze_pitch.key(time, std::atan2(hz - target.z(), std::max(0.1, dist)));
}

// Keys every track of `side` to its current (last) value at `time`: holds between events.
void hold_arm(Tracks& k, int side, double time) {
  if (!k.wrist[side].t.empty()) k.wrist[side].key(time, k.wrist[side].v.back());
  if (!k.pole[side].t.empty()) k.pole[side].key(time, k.pole[side].v.back());
  if (!k.hand_dir[side].t.empty()) k.hand_dir[side].key(time, k.hand_dir[side].v.back());
  k.weight[side].key(time, k.weight[side].last());
  k.elevation[side].key(time, k.elevation[side].last());
  k.protraction[side].key(time, k.protraction[side].last());
}
void arm_key(Tracks& k, int side, double time, const Vec3& wrist, const Vec3& pole, const Vec3& hand_dir, double weight,
             double elevation = 0, double protraction = 0) {
  k.wrist[side].key(time, wrist);
  k.pole[side].key(time, pole);
  k.hand_dir[side].key(time, hand_dir);
  k.weight[side].key(time, weight);
  k.elevation[side].key(time, elevation);
  k.protraction[side].key(time, protraction);
}
double uni(Rng& rng, double a, double b) { return a + (b - a) * rng.uniform_double(); }

// --- the gestures -------------------------------------------------------------------------

void wave(const HumanGeometry& g, const SynthParams& p, Rng& rng, double T, Tracks& k) {
  const std::array<bool, 2> active = {p.kind != SynthKind::WaveRight, p.kind != SynthKind::WaveLeft};
  k.osc = Oscillation::Wave;
  k.forearm = g.forearm_length;
  k.osc_hz = uni(rng, 1.6, 2.6);
  double t = uni(rng, 0.2, 0.8);
  const double look = uni(rng, -0.3, 0.3);
  k.gaze_weight.key(0, 0);
  while (t + 2.0 < T) {
    const double raise = uni(rng, 0.45, 0.7), lower = uni(rng, 0.55, 0.8);
    const double waving = std::min(p.repetitions / k.osc_hz, T - t - raise - lower - 0.1);
    if (waving < 0.5) break;
    const double top = p.target_height + uni(rng, -0.04, 0.04);
    const double amp = uni(rng, 0.35, 0.55);
    for (int side = 0; side < 2; ++side) {
      if (!active[side]) continue;
      const double s = side_sign(side);
      const Vec3 sh = shoulder_rest(g, side);
      const Vec3 elbow = sh + Vec3(0.06, s * 0.24, std::clamp(top - g.forearm_length - sh.z(), -0.05, 0.2));
      const Vec3 wrist = elbow + Vec3(0, 0, g.forearm_length);
      const Vec3 pole(-0.1, s * 0.7, -1.0), hand(0.1, s * 0.05, 1.0);
      hold_arm(k, side, t);
      if (k.weight[side].t.size() == 1) k.weight[side].v[0] = 0;
      arm_key(k, side, t + raise, wrist, pole, hand, 1.0, 0.22, 0.05);
      hold_arm(k, side, t + raise + waving);
      arm_key(k, side, t + raise + waving + lower, wrist + Vec3(0, 0, -0.3), pole, hand, 0.0, 0, 0);
      k.osc_amp[side].key(t + raise * 0.6, 0);
      k.osc_amp[side].key(t + raise + 0.15, amp);
      k.osc_amp[side].key(t + raise + waving - 0.1, amp);
      k.osc_amp[side].key(t + raise + waving + 0.2, 0);
      k.torso_roll.key(t, 0);
      k.torso_roll.key(t + raise, active[0] && active[1] ? 0.0 : -s * 0.05);
      k.torso_roll.key(t + raise + waving, k.torso_roll.last());
      k.torso_roll.key(t + raise + waving + lower, 0);
    }
    k.osc_t0 = t + raise;
    k.gaze_weight.key(t, 0);
    k.gaze_yaw.key(t, look);
    k.gaze_pitch.key(t, 0.0);
    k.gaze_weight.key(t + raise, 1);
    k.gaze_weight.key(t + raise + waving, 1);
    k.gaze_weight.key(t + raise + waving + lower, 0);
    break;  // one bout per clip (the oscillation phase is shared)
  }
}

void reach(const HumanGeometry& g, const SynthParams& p, Rng& rng, double T, Tracks& k) {
  double t = uni(rng, 0.2, 0.7);
  const std::array<bool, 2> active = {p.side >= 0, p.side <= 0};
  for (int rep = 0; rep < p.repetitions; ++rep) {
    const double out = uni(rng, 0.7, 1.0), hold = uni(rng, 0.3, 0.7), back = uni(rng, 0.7, 1.0);
    if (t + out + hold + back > T - 0.1) break;
    double z = rep == 0 ? p.target_height : std::clamp(p.target_height + uni(rng, -0.5, 0.5), 0.3, 2.0);
    if (p.walking) z = std::max(z, 0.9);
    const double x = p.target_distance + uni(rng, -0.05, 0.05);
    const Bend b = p.walking ? Bend{} : bend_for(g, z);
    Vec3 gaze_target(x, 0, z);
    for (int side = 0; side < 2; ++side) {
      if (!active[side]) continue;
      const double s = side_sign(side);
      const double y = s * (active[0] && active[1] ? 0.16 : uni(rng, 0.12, 0.35));
      const Vec3 target(x + 0.3 * std::sin(b.trunk), y, z);
      gaze_target = target;
      const Vec3 sh = shoulder_rest(g, side) + Vec3(0.35 * std::sin(b.trunk), 0, -b.squat);
      const Vec3 hand = normalized_or(target - sh, Vec3(1, 0, 0));
      const double high = std::clamp((z - sh.z()) / 0.4, 0.0, 1.0);
      const Vec3 pole = lerp(Vec3(-0.4, s * 0.6, -1.0), Vec3(0.0, s * 1.0, -0.3), high);
      hold_arm(k, side, t);
      if (k.weight[side].t.size() == 1) k.weight[side].v[0] = 0;
      arm_key(k, side, t + out, target, pole, hand, 1.0, 0.1 + 0.2 * high, 0.12);
      hold_arm(k, side, t + out + hold);
      arm_key(k, side, t + out + hold + back, target, pole, hand, 0.0, 0, 0);
    }
    const double twist = (active[0] && active[1]) ? 0.0 : -0.15 * p.side;
    const double keys[] = {t, t + out, t + out + hold, t + out + hold + back};
    const double on[] = {0, 1, 1, 0};
    for (int i = 0; i < 4; ++i) {
      k.trunk.key(keys[i], on[i] * b.trunk);
      k.squat.key(keys[i], on[i] * b.squat);
      k.back.key(keys[i], on[i] * b.back);
      k.torso_yaw.key(keys[i], -on[i] * twist);
      k.gaze_weight.key(keys[i], 0.8 * on[i]);
      gaze_at(k, g, keys[i], gaze_target, on[i] * b.squat);
    }
    t += out + hold + back + uni(rng, 0.2, 0.6);
  }
}

void punch(const HumanGeometry& g, const SynthParams& p, Rng& rng, double T, Tracks& k) {
  const double guard_in = uni(rng, 0.5, 0.7), guard_out = uni(rng, 0.5, 0.7);
  const double t_start = uni(rng, 0.2, 0.5);
  auto guard = [&](int side) {
    const double s = side_sign(side);
    return Vec3(0.24 + uni(rng, -0.02, 0.03), s * 0.13, shoulder_rest(g, side).z() + uni(rng, -0.02, 0.04));
  };
  std::array<Vec3, 2> guard_pos = {guard(0), guard(1)};
  for (int side = 0; side < 2; ++side) {
    const double s = side_sign(side);
    k.weight[side].key(t_start, 0);
    arm_key(k, side, t_start + guard_in, guard_pos[side], Vec3(-0.2, s * 0.5, -1), Vec3(0.5, -s * 0.2, 0.85), 1.0, 0.05, 0.1);
  }
  double t = t_start + guard_in + uni(rng, 0.1, 0.4);
  int side = p.side > 0 ? 0 : (p.side < 0 ? 1 : static_cast<int>(rng.below(2)));
  const double end = T - guard_out - 0.2;
  for (int rep = 0; rep < p.repetitions; ++rep) {
    const double ext = uni(rng, 0.2, 0.26), hold = 0.05, ret = uni(rng, 0.3, 0.38);
    if (t + ext + hold + ret > end) break;
    const double s = side_sign(side);
    const Vec3 sh = shoulder_rest(g, side);
    const Vec3 target(sh.x() + 0.9 * (g.upper_arm_length + g.forearm_length), s * 0.03,
                      p.target_height + uni(rng, -0.05, 0.05));
    hold_arm(k, side, t);
    arm_key(k, side, t + ext, target, Vec3(-0.3, s * 0.8, -0.5), Vec3(1, 0, 0), 1.0, 0.05, 0.3);
    hold_arm(k, side, t + ext + hold);
    arm_key(k, side, t + ext + hold + ret, guard_pos[side], Vec3(-0.2, s * 0.5, -1), Vec3(0.5, -s * 0.2, 0.85), 1.0,
            0.05, 0.1);
    const double keys[] = {t, t + ext, t + ext + hold, t + ext + hold + ret};
    const double on[] = {0, 1, 1, 0};
    for (int i = 0; i < 4; ++i) {
      k.torso_yaw.key(keys[i], -s * 0.28 * on[i]);
      k.pelvis_yaw.key(keys[i], -s * 0.1 * on[i]);
    }
    t += ext + hold + ret + uni(rng, 0.15, 0.6);
    if (p.side == 0 || rng.uniform_double() < 0.25) side = 1 - side;
  }
  for (int s = 0; s < 2; ++s) {
    hold_arm(k, s, std::max(t, end));
    const double sg = side_sign(s);
    arm_key(k, s, std::max(t, end) + guard_out, guard_pos[s] + Vec3(-0.1, 0, -0.4), Vec3(-0.2, sg * 0.5, -1),
            Vec3(0, 0, -1), 0.0, 0, 0);
  }
}

void lift_box(const HumanGeometry& g, const SynthParams& p, Rng& rng, double T, Tracks& k) {
  const double half = uni(rng, 0.14, 0.22);
  const double grip_in = 0.03;
  // Returns a Vec3, not an Eigen expression (which would refer to the temporary Vec3).
  auto grip = [&](int side, const Vec3& center, double top) -> Vec3 {
    return center + Vec3(0, side_sign(side) * (half + grip_in), top - center.z() + 0.02);
  };
  const Vec3 hand_down(0.15, 0, -1), carry_center(0.33, 0, 1.0);
  const double carry_top = carry_center.z() + 0.5 * p.target_height;
  if (p.walking) {  // carry a box the whole clip
    for (int side = 0; side < 2; ++side) {
      const double s = side_sign(side);
      arm_key(k, side, 0, grip(side, carry_center, carry_top), Vec3(-0.5, s * 0.6, -0.6), hand_down, 1.0, 0.05, 0.1);
    }
    return;
  }
  const double box_h = p.target_height;
  const Vec3 floor_center(p.target_distance + 0.1, 0, 0.5 * box_h);
  const Bend b = bend_for(g, box_h + 0.05);
  double t = uni(rng, 0.3, 0.8);
  for (int rep = 0; rep < p.repetitions; ++rep) {
    const double down = uni(rng, 1.0, 1.3), grab = uni(rng, 0.2, 0.3), lift = uni(rng, 0.9, 1.2);
    const double hold = uni(rng, 0.6, 1.2), put = uni(rng, 1.0, 1.2), release = 0.2, up = uni(rng, 0.8, 1.0);
    const bool put_back = t + down + grab + lift + hold + put + release + up < T - 0.1;
    if (!put_back && t + down + grab + lift + 0.3 > T) break;
    const double t_grip = t + down, t_lift = t_grip + grab, t_up = t_lift + lift, t_hold = t_up + hold;
    for (int side = 0; side < 2; ++side) {
      const double s = side_sign(side);
      const Vec3 pole(-0.4, s * 0.8, -0.4);
      hold_arm(k, side, t);
      if (k.weight[side].t.size() == 1) k.weight[side].v[0] = 0;
      arm_key(k, side, t_grip, grip(side, floor_center, box_h), pole, hand_down, 1.0, 0.05, 0.2);
      hold_arm(k, side, t_lift);
      arm_key(k, side, t_up, grip(side, carry_center, carry_top), pole, hand_down, 1.0, 0.05, 0.1);
      if (put_back) {
        hold_arm(k, side, t_hold);
        arm_key(k, side, t_hold + put, grip(side, floor_center, box_h), pole, hand_down, 1.0, 0.05, 0.2);
        hold_arm(k, side, t_hold + put + release);
        arm_key(k, side, t_hold + put + release + up, grip(side, floor_center, box_h) + Vec3(-0.1, 0, 0.3), pole, hand_down,
                0.0, 0, 0);
      }
    }
    std::vector<double> keys = {t, t_grip, t_lift, t_up};
    std::vector<double> on = {0, 1, 1, 0};
    if (put_back) {
      keys.insert(keys.end(), {t_hold, t_hold + put, t_hold + put + release, t_hold + put + release + up});
      on.insert(on.end(), {0, 1, 1, 0});
    }
    for (size_t i = 0; i < keys.size(); ++i) {
      k.trunk.key(keys[i], on[i] * b.trunk);
      k.squat.key(keys[i], on[i] * b.squat);
      k.back.key(keys[i], on[i] * b.back);
      k.gaze_weight.key(keys[i], 0.7);
      k.gaze_yaw.key(keys[i], 0);
      k.gaze_pitch.key(keys[i], on[i] > 0 ? 0.7 : 0.25);
    }
    if (!put_back) break;
    t = t_hold + put + release + up + uni(rng, 0.2, 0.5);
  }
}

void clap(const HumanGeometry& g, const SynthParams& p, Rng& rng, double T, Tracks& k) {
  (void)g;
  k.osc = Oscillation::Clap;
  k.osc_hz = uni(rng, 1.8, 2.8);
  const double raise = uni(rng, 0.45, 0.65), lower = uni(rng, 0.5, 0.7);
  const double t = uni(rng, 0.2, 0.7);
  const double clapping = std::min(p.repetitions / k.osc_hz, T - t - raise - lower - 0.1);
  if (clapping < 0.5) return;
  const double amp = uni(rng, 0.1, 0.16);
  for (int side = 0; side < 2; ++side) {
    const double s = side_sign(side);
    const Vec3 meet(p.target_distance, s * 0.03, p.target_height);
    const Vec3 pole(-0.3, s * 0.8, -0.8), hand(0.7, -s * 0.1, 0.6);
    k.weight[side].key(t, 0);
    arm_key(k, side, t + raise, meet, pole, hand, 1.0, 0.05, 0.15);
    hold_arm(k, side, t + raise + clapping);
    arm_key(k, side, t + raise + clapping + lower, meet + Vec3(-0.1, s * 0.1, -0.35), pole, hand, 0.0, 0, 0);
    k.osc_amp[side].key(t, amp);
    k.osc_amp[side].key(t + raise + clapping, amp);
    k.osc_amp[side].key(t + raise + clapping + lower, amp);
  }
  k.osc_t0 = t + raise;
}

}  // namespace

void plan_gesture(const HumanGeometry& g, const SynthParams& p, Rng& rng, std::vector<FramePlan>& plan) {
  const int F = static_cast<int>(plan.size());
  const double T = (F - 1) / p.fps;
  Tracks k;
  switch (p.kind) {
    case SynthKind::WaveLeft:
    case SynthKind::WaveRight:
    case SynthKind::WaveBoth: wave(g, p, rng, T, k); break;
    case SynthKind::Reach: reach(g, p, rng, T, k); break;
    case SynthKind::Punch: punch(g, p, rng, T, k); break;
    case SynthKind::LiftBox: lift_box(g, p, rng, T, k); break;
    case SynthKind::Clap: clap(g, p, rng, T, k); break;
    default: return;
  }
  for (int f = 0; f < F; ++f) {
    FramePlan& P = plan[f];
    const double t = f / p.fps;
    const Mat3 B = rot_z(P.body_yaw);
    auto world = [&](const Vec3& local) { return Vec3(P.body_origin + B * local); };
    for (int side = 0; side < 2; ++side) {
      const double w = clamp01(k.weight[side].at(t));
      P.goal_weight[side] = w;
      if (w <= 0 && k.wrist[side].t.empty()) continue;
      const double s = side_sign(side);
      Vec3 wrist = k.wrist[side].at(t, Vec3(0.2, s * 0.2, 1.0));
      Vec3 hand = k.hand_dir[side].at(t, Vec3(0, 0, -1));
      const double amp = k.osc_amp[side].at(t);
      if (k.osc == Oscillation::Wave && amp != 0) {
        // Forearm swinging about the elbow in the frontal plane: the wrist on a circle.
        const double a = amp * std::sin(2 * kPi * k.osc_hz * (t - k.osc_t0));
        wrist += k.forearm * Vec3(0, s * std::sin(a), std::cos(a) - 1);
        hand = rot_x(-s * a) * hand;  // the hand turns with the forearm
      } else if (k.osc == Oscillation::Clap) {
        // Hands parted sideways between claps; they meet at the wrist track.
        const double open = 0.5 * (1 - std::cos(2 * kPi * k.osc_hz * (t - k.osc_t0)));
        wrist.y() += s * amp * (t < k.osc_t0 ? 1.0 : open);
      }
      P.goal[side].wrist = world(wrist);
      P.goal[side].pole = B * normalized_or(k.pole[side].at(t, Vec3(-0.3, s * 0.6, -1)), Vec3(0, 0, -1));
      P.goal[side].hand_dir = B * normalized_or(hand, Vec3(0, 0, -1));
      P.goal[side].clavicle_elevation = k.elevation[side].at(t);
      P.goal[side].clavicle_protraction = k.protraction[side].at(t);
    }
    const double trunk = k.trunk.at(t);
    P.pelvis.z() -= k.squat.at(t);
    P.pelvis += B * Vec3(-k.back.at(t), 0, 0);
    P.pelvis_pitch += 0.45 * trunk;
    P.torso_pitch += 0.55 * trunk;
    P.torso_yaw += k.torso_yaw.at(t);
    P.torso_roll += k.torso_roll.at(t);
    P.pelvis_yaw += k.pelvis_yaw.at(t);
    const double gw = clamp01(k.gaze_weight.at(t));
    if (gw > 0) {
      P.gaze_yaw = lerp(P.gaze_yaw, P.body_yaw + k.gaze_yaw.at(t), gw);
      P.gaze_pitch = lerp(P.gaze_pitch, k.gaze_pitch.at(t) - trunk * 0.2, gw);
    }
  }
}

}  // namespace mf::kin::synth_detail
