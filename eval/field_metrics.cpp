// The field metrics (see field_metrics.h).
#include "eval/field_metrics.h"

#include <algorithm>
#include <cmath>
#include <limits>
#include <stdexcept>
#include <string>

#include "kinematics/character/mjcf_character.h"
#include "kinematics/character/motion_jerk.h"
#include "kinematics/character/spec.h"
#include "kinematics/ik/ik.h"

namespace mf::eval {

namespace {

constexpr double kFieldNaN = std::numeric_limits<double>::quiet_NaN();

double field_percent(int64_t part, int64_t whole) { return whole > 0 ? 100.0 * double(part) / double(whole) : kFieldNaN; }

void check_bodies(const kin::Character& ch, const std::vector<int>& bodies, const char* who) {
  for (int b : bodies)
    if (b < 0 || b >= ch.num_bodies())
      throw std::invalid_argument(std::string(who) + ": body " + std::to_string(b) + " out of range [0, " +
                                  std::to_string(ch.num_bodies()) + ") of " + ch.name());
}

// The MuJoCo frames of each frame of `motion`, handed to `visit(t, data)` (one MjcfData for the clip).
template <class Visit>
void for_each_mjcf_frame(const kin::MjcfCharacter& mc, const kin::Motion& motion, Visit&& visit) {
  kin::MjcfData data(mc.model());
  for (size_t t = 0; t < motion.frames.size(); ++t) {
    mc.pose_to_qpos(motion.frames[t], data.qpos());
    kin::mjcf_frames(mc.model(), data);
    visit(t, data);
  }
}

// angle of the rotation from unit-normalised quaternion a to b (w, x, y, z at a[0..3], b[0..3]), rad
double rotation_angle(const double* a, const double* b) {
  const Eigen::Quaterniond qa(a[0], a[1], a[2], a[3]), qb(b[0], b[1], b[2], b[3]);
  const double na = qa.norm(), nb = qb.norm();
  if (!(na > 0) || !(nb > 0)) return kFieldNaN;
  const double c = std::min(1.0, std::fabs(qa.dot(qb)) / (na * nb));
  return 2.0 * std::acos(c);
}

}  // namespace

void FieldReport::add(const FieldReport& o) {
  frames += o.frames;
  penetration += o.penetration;
  penetration_max = std::max(penetration_max, o.penetration_max);
  slide += o.slide;
  slide_max = std::max(slide_max, o.slide_max);
  contact_frames += o.contact_frames;
  contact_kept += o.contact_kept;
  has_limits |= o.has_limits;
  joint_limit += o.joint_limit;
  has_joints |= o.has_joints;
  velocity_frames += o.velocity_frames;
  joint_velocity += o.joint_velocity;
  joint_speed_max = std::max(joint_speed_max, o.joint_speed_max);
  has_collision |= o.has_collision;
  self_collision += o.self_collision;
}

double FieldReport::penetration_percent() const { return field_percent(penetration, frames); }
double FieldReport::slide_percent() const { return field_percent(slide, frames); }
double FieldReport::contact_kept_percent() const { return field_percent(contact_kept, contact_frames); }
double FieldReport::joint_limit_percent() const { return has_limits ? field_percent(joint_limit, frames) : kFieldNaN; }
double FieldReport::joint_velocity_percent() const { return has_joints ? field_percent(joint_velocity, velocity_frames) : kFieldNaN; }
double FieldReport::self_collision_percent() const { return has_collision ? field_percent(self_collision, frames) : kFieldNaN; }

std::vector<double> ground_heights(const kin::Character& ch, const kin::Motion& motion, const std::vector<int>& bodies,
                                   const std::vector<double>& clearances) {
  check_bodies(ch, bodies, "ground_heights");
  if (int(clearances.size()) != ch.num_bodies())
    throw std::invalid_argument("ground_heights: " + std::to_string(clearances.size()) + " clearances for " +
                                std::to_string(ch.num_bodies()) + " bodies of " + ch.name());
  const size_t T = motion.frames.size(), F = bodies.size();
  std::vector<double> h(T * F);
  if (F == 0 || T == 0) return h;
  if (const auto* mc = dynamic_cast<const kin::MjcfCharacter*>(&ch)) {
    for_each_mjcf_frame(*mc, motion, [&](size_t t, const kin::MjcfData& d) {
      for (size_t i = 0; i < F; ++i) {
        const int b = bodies[i];
        const double z = kin::mjcf_lowest_z(mc->model(), d, mc->mujoco_body(b));
        // a foot without any geom: its origin, as a skeleton's joint
        h[t * F + i] = std::isfinite(z) ? z : mc->position(d, b).z() - clearances[b];
      }
    });
    return h;
  }
  const std::vector<Eigen::Vector3d> x = kin::body_positions(ch, motion);
  const size_t B = static_cast<size_t>(ch.num_bodies());
  for (size_t t = 0; t < T; ++t)
    for (size_t i = 0; i < F; ++i) h[t * F + i] = x[t * B + bodies[i]].z() - clearances[bodies[i]];
  return h;
}

std::vector<uint8_t> foot_contacts(const kin::Character& ch, const kin::Motion& motion, const std::vector<int>& bodies,
                                   double contact_height) {
  check_bodies(ch, bodies, "foot_contacts");
  const int T = static_cast<int>(motion.frames.size()), F = static_cast<int>(bodies.size());
  std::vector<uint8_t> c(size_t(T) * F, 0);
  if (T == 0 || F == 0) return c;
  const std::vector<Eigen::Vector3d> x = kin::body_positions(ch, motion);
  const int B = ch.num_bodies();
  auto z = [&](int t, int b) { return x[size_t(t) * B + b].z(); };
  for (int i = 0; i < F; ++i) {
    const int f = bodies[i];
    double planted = z(0, f);
    for (int t = 1; t < T; ++t) planted = std::min(planted, z(t, f));
    const double top = planted + contact_height;
    for (int t = 1; t + 1 < T; ++t)
      c[size_t(t) * F + i] = z(t - 1, f) <= top && z(t, f) <= top && z(t + 1, f) <= top;
  }
  return c;
}

std::vector<uint8_t> self_collision_flags(const kin::Character& ch, const kin::Motion& motion, double depth) {
  const auto* mc = dynamic_cast<const kin::MjcfCharacter*>(&ch);
  if (!mc) return {};
  const kin::MjcfModel& model = mc->model();
  std::vector<uint8_t> flags(motion.frames.size(), 0);
  std::vector<kin::MjcfContact> contacts;
  contacts.reserve(64);
  // the character's own MuJoCo bodies (a character rooted below another body ignores the rest)
  std::vector<uint8_t> own(static_cast<size_t>(model.nbody()), 0);
  for (int b = 0; b < ch.num_bodies(); ++b) own[mc->mujoco_body(b)] = 1;
  for_each_mjcf_frame(*mc, motion, [&](size_t t, kin::MjcfData& d) {
    const int n = kin::mjcf_self_contacts(model, d, contacts);
    for (int k = 0; k < n && !flags[t]; ++k) {
      const kin::MjcfContact& c = contacts[k];
      if (!own[c.body1] || !own[c.body2] || c.body1 == c.body2) continue;
      if (model.body_parent(c.body1) == c.body2 || model.body_parent(c.body2) == c.body1) continue;  // adjacent
      if (c.distance < -depth) flags[t] = 1;
    }
  });
  return flags;
}

bool heights_from_geometry(const kin::Character& ch) { return dynamic_cast<const kin::MjcfCharacter*>(&ch) != nullptr; }

std::vector<double> sole_clearances(const kin::Character& ch, const std::vector<double>& clearances,
                                    const std::vector<kin::Motion>& reference) {
  if (dynamic_cast<const kin::MjcfCharacter*>(&ch) || ch.foot_bodies().empty()) return clearances;
  std::vector<double> lowest;  // per reference clip: its lowest foot joint height above its clearance
  for (const kin::Motion& m : reference) {
    const std::vector<double> h = ground_heights(ch, m, ch.foot_bodies(), clearances);
    if (!h.empty()) lowest.push_back(*std::min_element(h.begin(), h.end()));
  }
  const double sole = lowest.empty() ? 0.0 : kin::percentile(lowest, 50);
  std::vector<double> c = clearances;
  for (double& v : c) v += sole;
  return c;
}

std::vector<FootPair> identity_foot_pairs(const kin::Character& ch) {
  std::vector<FootPair> pairs;
  for (int f : ch.foot_bodies()) pairs.push_back({f, {f}});
  return pairs;
}

std::vector<FootPair> ik_foot_pairs(const kin::LoadedCharacter& source, const kin::LoadedCharacter& target) {
  const kin::IkConfig cfg = kin::make_ik_config(source, target);
  std::vector<FootPair> pairs;
  for (const kin::IkPointTask& p : cfg.points)
    if (p.frame == kin::IkPointFrame::Ground && !p.source_feet.empty()) pairs.push_back({p.target_body, p.source_feet});
  return pairs;
}

std::vector<uint8_t> pair_source_contacts(const kin::Character& source, const kin::Motion& source_motion,
                                          const std::vector<FootPair>& pairs, double contact_height) {
  std::vector<int> feet;  // the distinct source feet, and each pair's indices into them
  for (const FootPair& p : pairs)
    for (int f : p.source_feet)
      if (std::find(feet.begin(), feet.end(), f) == feet.end()) feet.push_back(f);
  const std::vector<uint8_t> c = foot_contacts(source, source_motion, feet, contact_height);
  const size_t T = source_motion.frames.size(), F = feet.size(), P = pairs.size();
  std::vector<uint8_t> out(T * P, 0);
  for (size_t p = 0; p < P; ++p)
    for (int f : pairs[p].source_feet) {
      const size_t i = static_cast<size_t>(std::find(feet.begin(), feet.end(), f) - feet.begin());
      for (size_t t = 0; t < T; ++t) out[t * P + p] |= c[t * F + i];
    }
  return out;
}

FieldReport field_metrics(const kin::Character& ch, const kin::Motion& motion, const std::vector<double>& clearances,
                          const std::vector<FootPair>& pairs, const std::vector<uint8_t>& source_contact,
                          const FieldThresholds& th) {
  const int T = static_cast<int>(motion.frames.size());
  if (!(motion.fps > 0)) throw std::invalid_argument("field_metrics: fps must be > 0");
  if (source_contact.size() != size_t(T) * pairs.size())
    throw std::invalid_argument("field_metrics: " + std::to_string(source_contact.size()) + " source contact flags for " +
                                std::to_string(T) + " frames x " + std::to_string(pairs.size()) + " foot pairs");
  FieldReport r;
  r.frames = T;
  if (T == 0) return r;
  const std::vector<int>& feet = ch.foot_bodies();
  const int F = static_cast<int>(feet.size()), P = static_cast<int>(pairs.size());

  // penetration: the lowest foot's depth below the ground
  const std::vector<double> h = ground_heights(ch, motion, feet, clearances);
  for (int t = 0; t < T && F > 0; ++t) {
    double lowest = h[size_t(t) * F];
    for (int i = 1; i < F; ++i) lowest = std::min(lowest, h[size_t(t) * F + i]);
    r.penetration += lowest < -th.penetration;
    r.penetration_max = std::max(r.penetration_max, -lowest);
  }

  // foot sliding: horizontal moves of contact feet
  const std::vector<uint8_t> contact = foot_contacts(ch, motion, feet, th.contact_height);
  if (F > 0) {
    const std::vector<Eigen::Vector3d> x = kin::body_positions(ch, motion);
    const int B = ch.num_bodies();
    for (int t = 1; t < T; ++t) {
      bool slid = false;
      for (int i = 0; i < F; ++i) {
        if (!contact[size_t(t) * F + i]) continue;
        const double d = (x[size_t(t) * B + feet[i]] - x[size_t(t - 1) * B + feet[i]]).head<2>().norm();
        r.slide_max = std::max(r.slide_max, d);
        slid |= d > th.slide;
      }
      r.slide += slid;
    }
  }

  // contact kept: the target foot near the ground where its source feet are in contact. A
  // skeleton's foot is the lowest of the foot joints at or below the pair's body (ankle and toes:
  // the ankle is above the floor when the toes are planted); an MJCF body's height is already its
  // subtree's lowest geom.
  if (P > 0) {
    const bool mjcf = dynamic_cast<const kin::MjcfCharacter*>(&ch) != nullptr;
    std::vector<std::vector<int>> foot_of(P);  // [P] indices into `feet` (empty: the body itself)
    for (int p = 0; p < P && !mjcf; ++p)
      for (int i = 0; i < F; ++i)
        for (int x = feet[i]; x >= 0; x = ch.body_parent()[x])
          if (x == pairs[p].target_body) {
            foot_of[p].push_back(i);
            break;
          }
    for (int p = 0; p < P && mjcf; ++p)  // a foot body's height is already in h
      for (int i = 0; i < F; ++i)
        if (feet[i] == pairs[p].target_body) foot_of[p] = {i};
    std::vector<int> targets;  // the other pair bodies, measured here
    for (int p = 0; p < P; ++p)
      if (foot_of[p].empty()) targets.push_back(pairs[p].target_body);
    const std::vector<double> ht = ground_heights(ch, motion, targets, clearances);
    const size_t K = targets.size();
    for (int t = 0; t < T; ++t)
      for (int p = 0, k = 0; p < P; ++p) {
        const bool own = foot_of[p].empty();  // measured in ht (column k)
        const double measured = own ? ht[size_t(t) * K + k++] : 0.0;
        if (!source_contact[size_t(t) * P + p]) continue;
        double hp = measured;
        if (!own) {
          hp = h[size_t(t) * F + foot_of[p][0]];
          for (int i : foot_of[p]) hp = std::min(hp, h[size_t(t) * F + i]);
        }
        ++r.contact_frames;
        r.contact_kept += hp <= th.contact_kept;
      }
  }

  // joint limits and velocities (the free root is not a joint)
  const std::vector<kin::JointInfo>& joints = ch.joints();
  r.has_joints = !joints.empty();
  for (const kin::JointInfo& j : joints) r.has_limits |= j.limited && j.kind != kin::JointKind::Ball;
  size_t needed = 0;  // joint values a frame must hold
  for (const kin::JointInfo& j : joints)
    needed = std::max(needed, size_t(j.value_offset) + (j.kind == kin::JointKind::Ball ? 4 : 1));
  for (int t = 0; t < T; ++t) {
    const std::vector<double>& q = motion.frames[t].joint_values;
    if (q.size() < needed)
      throw std::invalid_argument("field_metrics: frame " + std::to_string(t) + " has " + std::to_string(q.size()) +
                                  " joint values, the joints of " + ch.name() + " need " + std::to_string(needed));
    bool over_limit = false, too_fast = false;
    for (const kin::JointInfo& j : joints) {
      const double v = q[j.value_offset];
      if (j.kind != kin::JointKind::Ball && j.limited &&
          (v < j.lower - th.joint_limit_tolerance || v > j.upper + th.joint_limit_tolerance))
        over_limit = true;
      if (t == 0) continue;
      const std::vector<double>& p = motion.frames[t - 1].joint_values;
      const double step = j.kind == kin::JointKind::Ball ? rotation_angle(&p[j.value_offset], &q[j.value_offset])
                                                         : std::fabs(v - p[j.value_offset]);
      if (step * motion.fps > th.joint_velocity_limit) too_fast = true;
      if (step * motion.fps > r.joint_speed_max) r.joint_speed_max = step * motion.fps;
    }
    r.joint_limit += over_limit;
    if (t > 0) {
      ++r.velocity_frames;
      r.joint_velocity += too_fast;
    }
  }

  // self-collision (MJCF only)
  const std::vector<uint8_t> sc = self_collision_flags(ch, motion, th.self_collision_depth);
  r.has_collision = dynamic_cast<const kin::MjcfCharacter*>(&ch) != nullptr;
  for (uint8_t f : sc) r.self_collision += f;
  return r;
}

}  // namespace mf::eval
