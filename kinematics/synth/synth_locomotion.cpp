// Lower body of the motion synthesiser: root path, gait timing, footstep planner, foot
// timelines (stance pivots and swings), pelvis motion, standing and jumps (see synth.h for the
// model, synth_internal.h for the frames). Every function fills per-frame FramePlan entries at
// t = f / fps; nothing here touches joint rotations (synth.cpp poses the plan).
#include <algorithm>
#include <cmath>

#include "kinematics/synth/synth_internal.h"

namespace mf::kin::synth_detail {

// --- small math -------------------------------------------------------------------------------

double cycloid(double s) {
  s = clamp01(s);
  return s - std::sin(2 * kPi * s) / (2 * kPi);
}
double ease_out(double s) {
  s = clamp01(s);
  const double u = 1 - s;
  return 1 - u * u * u * (1 + 3 * s);
}
// Ease-in: the mirror of ease_out, slow start: s^3 (4 - 3 s).
static double ease_in(double s) {
  s = clamp01(s);
  return s * s * s * (4 - 3 * s);
}
Mat3 rot_x(double a) { return Eigen::AngleAxisd(a, Vec3::UnitX()).toRotationMatrix(); }
Mat3 rot_y(double a) { return Eigen::AngleAxisd(a, Vec3::UnitY()).toRotationMatrix(); }
Mat3 rot_z(double a) { return Eigen::AngleAxisd(a, Vec3::UnitZ()).toRotationMatrix(); }
Mat3 rot_zyx(double yaw, double pitch, double roll) { return rot_z(yaw) * rot_y(pitch) * rot_x(roll); }
Vec3 normalized_or(const Vec3& v, const Vec3& fallback) {
  const double n = v.norm();
  return n > 1e-12 ? Vec3(v / n) : fallback;
}
Mat3 rotation_between(const Vec3& a, const Vec3& b, double max_angle) {
  const Vec3 axis = a.cross(b);
  const double s = axis.norm(), c = a.dot(b);
  double angle = std::atan2(s, c);
  if (s < 1e-12) return Mat3::Identity();  // parallel (antiparallel never asked for here)
  angle = std::min(angle, max_angle);
  return Eigen::AngleAxisd(angle, axis / s).toRotationMatrix();
}
static double wrap_pi(double a) {
  a = std::fmod(a + kPi, 2 * kPi);
  if (a < 0) a += 2 * kPi;
  return a - kPi;
}

Mat3 pelvis_rotation(const FramePlan& f) { return rot_zyx(f.pelvis_yaw, f.pelvis_pitch, f.pelvis_roll); }
Vec3 hip_position(const HumanGeometry& g, const FramePlan& f, int side) {
  return f.pelvis + pelvis_rotation(f) * g.hip_offset[side];
}

// --- feet ---------------------------------------------------------------------------------------

// Pitch of a stance at t: keys interpolated with each segment's shape.
double stance_pitch(const Stance& s, double t) {
  const auto& k = s.keys;
  if (k.empty()) return 0;
  if (t <= k.front().t) return k.front().pitch;
  for (size_t i = 1; i < k.size(); ++i) {
    if (t <= k[i].t) {
      const double span = k[i].t - k[i - 1].t;
      const double u = span > 0 ? (t - k[i - 1].t) / span : 1.0;
      double w = 0;
      switch (k[i].shape) {
        case PitchShape::MinJerk: w = min_jerk(u); break;
        case PitchShape::EaseOut: w = ease_out(u); break;
        case PitchShape::Hold: w = 0; break;
      }
      if (k[i].shape == PitchShape::Hold) return k[i - 1].pitch;
      // A heel-lifting segment that starts flat and pivots on the heel (pitch rising from 0)
      // starts slowly so the toe leaves the ground almost vertically.
      if (k[i].shape == PitchShape::MinJerk && k[i - 1].pitch == 0 && k[i].pitch > 0) w = ease_in(u);
      return lerp(k[i - 1].pitch, k[i].pitch, w);
    }
  }
  return k.back().pitch;
}

// R_foot = Rz(yaw) Ry(-pitch): toes up for pitch > 0.
static Mat3 foot_rotation(double yaw, double pitch) { return rot_z(yaw) * rot_y(-pitch); }
static Vec3 heel_of(const HumanGeometry& g, const Vec3& toe, double yaw) {
  return toe + rot_z(yaw) * (g.heel_offset - g.toe_offset);
}

// Pivot on the heel for pitch > 0 (heel rocker, heel-first lift), on the toe joint otherwise.
Vec3 ankle_from_toe(const HumanGeometry& g, const Vec3& toe, double yaw, double pitch) {
  const Mat3 r = foot_rotation(yaw, pitch);
  if (pitch > 0) return heel_of(g, toe, yaw) - r * g.heel_offset;
  return toe - r * g.toe_offset;
}

FootState evaluate_foot(const HumanGeometry& g, const FootTimeline& line, double t, double pelvis_z) {
  FootState st;
  const auto& S = line.stances;
  // k: the first stance not over by t; in it, held before the first or after the last, or in
  // the swing from k - 1 to k.
  size_t k = 0;
  while (k + 1 < S.size() && t > S[k].t_off) ++k;
  if (t >= S[k].t_on || k == 0 || t > S[k].t_off) {
    const Stance& s = S[k];
    const double tc = std::clamp(t, s.t_on, s.t_off);
    st.pitch = stance_pitch(s, tc);
    st.yaw = s.yaw;
    st.ankle = ankle_from_toe(g, s.toe, s.yaw, st.pitch);
    st.toe_flat = 1;
    st.in_contact = true;
    return st;
  }
  // Swing from stance k - 1 to k.
  const Stance &a = S[k - 1], &b = S[k];
  const SwingStyle& sw = line.swings[k - 1];
  const double T = b.t_on - a.t_off;
  const double s = (t - a.t_off) / T;
  const double pitch0 = a.keys.back().pitch, pitch1 = b.keys.front().pitch;
  const double lam0 = pitch0 > 0 ? 0.0 : 1.0, lam1 = pitch1 > 0 ? 0.0 : 1.0;  // 1 = toe, 0 = heel
  const Vec3 p0 = pitch0 > 0 ? heel_of(g, a.toe, a.yaw) : a.toe;
  const Vec3 p1 = pitch1 > 0 ? heel_of(g, b.toe, b.yaw) : b.toe;
  const double m = min_jerk(s);
  st.pitch = lerp(pitch0, pitch1, m);
  st.yaw = a.yaw + wrap_pi(b.yaw - a.yaw) * m;
  const double lam = lerp(lam0, lam1, m);
  // Horizontal: cycloidal between the vertical lift and set-down.
  const double ha = std::min(0.3, sw.lift_time / T), hb = std::min(0.3, sw.set_time / T);
  const double h = cycloid((s - ha) / (1 - ha - hb));
  Vec3 ref = lerp(p0, p1, h);
  if (sw.flight) {
    // Follows the pelvis above its take-off height, plus a tuck.
    const double tuck = sw.clearance * std::pow(std::sin(kPi * s), 2);
    ref.z() = std::max(0.0, pelvis_z - sw.flight_base) + tuck;
  } else {
    const double rise = std::clamp(2.2 * ha, 0.15, 0.45), fall = std::clamp(2.2 * hb, 0.15, 0.45);
    ref.z() = sw.clearance * min_jerk(s / rise) * min_jerk((1 - s) / fall);
  }
  const Mat3 r = foot_rotation(st.yaw, st.pitch);
  st.ankle = ref - r * lerp(g.heel_offset, g.toe_offset, lam);
  st.toe_flat = 1 - min_jerk(s / 0.4);
  st.in_contact = false;
  return st;
}

// --- root path ------------------------------------------------------------------------------

namespace {

// Heading theta(t) and position c(t) of the path's centre line, integrated from the curvature
// on a fine grid (dt = 1/480 s) over [t_begin, t_end]; c(0) = 0, theta(0) = theta0.
struct Path {
  double t_begin = 0, dt = 1.0 / 480;
  std::vector<double> theta;
  std::vector<Eigen::Vector2d> xy;

  template <class Curvature>
  void build(double t0, double t1, double theta0, double speed, Curvature kappa) {
    t_begin = t0;
    const int n = static_cast<int>(std::ceil((t1 - t0) / dt)) + 2;
    theta.assign(n, 0);
    xy.assign(n, Eigen::Vector2d::Zero());
    for (int i = 1; i < n; ++i) {
      const double ta = t0 + (i - 1) * dt, tb = ta + dt;
      theta[i] = theta[i - 1] + 0.5 * (kappa(ta) + kappa(tb)) * speed * dt;
      const double tm = 0.5 * (theta[i] + theta[i - 1]);
      xy[i] = xy[i - 1] + speed * dt * Eigen::Vector2d(std::cos(tm), std::sin(tm));
    }
    // Shift so that c(0) = 0 and theta(0) = theta0.
    const double th0 = heading(0), dth = theta0 - th0;
    const Eigen::Vector2d c0 = position(0);
    const Eigen::Rotation2Dd rot(dth);
    for (int i = 0; i < n; ++i) {
      theta[i] += dth;
      xy[i] = rot * (xy[i] - c0);
    }
  }
  double heading(double t) const {
    const double u = (t - t_begin) / dt;
    const int i = std::clamp(static_cast<int>(std::floor(u)), 0, static_cast<int>(theta.size()) - 2);
    const double w = u - i;
    return theta[i] + (theta[i + 1] - theta[i]) * w;
  }
  Eigen::Vector2d position(double t) const {
    const double u = (t - t_begin) / dt;
    const int i = std::clamp(static_cast<int>(std::floor(u)), 0, static_cast<int>(xy.size()) - 2);
    const double w = u - i;
    return xy[i] + (xy[i + 1] - xy[i]) * w;
  }
};

enum class GaitType { Walk, Run, Side, Back, Crouch };

// Everything the gait depends on besides the path (units: s, m, rad).
struct Gait {
  GaitType type = GaitType::Walk;
  double cadence = 1;      // cycles per second (two steps)
  double duty = 0.6;       // stance fraction of a cycle, per foot
  double width = 0.18;     // lateral distance between the ankles
  double toe_out = 0.08;
  double facing_offset = 0;  // facing yaw - travel heading
  double height = 0.93;    // nominal pelvis height
  double bob = 0.02, sway = 0.02, yaw_amp = 0.06, roll_amp = 0.03, pelvis_pitch = 0.03;
  double torso_pitch = 0.03;
  double arm_amp = 0.3, elbow = 0.3, abduction = 0.12;
  SwingStyle swing;
  // Stance pitch profile: strike pitch (+ heel first, - toe first), flat / heel-off times as
  // stance fractions, lift-off pitch (- heel up, + toes up for a heel-last lift), run mid pitch.
  double strike_pitch = 0.25, flat_at = 0.2, heel_off_at = 0.5, lift_pitch = -0.5, mid_pitch = 0;
};

Gait make_gait(const HumanGeometry& g, GaitType type, double v, double crouch, Rng& rng) {
  auto jitter = [&](double scale) { return 1 + scale * (2 * rng.uniform_double() - 1); };
  Gait G;
  G.type = type;
  const double stand = g.stand_height;
  switch (type) {
    case GaitType::Walk:
      G.cadence = 0.93 * std::pow(v, 0.38) * jitter(0.04);
      G.duty = 0.64 - 0.035 * v;
      G.width = 0.17 * jitter(0.15);
      G.height = stand - 0.012 - 0.012 * v;
      G.bob = (0.008 + 0.01 * std::min(v, 2.0)) * jitter(0.2);
      G.sway = std::max(0.012, 0.034 - 0.01 * v) * jitter(0.2);
      G.yaw_amp = (0.04 + 0.03 * v) * jitter(0.2);
      G.roll_amp = 0.035 * jitter(0.3);
      G.pelvis_pitch = 0.03;
      G.torso_pitch = 0.02 + 0.02 * v;
      G.arm_amp = (0.18 + 0.14 * v) * jitter(0.2);
      G.elbow = 0.25 + 0.12 * v;
      G.abduction = 0.12;
      G.swing.clearance = 0.05 + 0.012 * v;
      G.swing.lift_time = 0.06;
      G.swing.set_time = 0.05;
      G.strike_pitch = 0.2 + 0.05 * v;
      G.flat_at = 0.25;
      G.heel_off_at = 0.52;
      G.lift_pitch = -(0.45 + 0.12 * v);
      break;
    case GaitType::Run:
      G.cadence = (1.22 + 0.07 * v) * jitter(0.03);
      G.duty = 0.42 - 0.025 * v;
      G.width = 0.1 * jitter(0.2);
      G.height = stand - 0.045;
      {
        const double w = 2 * kPi * 2 * G.cadence;  // vertical oscillation: two per cycle
        G.bob = std::min(0.055, 1.0 * kGravity / (w * w));
      }
      G.sway = 0.012;
      G.yaw_amp = 0.08 * jitter(0.2);
      G.roll_amp = 0.03;
      G.pelvis_pitch = 0.08;
      G.torso_pitch = 0.08 + 0.025 * v;
      G.arm_amp = (0.45 + 0.05 * v) * jitter(0.15);
      G.elbow = 1.45 * jitter(0.08);
      G.abduction = 0.2;
      G.swing.clearance = 0.09 + 0.03 * v;
      G.swing.lift_time = 0.05;
      G.swing.set_time = 0.045;
      G.strike_pitch = -0.25;
      G.mid_pitch = -0.06;
      G.lift_pitch = -0.75;
      break;
    case GaitType::Side:
      G.cadence = (0.95 + 0.25 * v) * jitter(0.05);
      G.duty = 0.7;
      G.width = (0.36 + 0.12 * v) * jitter(0.08);
      G.toe_out = 0.1;
      G.height = stand - 0.02;
      G.bob = 0.008;
      G.sway = 0.0;
      G.yaw_amp = 0.0;
      G.roll_amp = 0.02;
      G.torso_pitch = 0.03;
      G.arm_amp = 0.0;
      G.elbow = 0.3;
      G.abduction = 0.25;
      G.swing.clearance = 0.05;
      G.swing.lift_time = 0.06;
      G.swing.set_time = 0.06;
      G.strike_pitch = -0.1;
      G.flat_at = 0.2;
      G.heel_off_at = 0.75;
      G.lift_pitch = -0.15;
      break;
    case GaitType::Back:
      G.cadence = (0.8 + 0.25 * v) * jitter(0.05);
      G.duty = 0.63;
      G.width = 0.19 * jitter(0.1);
      G.height = stand - 0.02;
      G.bob = 0.01;
      G.sway = 0.025;
      G.yaw_amp = 0.04;
      G.roll_amp = 0.03;
      G.torso_pitch = -0.01;
      G.arm_amp = 0.15;
      G.elbow = 0.35;
      G.abduction = 0.14;
      G.swing.clearance = 0.05;
      G.swing.lift_time = 0.06;
      G.swing.set_time = 0.06;
      G.strike_pitch = -0.25;
      G.flat_at = 0.25;
      G.heel_off_at = 0.62;
      G.lift_pitch = 0.22;
      break;
    case GaitType::Crouch:
      G.cadence = 0.8 * std::pow(v, 0.3) * jitter(0.05);
      G.duty = 0.68;
      G.width = 0.22 * jitter(0.1);
      G.height = stand - crouch;
      G.bob = 0.01;
      G.sway = 0.03;
      G.yaw_amp = 0.05;
      G.roll_amp = 0.03;
      G.pelvis_pitch = 0.1 + 0.6 * crouch;
      G.torso_pitch = 0.15 + 0.9 * crouch;
      G.arm_amp = 0.15;
      G.elbow = 0.8;
      G.abduction = 0.2;
      G.swing.clearance = 0.05;
      G.swing.lift_time = 0.06;
      G.swing.set_time = 0.06;
      G.strike_pitch = 0.12;
      G.flat_at = 0.25;
      G.heel_off_at = 0.6;
      G.lift_pitch = -0.35;
      break;
  }
  return G;
}

// Stance pitch keys for a gait.
std::vector<PitchKey> stance_keys(const Gait& G, double t_on, double t_off) {
  const double T = t_off - t_on;
  std::vector<PitchKey> k;
  if (G.type == GaitType::Run) {
    k.push_back({t_on, G.strike_pitch, PitchShape::MinJerk});
    k.push_back({t_on + 0.45 * T, G.mid_pitch, PitchShape::MinJerk});
    k.push_back({t_off, G.lift_pitch, PitchShape::MinJerk});
    return k;
  }
  k.push_back({t_on, G.strike_pitch, PitchShape::MinJerk});
  k.push_back({t_on + G.flat_at * T, 0.0, PitchShape::EaseOut});
  k.push_back({t_on + G.heel_off_at * T, 0.0, PitchShape::Hold});
  k.push_back({t_off, G.lift_pitch, PitchShape::MinJerk});
  return k;
}

// Golden-section minimisation of f on [a, b].
template <class F>
double golden_min(F f, double a, double b, int iters = 30) {
  const double r = 0.6180339887498949;
  double c = b - r * (b - a), d = a + r * (b - a);
  double fc = f(c), fd = f(d);
  for (int i = 0; i < iters; ++i) {
    if (fc < fd) {
      b = d, d = c, fd = fc, c = b - r * (b - a), fc = f(c);
    } else {
      a = c, c = d, fc = fd, d = a + r * (b - a), fd = f(d);
    }
  }
  return 0.5 * (a + b);
}

}  // namespace

// --- locomotion -------------------------------------------------------------------------------

void plan_locomotion(const HumanGeometry& g, const SynthParams& p, Rng& rng, std::vector<FramePlan>& plan) {
  const int F = static_cast<int>(plan.size());
  const double T = (F - 1) / p.fps, v = p.speed;
  GaitType type = GaitType::Walk;
  switch (p.kind) {
    case SynthKind::Run: type = GaitType::Run; break;
    case SynthKind::Turn: type = v > 2.0 ? GaitType::Run : GaitType::Walk; break;
    case SynthKind::SideStep: type = GaitType::Side; break;
    case SynthKind::Backward: type = GaitType::Back; break;
    case SynthKind::CrouchWalk: type = GaitType::Crouch; break;
    default: type = GaitType::Walk; break;
  }
  Gait G = make_gait(g, type, v, p.crouch_depth, rng);
  G.arm_amp *= p.arm_swing;
  if (type == GaitType::Back) G.facing_offset = kPi;
  if (type == GaitType::Side) G.facing_offset = -(p.side >= 0 ? 1.0 : -1.0) * kPi / 2;

  // Curvature over time: constant, or turn segments (straight, ramp in, hold, ramp out).
  struct TurnSeg {
    double t0, t1, t2, t3, kappa;
  };
  std::vector<TurnSeg> turns;
  if (p.kind == SynthKind::Turn) {
    double t = 0.3 + 0.9 * rng.uniform_double();
    double sign = 1;
    while (t < T) {
      const double ramp_in = 0.4 + 0.4 * rng.uniform_double(), hold = 0.8 + 1.6 * rng.uniform_double();
      const double ramp_out = 0.4 + 0.4 * rng.uniform_double();
      const double scale = 0.6 + 0.4 * rng.uniform_double();
      turns.push_back({t, t + ramp_in, t + ramp_in + hold, t + ramp_in + hold + ramp_out, sign * p.curvature * scale});
      if (p.turn_sign_changes) sign = -sign;
      t += ramp_in + hold + ramp_out + 0.3 + 1.0 * rng.uniform_double();
    }
    if (!turns.empty()) turns.front().kappa = p.curvature;  // the first turn reaches the requested peak
  }
  auto kappa = [&](double t) {
    if (p.kind != SynthKind::Turn) return p.curvature;
    double k = 0;
    for (const TurnSeg& s : turns) {
      if (t <= s.t0 || t >= s.t3) continue;
      k += s.kappa * (t < s.t1 ? min_jerk((t - s.t0) / (s.t1 - s.t0)) : t > s.t2 ? 1 - min_jerk((t - s.t2) / (s.t3 - s.t2)) : 1.0);
    }
    return k;
  };
  const double pad = 3.0;
  Path path;
  path.build(-pad, T + pad, p.heading - G.facing_offset, v, kappa);
  auto facing = [&](double t) { return path.heading(t) + G.facing_offset; };

  // Gait phase phi(t) = phi0 + cadence t; left stance on [k, k + duty), right on [k + 1/2, ...).
  const double phi0 = rng.uniform_double();
  const double f = G.cadence;
  const double hip_z = G.height + g.hip_offset[0].z();

  for (int side = 0; side < 2; ++side) {
    FootTimeline line;
    const double shift = side == 0 ? 0.0 : 0.5;
    const int k0 = static_cast<int>(std::floor(phi0 - pad * f)) - 1, k1 = static_cast<int>(std::ceil(phi0 + (T + pad) * f)) + 1;
    for (int k = k0; k <= k1; ++k) {
      Stance st;
      st.t_on = (k + shift - phi0) / f;
      st.t_off = st.t_on + G.duty / f;
      if (st.t_off < -pad + 0.5 || st.t_on > T + pad - 0.5) continue;
      st.keys = stance_keys(G, st.t_on, st.t_off);
      const double tm = 0.5 * (st.t_on + st.t_off);
      const double psi = facing(tm);
      st.yaw = psi + side_sign(side) * G.toe_out;
      const Eigen::Vector2d c = path.position(tm);
      const Mat3 Rf = rot_z(psi);
      // Foothold: the flat ankle at (o, +-width/2) in the facing frame at mid-stance, with o
      // minimising the largest hip-to-ankle distance over the stance.
      auto toe_for = [&](double o) {
        const Vec3 ankle_flat = Vec3(c.x(), c.y(), g.ankle_height) + Rf * Vec3(o, side_sign(side) * G.width / 2, 0);
        Vec3 toe = ankle_flat + rot_z(st.yaw) * g.toe_offset;
        toe.z() = 0;
        return toe;
      };
      auto peak_extension = [&](double o) {
        const Vec3 toe = toe_for(o);
        double worst = 0;
        for (int i = 0; i <= 10; ++i) {
          const double t = st.t_on + (st.t_off - st.t_on) * i / 10.0;
          const Eigen::Vector2d ci = path.position(t);
          const Vec3 hip = Vec3(ci.x(), ci.y(), hip_z) + rot_z(facing(t)) * Vec3(0, g.hip_offset[side].y(), 0);
          worst = std::max(worst, (hip - ankle_from_toe(g, toe, st.yaw, stance_pitch(st, t))).norm());
        }
        return worst;
      };
      const double o = (type == GaitType::Side) ? 0.0 : golden_min(peak_extension, -0.45, 0.45);
      st.toe = toe_for(o);
      line.stances.push_back(st);
    }
    line.swings.assign(line.stances.size() - 1, G.swing);
    for (int fr = 0; fr < F; ++fr) {
      const double t = fr / p.fps;
      plan[fr].foot[side] = evaluate_foot(g, line, t, 0);
    }
  }

  // Pelvis, trunk, head and arm swing from the phase.
  const double mid_left = G.duty / 2;
  const double travel_sign = std::cos(G.facing_offset);  // +1 forward, -1 backward, 0 sideways
  for (int fr = 0; fr < F; ++fr) {
    FramePlan& P = plan[fr];
    const double t = fr / p.fps;
    const double phi = phi0 + f * t;
    const double psi = facing(t);
    const Eigen::Vector2d c = path.position(t);
    const double lat = std::cos(2 * kPi * (phi - mid_left));  // +1 at left mid-stance
    const double vert = std::cos(4 * kPi * (phi - mid_left));  // +1 at each mid-stance
    Vec3 pos(c.x(), c.y(), 0);
    pos += rot_z(psi) * Vec3(0, G.sway * lat, 0);
    pos.z() = G.height + (type == GaitType::Run ? -G.bob * vert : G.bob * vert);
    P.pelvis = pos;
    const double yaw_osc = -G.yaw_amp * travel_sign * std::cos(2 * kPi * phi);
    P.pelvis_yaw = psi + yaw_osc;
    P.pelvis_pitch = G.pelvis_pitch;
    P.pelvis_roll = G.roll_amp * lat;
    P.torso_yaw = -1.4 * yaw_osc;
    P.torso_pitch = G.torso_pitch;
    P.torso_roll = -0.8 * P.pelvis_roll;
    // Look into the turn: the heading 0.5 s ahead.
    P.gaze_yaw = path.heading(t + 0.5) + G.facing_offset;
    P.gaze_pitch = 0.12;
    P.body_origin = Vec3(c.x(), c.y(), 0);
    P.body_yaw = psi;
    for (int side = 0; side < 2; ++side) {
      const double a = -side_sign(side) * G.arm_amp * travel_sign * std::cos(2 * kPi * phi);
      P.arm_swing[side] = a + (type == GaitType::Run ? 0.15 : 0.05);
      P.elbow_flex[side] = G.elbow + (type == GaitType::Run ? 0.25 * a : 0.3 * std::max(a, 0.0));
      P.arm_abduction[side] = G.abduction;
    }
  }
}

// --- standing ---------------------------------------------------------------------------------

void plan_standing(const HumanGeometry& g, const SynthParams& p, Rng& rng, std::vector<FramePlan>& plan) {
  const int F = static_cast<int>(plan.size());
  const double T = (F - 1) / p.fps;
  const double psi = p.heading;
  const double width = 0.2 + 0.08 * rng.uniform_double();
  const double toe_out = 0.06 + 0.1 * rng.uniform_double();
  // A punch stance is staggered: the lead foot (opposite the punching side) forward.
  const double stagger = p.kind == SynthKind::Punch ? 0.12 + 0.06 * rng.uniform_double() : 0.0;
  const int lead = p.side < 0 ? 0 : 1;
  for (int side = 0; side < 2; ++side) {
    FootTimeline line;
    Stance st;
    st.t_on = -1;
    st.t_off = T + 1;
    st.yaw = psi + side_sign(side) * toe_out;
    const double fwd = (side == lead ? 0.5 : -0.5) * stagger;
    Vec3 toe = Vec3(0, 0, g.ankle_height) + rot_z(psi) * Vec3(fwd, side_sign(side) * width / 2, 0) + rot_z(st.yaw) * g.toe_offset;
    toe.z() = 0;
    st.toe = toe;
    st.keys = {{st.t_on, 0.0, PitchShape::MinJerk}, {st.t_off, 0.0, PitchShape::Hold}};
    line.stances.push_back(st);
    for (int fr = 0; fr < F; ++fr) plan[fr].foot[side] = evaluate_foot(g, line, fr / p.fps, 0);
  }
  const double sway_amp = 0.008 + 0.015 * rng.uniform_double(), sway_hz = 0.15 + 0.15 * rng.uniform_double();
  const double sway_phase = 2 * kPi * rng.uniform_double(), breath_phase = 2 * kPi * rng.uniform_double();
  const double yaw_amp = 0.03 * rng.uniform_double();
  const double height = g.stand_height - 0.01 - 0.01 * rng.uniform_double();
  for (int fr = 0; fr < F; ++fr) {
    FramePlan& P = plan[fr];
    const double t = fr / p.fps;
    const double sway = std::sin(2 * kPi * sway_hz * t + sway_phase);
    P.pelvis = rot_z(psi) * Vec3(-0.01, sway_amp * sway, 0);
    P.pelvis.z() = height + 0.003 * std::sin(2 * kPi * 0.25 * t + breath_phase);
    P.pelvis_yaw = psi + yaw_amp * std::sin(2 * kPi * 0.5 * sway_hz * t + breath_phase);
    P.pelvis_pitch = 0.02;
    P.pelvis_roll = -0.02 * sway;
    P.torso_yaw = -0.5 * (P.pelvis_yaw - psi);
    P.torso_pitch = 0.0;
    P.torso_roll = 0.015 * sway;
    P.gaze_yaw = psi;
    P.gaze_pitch = 0.08;
    P.body_origin = Vec3::Zero();
    P.body_yaw = psi;
    for (int side = 0; side < 2; ++side) {
      P.arm_swing[side] = 0.05;
      P.elbow_flex[side] = 0.2;
      P.arm_abduction[side] = 0.12;
    }
  }
}

// --- jumps --------------------------------------------------------------------------------------

namespace {
// Quintic Hermite on [0, T]: position, velocity and acceleration given at both ends.
struct Quintic {
  double c[6] = {0, 0, 0, 0, 0, 0};
  double T = 1;
  Quintic() = default;
  Quintic(double p0, double v0, double a0, double p1, double v1, double a1, double duration) : T(duration) {
    const double t = T, t2 = t * t, t3 = t2 * t, t4 = t3 * t, t5 = t4 * t;
    c[0] = p0, c[1] = v0, c[2] = 0.5 * a0;
    // Solve for c3, c4, c5 from the end conditions.
    const double d0 = p1 - (c[0] + c[1] * t + c[2] * t2);
    const double d1 = v1 - (c[1] + 2 * c[2] * t);
    const double d2 = a1 - 2 * c[2];
    c[3] = (20 * d0 - 8 * d1 * t + d2 * t2) / (2 * t3);
    c[4] = (-30 * d0 + 14 * d1 * t - 2 * d2 * t2) / (2 * t4);
    c[5] = (12 * d0 - 6 * d1 * t + d2 * t2) / (2 * t5);
  }
  double operator()(double t) const {
    t = std::clamp(t, 0.0, T);
    return c[0] + t * (c[1] + t * (c[2] + t * (c[3] + t * (c[4] + t * c[5]))));
  }
};

// A piecewise function of time: segments [t_k, t_{k+1}) each evaluated from its own start.
struct Piecewise {
  std::vector<double> start;
  std::vector<Quintic> seg;
  void add(double t0, const Quintic& q) { start.push_back(t0), seg.push_back(q); }
  double operator()(double t) const {
    size_t k = 0;
    while (k + 1 < start.size() && t >= start[k + 1]) ++k;
    return seg[k](t - start[k]);
  }
};
Quintic hold(double value, double duration) { return Quintic(value, 0, 0, value, 0, 0, duration); }
}  // namespace

void plan_jumps(const HumanGeometry& g, const SynthParams& p, Rng& rng, std::vector<FramePlan>& plan) {
  // Standing first, for the idle parts (pelvis sway, arms, gaze).
  plan_standing(g, p, rng, plan);
  const int F = static_cast<int>(plan.size());
  const double T = (F - 1) / p.fps;
  const double psi = p.heading;
  const Mat3 R = rot_z(psi);
  const double h = p.jump_height, D = p.jump_distance;
  const double v_to = std::sqrt(2 * kGravity * h), T_f = 2 * v_to / kGravity;
  const double width = 0.22;
  const double lift_pitch = -0.7, land_pitch = -0.35;
  const double z_stand = g.stand_height - 0.015;

  // Take-off pelvis height: legs at 96% of their length over feet on their toes.
  const double x_to = 0.1 * std::min(1.0, D / 0.6);    // pelvis ahead of the take-off ankles (flat)
  const double x_land = -0.08 * std::min(1.0, D / 0.6);  // pelvis behind the landing ankles
  const Vec3 toe_local = g.toe_offset;  // toe relative to the flat ankle (foot yaw ~ psi)
  const Vec3 ankle_up = ankle_from_toe(g, toe_local, 0, lift_pitch);  // relative to the flat ankle
  const double dx = x_to - ankle_up.x(), dy = g.hip_offset[0].y() - width / 2;
  const double L = 0.96 * g.leg_length();
  const double z_to = ankle_up.z() + g.ankle_height * 0 + std::sqrt(std::max(0.0, L * L - dx * dx - dy * dy)) -
                      g.hip_offset[0].z();
  const double v_x = (D + x_land - x_to) / T_f;

  // Jump timings; as many as fit.
  struct Jump {
    double t_cm, t_prop, t_to, t_land, t_abs, t_rec, x0, depth_cm, depth_land;
  };
  std::vector<Jump> jumps;
  double t = 0.4 + 0.4 * rng.uniform_double();
  double x0 = 0;
  for (int j = 0; j < p.jumps; ++j) {
    Jump J;
    J.depth_cm = 0.16 + 0.12 * rng.uniform_double();
    J.depth_land = 0.1 + 0.12 * rng.uniform_double();
    const double T_cm = 0.45 + 0.15 * rng.uniform_double(), T_p = 0.26 + 0.06 * rng.uniform_double();
    const double T_a = 0.28 + 0.08 * rng.uniform_double(), T_r = 0.5 + 0.2 * rng.uniform_double();
    J.t_cm = t;
    J.t_prop = t + T_cm;
    J.t_to = J.t_prop + T_p;
    J.t_land = J.t_to + T_f;
    J.t_abs = J.t_land + T_a;
    J.t_rec = J.t_abs + T_r;
    J.x0 = x0;
    if (J.t_rec > T - 0.2) break;
    jumps.push_back(J);
    x0 += D;
    t = J.t_rec + 0.2 + 0.6 * rng.uniform_double();
  }

  // Pelvis height and forward position (relative to psi) as piecewise quintics.
  Piecewise z, x;
  double tc = 0;
  for (const Jump& J : jumps) {
    z.add(tc, hold(z_stand, J.t_cm - tc));
    x.add(tc, hold(J.x0, J.t_cm - tc));
    const double z_low = z_stand - J.depth_cm;
    z.add(J.t_cm, Quintic(z_stand, 0, 0, z_low, 0, 0, J.t_prop - J.t_cm));
    x.add(J.t_cm, Quintic(J.x0, 0, 0, J.x0 - 0.12, 0, 0, J.t_prop - J.t_cm));
    z.add(J.t_prop, Quintic(z_low, 0, 0, z_to, v_to, -kGravity, J.t_to - J.t_prop));
    x.add(J.t_prop, Quintic(J.x0 - 0.12, 0, 0, J.x0 + x_to, v_x, 0, J.t_to - J.t_prop));
    z.add(J.t_to, Quintic(z_to, v_to, -kGravity, z_to, -v_to, -kGravity, T_f));  // exact parabola
    x.add(J.t_to, Quintic(J.x0 + x_to, v_x, 0, J.x0 + x_to + v_x * T_f, v_x, 0, T_f));
    const double z_abs = z_stand - J.depth_land;
    z.add(J.t_land, Quintic(z_to, -v_to, -kGravity, z_abs, 0, 0, J.t_abs - J.t_land));
    const double x_l = J.x0 + D;
    x.add(J.t_land, Quintic(x_l + x_land, v_x, 0, x_l - 0.06, 0, 0, J.t_abs - J.t_land));
    z.add(J.t_abs, Quintic(z_abs, 0, 0, z_stand, 0, 0, J.t_rec - J.t_abs));
    x.add(J.t_abs, Quintic(x_l - 0.06, 0, 0, x_l, 0, 0, J.t_rec - J.t_abs));
    tc = J.t_rec;
  }
  z.add(tc, hold(z_stand, T + 1 - tc));
  x.add(tc, hold(jumps.empty() ? 0.0 : jumps.back().x0 + D, T + 1 - tc));

  // Feet: a stance per landing spot, flight swings between.
  for (int side = 0; side < 2; ++side) {
    FootTimeline line;
    const double yaw = psi + side_sign(side) * 0.08;
    auto toe_at = [&](double xa) {
      Vec3 toe = Vec3(0, 0, g.ankle_height) + R * Vec3(xa, side_sign(side) * width / 2, 0) + rot_z(yaw) * g.toe_offset;
      toe.z() = 0;
      return toe;
    };
    double t_on = -1;
    for (size_t j = 0; j <= jumps.size(); ++j) {
      Stance st;
      st.t_on = t_on;
      st.t_off = j < jumps.size() ? jumps[j].t_to : T + 1;
      st.yaw = yaw;
      st.toe = toe_at(j == 0 ? 0.0 : jumps[j - 1].x0 + D);
      if (j == 0) {
        st.keys.push_back({st.t_on, 0.0, PitchShape::MinJerk});
      } else {
        st.keys.push_back({st.t_on, land_pitch, PitchShape::MinJerk});
        st.keys.push_back({jumps[j - 1].t_abs - 0.05, 0.0, PitchShape::EaseOut});
      }
      if (j < jumps.size()) {
        const Jump& J = jumps[j];
        st.keys.push_back({J.t_prop + 0.3 * (J.t_to - J.t_prop), 0.0, PitchShape::Hold});
        st.keys.push_back({J.t_to, lift_pitch, PitchShape::MinJerk});
        SwingStyle sw;
        sw.flight = true;
        sw.flight_base = z_to;
        sw.clearance = 0.12 + 0.3 * h;
        sw.lift_time = 0.03;
        sw.set_time = 0.03;
        line.swings.push_back(sw);
        t_on = J.t_land;
      } else {
        st.keys.push_back({st.t_off, 0.0, PitchShape::Hold});
      }
      line.stances.push_back(st);
    }
    for (int fr = 0; fr < F; ++fr) {
      const double tf = fr / p.fps;
      plan[fr].foot[side] = evaluate_foot(g, line, tf, z(tf));
    }
  }

  // Pelvis, trunk and arms through each jump.
  for (int fr = 0; fr < F; ++fr) {
    FramePlan& P = plan[fr];
    const double tf = fr / p.fps;
    const double lateral = (rot_z(-psi) * P.pelvis).y();  // keep the standing sway
    P.pelvis = R * Vec3(x(tf) - 0.01, lateral, 0);
    P.pelvis.z() = z(tf);
    P.body_origin = R * Vec3(x(tf), 0, 0);
    double trunk = 0.0, arm = 0.05, elbow = 0.2;
    for (const Jump& J : jumps) {
      if (tf < J.t_cm - 0.2 || tf > J.t_rec + 0.3) continue;
      // Trunk flexion and arm swing keyed through the jump (min-jerk between keys).
      const double kt[] = {J.t_cm, J.t_prop, J.t_to, 0.5 * (J.t_to + J.t_land), J.t_land, J.t_abs, J.t_rec};
      const double trunk_k[] = {0.0, 0.5, 0.05, 0.1, 0.25, 0.4, 0.0};
      const double arm_k[] = {0.05, -0.7, 1.7, 1.2, 0.6, 0.4, 0.05};
      const double elbow_k[] = {0.2, 0.3, 0.25, 0.4, 0.5, 0.5, 0.2};
      for (int k = 0; k + 1 < 7; ++k) {
        if (tf >= kt[k] && tf <= kt[k + 1]) {
          const double s = min_jerk((tf - kt[k]) / (kt[k + 1] - kt[k]));
          trunk = lerp(trunk_k[k], trunk_k[k + 1], s);
          arm = lerp(arm_k[k], arm_k[k + 1], s);
          elbow = lerp(elbow_k[k], elbow_k[k + 1], s);
        }
      }
    }
    P.torso_pitch = 0.6 * trunk;
    P.pelvis_pitch = 0.02 + 0.5 * trunk;
    P.gaze_pitch = 0.08 - 0.3 * trunk;
    for (int side = 0; side < 2; ++side) {
      P.arm_swing[side] = arm;
      P.elbow_flex[side] = elbow;
      P.arm_abduction[side] = 0.15;
    }
  }
}

// --- reach ----------------------------------------------------------------------------------

void lower_pelvis_to_reach(const HumanGeometry& g, std::vector<FramePlan>& plan, double fps) {
  const int F = static_cast<int>(plan.size());
  const double L = 0.996 * g.leg_length();
  std::vector<double> need(F, 0.0);
  for (int f = 0; f < F; ++f) {
    for (int side = 0; side < 2; ++side) {
      const Vec3 hip = hip_position(g, plan[f], side);
      const Vec3 d = hip - plan[f].foot[side].ankle;
      const double r2 = d.x() * d.x() + d.y() * d.y();
      const double reach_z = r2 < L * L ? std::sqrt(L * L - r2) : 0.0;
      need[f] = std::max(need[f], std::min(0.45, d.z() - reach_z));
    }
  }
  // Dilate by the blur radius, then blur: the result is never below the need.
  const int radius = std::max(1, static_cast<int>(std::lround(0.15 * fps)));
  const double sigma = radius / 2.5;
  std::vector<double> dil(F, 0.0), out(F, 0.0);
  for (int f = 0; f < F; ++f)
    for (int k = -radius; k <= radius; ++k) dil[f] = std::max(dil[f], need[std::clamp(f + k, 0, F - 1)]);
  for (int f = 0; f < F; ++f) {
    double sw = 0, s = 0;
    for (int k = -radius; k <= radius; ++k) {
      const double w = std::exp(-0.5 * k * k / (sigma * sigma));
      s += w * dil[std::clamp(f + k, 0, F - 1)];
      sw += w;
    }
    out[f] = s / sw;
  }
  for (int f = 0; f < F; ++f) plan[f].pelvis.z() -= out[f];
}

}  // namespace mf::kin::synth_detail
