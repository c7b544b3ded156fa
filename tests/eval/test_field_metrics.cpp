// The field metrics (eval/field_metrics.h) on hand-built motions of the built-in small humanoid
// (assets/models/small_humanoid.xml: box feet, capsule limbs) and the built-in human skeleton,
// each with one defect of known size injected into a clean standing motion: a foot pitched
// toe-down into the ground (its depth from the box's corner, analytically), a standing robot
// pushed along at known speeds, a lifted robot against known source contacts, a joint past its
// range, a joint over the velocity limit, crossed legs (a self-collision), and the skeleton's
// n/a columns.
#include <doctest/doctest.h>

#include <cmath>
#include <set>

#include "eval/field_metrics.h"
#include "eval/naturalness.h"
#include "eval/table.h"
#include "kinematics/character/mjcf_character.h"
#include "kinematics/character/spec.h"
#include "kinematics/ik/ik.h"

using namespace mf;
using namespace mf::eval;

namespace {

constexpr int kFieldFrames = 60;

struct Standing {
  kin::LoadedCharacter lc;
  std::vector<double> clearance;
  kin::Motion motion;
};

// The small humanoid's rest pose (every joint 0, soles on z = 0: mjcf_character.h) for 60 frames.
Standing standing_robot() {
  Standing s;
  s.lc = kin::load_character_by_name("small-humanoid");
  const kin::Pose rest = s.lc.character->rest_pose();
  s.clearance = ground_clearances(*s.lc.character, rest);
  s.motion.fps = 30;
  s.motion.frames.assign(kFieldFrames, rest);
  return s;
}

// The built-in human's reference pose, its lowest foot joint on z = 0, for 60 frames.
Standing standing_human() {
  Standing s;
  s.lc = kin::load_character_by_name("human");
  const kin::Character& ch = *s.lc.character;
  kin::Pose p = kin::ik_reference_pose(s.lc);
  kin::BodyFrames f;
  ch.forward_kinematics(p, f);
  double lowest = 1e9;
  for (int b : ch.foot_bodies()) lowest = std::min(lowest, f.position[b].z());
  p.root_position.z() -= lowest;
  s.clearance = ground_clearances(ch, p);
  s.motion.fps = 30;
  s.motion.frames.assign(kFieldFrames, p);
  return s;
}

const kin::JointInfo& joint_named(const kin::Character& ch, const std::string& name) {
  for (const kin::JointInfo& j : ch.joints())
    if (j.name == name) return j;
  FAIL("no joint " << name);
  return ch.joints().front();
}

FieldReport measure(const Standing& s, const FieldThresholds& th = {}) {
  const std::vector<FootPair> pairs = identity_foot_pairs(*s.lc.character);
  const std::vector<uint8_t> contact = pair_source_contacts(*s.lc.character, s.motion, pairs, th.contact_height);
  return field_metrics(*s.lc.character, s.motion, s.clearance, pairs, contact, th);
}

}  // namespace

TEST_CASE("field: the standing robot breaks no rule and keeps every contact") {
  const Standing s = standing_robot();
  const FieldReport r = measure(s);
  CHECK(r.frames == kFieldFrames);
  CHECK(r.penetration == 0);
  CHECK(r.penetration_max < 1e-9);  // the soles touch z = 0
  CHECK(r.slide == 0);
  CHECK(r.slide_max == 0);
  // NAT's contact rule needs t-1 and t+1: 2 feet x 58 inner frames
  CHECK(r.contact_frames == 2 * (kFieldFrames - 2));
  CHECK(r.contact_kept_percent() == 100.0);
  CHECK(r.joint_limit_percent() == 0.0);  // every joint at 0: inside (the elbows' upper limit exactly)
  CHECK(r.velocity_frames == kFieldFrames - 1);
  CHECK(r.joint_velocity_percent() == 0.0);
  CHECK(r.self_collision_percent() == 0.0);
}

TEST_CASE("field: a toe pitched into the ground penetrates by the box corner's depth") {
  Standing s = standing_robot();
  const kin::Character& ch = *s.lc.character;
  const kin::JointInfo& pitch = joint_named(ch, "left_ankle_pitch");
  // the left foot box (half sizes 0.09 x 0.015 in x, z; centre 0.02, -0.035 below the ankle,
  // which is 0.05 above the sole): pitched by a > 0 about +y, its toe corner (0.11, -0.05) sinks to
  // depth = 0.11 sin a + 0.05 cos a - 0.05
  const double angle[] = {0.05, 0.1, 0.2, 0.3, 0.4, 0.4, 0.3, 0.2, 0.1, 0.05};  // frames 20..29
  std::set<int> deep;
  double deepest = 0;
  for (int i = 0; i < 10; ++i) {
    s.motion.frames[20 + i].joint_values[pitch.value_offset] = angle[i];
    const double depth = 0.11 * std::sin(angle[i]) + 0.05 * std::cos(angle[i]) - 0.05;
    if (depth > 0.01) deep.insert(20 + i);
    deepest = std::max(deepest, depth);
  }
  REQUIRE(deep.size() == 8);  // 0.1 rad: 1.07 cm (counted); 0.05 rad: 0.54 cm (not)
  const FieldReport r = measure(s);
  CHECK(r.penetration == int64_t(deep.size()));
  CHECK(r.penetration_max == doctest::Approx(deepest).epsilon(1e-9));  // 0.4 rad: 4.0 cm
  // the per-frame heights: the left foot's is minus the depth, the right's stays 0
  const std::vector<int> feet = ch.foot_bodies();
  const std::vector<double> h = ground_heights(ch, s.motion, feet, s.clearance);
  CHECK(h[23 * 2 + 0] == doctest::Approx(-(0.11 * std::sin(0.3) + 0.05 * std::cos(0.3) - 0.05)).epsilon(1e-9));
  CHECK(std::fabs(h[23 * 2 + 1]) < 1e-9);
  // NAT, on body origins, does not see it: the ankle stays where it was
  CHECK(naturalness(ch, s.motion, s.clearance).penetration == 0);
}

TEST_CASE("field: a contact foot moving more than 1 cm per frame slides and a lifted foot does not") {
  Standing s = standing_robot();
  double x = 0;
  for (int t = 0; t < kFieldFrames; ++t) {
    if (t >= 10 && t < 15) x += 0.02;  // frames 10..14: 2 cm per frame (0.6 m/s, under NAT's 0.75)
    if (t >= 30 && t < 35) x += 0.005;  // 0.5 cm per frame: no slide
    if (t >= 43 && t < 48) x += 0.03;  // 3 cm per frame, but lifted 5 cm at 40..50: no contact
    s.motion.frames[t].root_position.x() += x;
    if (t >= 40 && t <= 50) s.motion.frames[t].root_position.z() += 0.05;
  }
  const FieldReport r = measure(s);
  CHECK(r.slide == 5);
  CHECK(r.slide_percent() == doctest::Approx(100.0 * 5 / kFieldFrames));
  CHECK(r.slide_max == doctest::Approx(0.02).epsilon(1e-9));
  CHECK(naturalness(*s.lc.character, s.motion, s.clearance).slide == 0);  // NAT's speed rule does not flag 0.6 m/s
  // a 2.5 cm threshold flags none of the 2 cm frames
  FieldThresholds th;
  th.slide = 0.025;
  CHECK(measure(s, th).slide == 0);
}

TEST_CASE("field: contact kept counts the source contact frames whose target foot is within 2 cm") {
  Standing s = standing_robot();
  const kin::Character& ch = *s.lc.character;
  for (int t = 10; t < 20; ++t) s.motion.frames[t].root_position.z() += 0.015;  // 1.5 cm: kept
  for (int t = 20; t < 40; ++t) s.motion.frames[t].root_position.z() += 0.03;   // 3 cm: lost
  // source contacts by hand: pair 0 (left foot) at frames 0..29, pair 1 (right foot) at 30..59
  const std::vector<FootPair> pairs = identity_foot_pairs(ch);
  REQUIRE(pairs.size() == 2);
  std::vector<uint8_t> contact(kFieldFrames * 2, 0);
  for (int t = 0; t < 30; ++t) contact[t * 2 + 0] = 1;
  for (int t = 30; t < kFieldFrames; ++t) contact[t * 2 + 1] = 1;
  const FieldReport r = field_metrics(ch, s.motion, s.clearance, pairs, contact);
  CHECK(r.contact_frames == 60);
  CHECK(r.contact_kept == 40);  // lost: pair 0 at 20..29, pair 1 at 30..39
  CHECK(r.contact_kept_percent() == doctest::Approx(100.0 * 40 / 60));
  // the source contacts from NAT's rule on the lifted motion itself: off around the steps
  const std::vector<uint8_t> own = pair_source_contacts(ch, s.motion, pairs, 0.01);
  CHECK(own[5 * 2] == 1);
  CHECK(own[25 * 2] == 0);  // 3 cm above the planted height
  CHECK_THROWS_AS(field_metrics(ch, s.motion, s.clearance, pairs, std::vector<uint8_t>(3, 0)), std::invalid_argument);
}

TEST_CASE("field: the IK config pairs the robot's feet with the human's") {
  const kin::LoadedCharacter human = kin::load_character_by_name("human");
  const kin::LoadedCharacter robot = kin::load_character_by_name("small-humanoid");
  const std::vector<FootPair> pairs = ik_foot_pairs(human, robot);
  REQUIRE(pairs.size() == 2);
  std::set<std::string> targets;
  for (const FootPair& p : pairs) {
    targets.insert(robot.character->body_names()[p.target_body]);
    for (int f : p.source_feet) {
      const std::vector<int>& feet = human.character->foot_bodies();
      CHECK(std::find(feet.begin(), feet.end(), f) != feet.end());
    }
  }
  CHECK(targets == std::set<std::string>{"left_foot", "right_foot"});
}

TEST_CASE("field: a joint past its range and a joint over the velocity limit") {
  Standing s = standing_robot();
  const kin::Character& ch = *s.lc.character;
  const kin::JointInfo& elbow = joint_named(ch, "left_elbow");  // range [-2.3, 0], at 0 in the rest pose
  REQUIRE(elbow.limited);
  REQUIRE(elbow.upper == 0.0);
  for (int t = 30; t < 35; ++t) s.motion.frames[t].joint_values[elbow.value_offset] = 0.03;  // 0.9 rad/s steps
  s.motion.frames[40].joint_values[elbow.value_offset] = 5e-5;  // within the 1e-4 tolerance
  const kin::JointInfo& shoulder = joint_named(ch, "left_shoulder_pitch");  // range [-3.1, 1.1]
  for (int t = 10; t < 50; ++t) {
    double v = -0.8;           // frame 10: 0.8 rad in one frame = 24 rad/s > 20
    if (t >= 20) v = -0.3;     // frame 20: 0.5 rad = 15 rad/s
    if (t >= 30) v = -0.0;     // frame 30: 0.3 rad = 9 rad/s
    s.motion.frames[t].joint_values[shoulder.value_offset] = v;
  }
  const FieldReport r = measure(s);
  CHECK(r.joint_limit == 5);
  CHECK(r.joint_limit_percent() == doctest::Approx(100.0 * 5 / kFieldFrames));
  CHECK(r.joint_velocity == 1);
  CHECK(r.joint_velocity_percent() == doctest::Approx(100.0 / (kFieldFrames - 1)));
  FieldThresholds slow;
  slow.joint_velocity_limit = 10;  // 24 and 15 rad/s over it, 9 and the elbow's 0.9 under
  CHECK(measure(s, slow).joint_velocity == 2);
  CHECK(r.self_collision == 0);
}

TEST_CASE("field: crossed legs collide, the standing robot does not") {
  Standing s = standing_robot();
  const kin::Character& ch = *s.lc.character;
  const kin::JointInfo& left = joint_named(ch, "left_hip_roll");    // range [-0.35, 1.5]
  const kin::JointInfo& right = joint_named(ch, "right_hip_roll");  // range [-1.5, 0.35]
  for (int t = 20; t < 25; ++t) {  // both legs swung inwards to their limits: the shanks and feet cross
    s.motion.frames[t].joint_values[left.value_offset] = -0.35;
    s.motion.frames[t].joint_values[right.value_offset] = 0.35;
  }
  const std::vector<uint8_t> flags = self_collision_flags(ch, s.motion, 0.0);
  std::set<int> hit;
  for (int t = 0; t < kFieldFrames; ++t)
    if (flags[t]) hit.insert(t);
  CHECK(hit == std::set<int>{20, 21, 22, 23, 24});
  const FieldReport r = measure(s);
  CHECK(r.self_collision == 5);
  CHECK(r.joint_limit == 0);  // at the limits, not past them
  // the contacts found are between the two legs (not adjacent bodies, no exclude pair)
  const auto& mc = dynamic_cast<const kin::MjcfCharacter&>(ch);
  kin::MjcfData d(mc.model());
  mc.pose_to_qpos(s.motion.frames[22], d.qpos());
  kin::mjcf_frames(mc.model(), d);
  std::vector<kin::MjcfContact> contacts;
  REQUIRE(kin::mjcf_self_contacts(mc.model(), d, contacts) > 0);
  for (const kin::MjcfContact& c : contacts) {
    const std::string a = mc.model().body_name(c.body1), b = mc.model().body_name(c.body2);
    CHECK_MESSAGE((a.rfind("left_", 0) == 0) != (b.rfind("left_", 0) == 0), a << " - " << b);
  }
}

TEST_CASE("field: a skeleton's feet are its joints and limits and collision are n/a") {
  Standing s = standing_human();
  const kin::Character& ch = *s.lc.character;
  for (int t = 20; t < 26; ++t) s.motion.frames[t].root_position.z() -= 0.006 * (t - 19);  // 0.6 .. 3.6 cm
  // a ball joint that moves no foot turned by 1 rad in one frame (30 rad/s) at frame 40, then
  // held with q's sign flipped from frame 41 (the same rotation: no motion)
  auto moves_a_foot = [&](int body) {
    for (int f : ch.foot_bodies())
      for (int x = f; x >= 0; x = ch.body_parent()[x])
        if (x == body) return true;
    return false;
  };
  const kin::JointInfo* ball = nullptr;
  for (const kin::JointInfo& j : ch.joints())
    if (j.kind == kin::JointKind::Ball && !moves_a_foot(j.body)) ball = &j;
  REQUIRE(ball != nullptr);
  for (int t = 40; t < kFieldFrames; ++t) {
    double* q = s.motion.frames[t].joint_values.data() + ball->value_offset;
    const Eigen::Quaterniond q0(q[0], q[1], q[2], q[3]);
    const Eigen::Quaterniond q1 = (q0 * Eigen::Quaterniond(Eigen::AngleAxisd(1.0, Eigen::Vector3d::UnitX()))).normalized();
    const double sign = t >= 41 ? -1 : 1;
    q[0] = sign * q1.w(), q[1] = sign * q1.x(), q[2] = sign * q1.y(), q[3] = sign * q1.z();
  }
  const FieldReport r = measure(s);
  CHECK(r.penetration == 5);  // 1.2 .. 3.6 cm
  CHECK(r.penetration_max == doctest::Approx(0.036).epsilon(1e-9));
  CHECK(r.joint_velocity == 1);
  CHECK(std::isnan(r.joint_limit_percent()));
  CHECK(std::isnan(r.self_collision_percent()));
  CHECK(self_collision_flags(ch, s.motion, 0).empty());
  CHECK(r.joint_speed_max == doctest::Approx(30.0).epsilon(1e-6));  // the 1 rad step; the sign flip is no motion

  // A capture whose planted toes sit 4.2 cm above the floor (a joint centre, not the sole): the
  // sole offset from reference clips puts its lowest foot joint back on the ground.
  Standing raised = standing_human();
  for (kin::Pose& p : raised.motion.frames) p.root_position.z() += 0.042;
  for (int t = 20; t < 26; ++t) raised.motion.frames[t].root_position.z() -= 0.006 * (t - 19);
  CHECK(measure(raised).penetration == 0);  // against z = 0 the 3.6 cm dip stays above the floor
  const std::vector<double> soled = sole_clearances(ch, raised.clearance, {standing_human().motion, raised.motion,
                                                                        raised.motion});
  REQUIRE(soled.size() == raised.clearance.size());
  CHECK(soled[0] - raised.clearance[0] == doctest::Approx(0.042 - 0.036).epsilon(1e-9));  // the median clip's lowest
  raised.clearance = sole_clearances(ch, raised.clearance, {standing_human().motion});  // offset 0
  CHECK(measure(raised).penetration == 0);
  Standing offset = standing_human();
  for (kin::Pose& p : offset.motion.frames) p.root_position.z() += 0.042;
  offset.clearance = sole_clearances(ch, offset.clearance, {offset.motion});  // offset 4.2 cm
  CHECK(measure(offset).contact_kept_percent() == 100.0);  // standing on its planted height
  CHECK(measure(standing_human()).contact_kept_percent() == 100.0);
  // (against z = 0 the raised capture's planted feet are 4.2 cm up: no contact kept)
  CHECK(field_metrics(ch, offset.motion, standing_human().clearance, identity_foot_pairs(ch),
                      pair_source_contacts(ch, offset.motion, identity_foot_pairs(ch), 0.01))
            .contact_kept == 0);
  for (int t = 20; t < 26; ++t) offset.motion.frames[t].root_position.z() -= 0.006 * (t - 19);
  const FieldReport o = measure(offset);
  CHECK(o.penetration == 5);
  CHECK(o.penetration_max == doctest::Approx(0.036).epsilon(1e-6));
  // an MJCF robot's heights come from geometry: its clearances pass unchanged
  const Standing robot = standing_robot();
  CHECK(sole_clearances(*robot.lc.character, robot.clearance, {robot.motion}) == robot.clearance);
}

TEST_CASE("field: reports add up, the table shows them, old tables read as absent") {
  FieldReport a, b;
  a.frames = 10, a.penetration = 1, a.penetration_max = 0.02, a.has_joints = true, a.velocity_frames = 9;
  b.frames = 30, b.penetration = 3, b.penetration_max = 0.05, b.contact_frames = 4, b.contact_kept = 3;
  b.has_joints = true, b.velocity_frames = 29, b.joint_velocity = 2;
  a.add(b);
  CHECK(a.penetration_percent() == doctest::Approx(10.0));
  CHECK(a.penetration_max == 0.05);
  CHECK(a.contact_kept_percent() == doctest::Approx(75.0));
  CHECK(a.joint_velocity_percent() == doctest::Approx(100.0 * 2 / 38));
  CHECK(std::isnan(a.joint_limit_percent()));  // no limited joint in either part

  EvalTable t;
  t.condition = "root-vel";
  t.categories = {"locomotion"};
  TableRow row;
  row.method = "ik";
  row.target = "t1";
  CategoryMetrics m;
  m.field_penetration = 12.5, m.field_penetration_max = 0.034, m.field_slide = 3.24, m.field_slide_max = 0.021;
  m.field_contact_kept = 88.0, m.field_joint_limit = 0.0, m.field_joint_velocity = 1.5;  // self-collision NaN: n/a
  m.field_joint_speed_max = 24.24;
  row.metrics["locomotion"] = m;
  t.rows.push_back(row);
  const std::string md = field_markdown(t);
  CHECK(md.find("| ik | t1 | 12.5 / 3.4 | 3.2 / 2.1 | 88.0 | 0.0 | 1.5 / 24.2 | n/a |") != std::string::npos);
  const EvalTable back = table_from_json(table_to_json(t), "mem");
  CHECK(back.rows[0].metrics.at("locomotion").field_contact_kept == 88.0);
  CHECK(std::isnan(back.rows[0].metrics.at("locomotion").field_self_collision));
  nlohmann::json old = table_to_json(t);  // a table written before the field metrics
  for (const char* k : {"field_penetration", "field_penetration_max_m", "field_slide", "field_slide_max_m",
                        "field_contact_kept", "field_joint_limit", "field_joint_velocity", "field_joint_speed_max",
                        "field_self_collision"})
    old["rows"][0]["metrics"]["locomotion"].erase(k);
  const EvalTable before = table_from_json(old, "old");
  CHECK(std::isnan(before.rows[0].metrics.at("locomotion").field_penetration));
  CHECK(field_markdown(before).find("| ik | t1 | — / — | — / — | — | — | — / — | — |") != std::string::npos);
}
