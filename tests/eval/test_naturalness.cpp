// NAT flags exactly the frames where a foot slide, a ground penetration, a jerk spike or a
// joint-limit violation was injected into an otherwise clean motion (the small humanoid
// standing still on z = 0). Each defect goes into its own copy of the clean motion, shaped so
// that it trips only its own test (the slide and the dip are smooth enough to stay under the
// jerk threshold; the jerk spike goes up, so no foot is in contact while it moves).
#include <doctest/doctest.h>

#include <unistd.h>

#include <cmath>
#include <filesystem>
#include <set>

#include "eval/naturalness.h"
#include "kinematics/ik/ik.h"
#include "kinematics/formats/bvh.h"
#include "kinematics/character/skeleton_character.h"
#include "kinematics/character/spec.h"
#include "vq/motion_io.h"

using namespace mf;
using namespace mf::eval;

namespace {

constexpr int kFrames = 60;

struct Clean {
  kin::LoadedCharacter lc;
  std::vector<double> clearance;
  kin::Motion motion;
};

// The reference pose shifted so that its lowest foot body is at its clearance (z = 0 floor).
Clean clean_motion() {
  Clean c;
  c.lc = kin::load_character_by_name("small-humanoid");
  const kin::Character& ch = *c.lc.character;
  kin::Pose p = kin::ik_reference_pose(c.lc);
  c.clearance = ground_clearances(ch, p);
  kin::BodyFrames f;
  ch.forward_kinematics(p, f);
  double lowest = 1e9;
  for (int b : ch.foot_bodies()) lowest = std::min(lowest, f.position[b].z());
  p.root_position.z() -= lowest;
  c.motion.fps = 30;
  c.motion.frames.assign(kFrames, p);
  return c;
}

std::set<int> flagged(const NaturalnessReport& r, uint8_t flag) {
  std::set<int> s;
  for (size_t t = 0; t < r.flags.size(); ++t)
    if (r.flags[t] & flag) s.insert(static_cast<int>(t));
  return s;
}

void check_only(const NaturalnessReport& r, uint8_t flag, const std::set<int>& expected) {
  CHECK(flagged(r, flag) == expected);
  for (uint8_t other : {kFootSlide, kPenetration, kJerk, kJointLimit})
    if (other != flag) CHECK(flagged(r, other).empty());
  CHECK(r.unnatural == int64_t(expected.size()));
  CHECK(r.natural_percent() == doctest::Approx(100.0 * (kFrames - double(expected.size())) / kFrames));
}

bool is_ancestor(const kin::Character& ch, int a, int b) {  // a above b (or a == b)
  for (int x = b; x >= 0; x = ch.body_parent()[x])
    if (x == a) return true;
  return false;
}

}  // namespace

TEST_CASE("nat: the clean standing motion is 100 percent natural") {
  const Clean c = clean_motion();
  const NaturalnessReport r = naturalness(*c.lc.character, c.motion, c.clearance);
  CHECK(r.frames == kFrames);
  CHECK(r.unnatural == 0);
  CHECK(r.natural_percent() == 100.0);
}

TEST_CASE("nat: a foot slide flags the frames moving faster than 0.75 m/s on both sides") {
  Clean c = clean_motion();
  // per-frame root steps (m/s) from frame 10: a trapezoid; jerk 0.5 m/s per frame -> 450 m/s^3
  const double speeds[] = {0.5, 1.0, 1.5, 1.5, 1.5, 1.0, 0.5};
  double x = 0;
  for (int t = 0; t < kFrames; ++t) {
    const int step = t - 1 - 10;  // step between frames t - 1 and t
    if (step >= 0 && step < 7) x += speeds[step] / 30.0;
    c.motion.frames[t].root_position.x() += x;
  }
  // steps 1..5 (frames 12..16 reached) exceed 0.75 m/s: frames with both neighbours' steps fast
  const NaturalnessReport r = naturalness(*c.lc.character, c.motion, c.clearance);
  check_only(r, kFootSlide, {12, 13, 14, 15});
}

TEST_CASE("nat: a ground penetration deeper than 3 cm flags exactly those frames") {
  Clean c = clean_motion();
  const double depth[] = {0.01, 0.02, 0.035, 0.05, 0.05, 0.035, 0.02, 0.01};  // frames 20..27
  for (int i = 0; i < 8; ++i) c.motion.frames[20 + i].root_position.z() -= depth[i];
  const NaturalnessReport r = naturalness(*c.lc.character, c.motion, c.clearance);
  check_only(r, kPenetration, {22, 23, 24, 25});
}

TEST_CASE("nat: a jerk spike flags the frames whose third difference holds it") {
  Clean c = clean_motion();
  const int k = 30;
  c.motion.frames[k].root_position.z() += 0.1;  // |D3| = 0.1 or 0.3 m -> 2,700 or 8,100 m/s^3
  const NaturalnessReport r = naturalness(*c.lc.character, c.motion, c.clearance);
  check_only(r, kJerk, {k - 2, k - 1, k, k + 1});
  // below the threshold: 0.02 m gives at most 3 * 0.02 * 27,000 = 1,620 m/s^3
  Clean quiet = clean_motion();
  quiet.motion.frames[k].root_position.z() += 0.02;
  CHECK(naturalness(*quiet.lc.character, quiet.motion, quiet.clearance).unnatural == 0);
}

TEST_CASE("nat: a joint beyond its limit flags exactly the violating frames") {
  Clean c = clean_motion();
  const kin::Character& ch = *c.lc.character;
  // a limited hinge that moves no foot (an arm joint)
  const kin::JointInfo* joint = nullptr;
  for (const kin::JointInfo& j : ch.joints()) {
    if (!j.limited || j.kind != kin::JointKind::Hinge) continue;
    bool moves_foot = false;
    for (int f : ch.foot_bodies()) moves_foot |= is_ancestor(ch, j.body, f);
    if (!moves_foot) {
      joint = &j;
      break;
    }
  }
  REQUIRE(joint != nullptr);
  const double q0 = c.motion.frames[0].joint_values[joint->value_offset];
  REQUIRE(q0 <= joint->upper);
  // raised-cosine ramp to the limit over frames 10..29, over it (by 0.03 rad) at 30..34, back
  for (int t = 0; t < kFrames; ++t) {
    double v = q0;
    if (t >= 10 && t < 30) v = q0 + (joint->upper - q0) * 0.5 * (1 - std::cos(M_PI * (t - 10) / 20.0));
    if (t >= 30 && t < 35) v = joint->upper + 0.03;
    if (t >= 35 && t < 55) v = joint->upper + (q0 - joint->upper) * 0.5 * (1 - std::cos(M_PI * (t - 35) / 20.0));
    c.motion.frames[t].joint_values[joint->value_offset] = v;
  }
  const NaturalnessReport r = naturalness(ch, c.motion, c.clearance);
  check_only(r, kJointLimit, {30, 31, 32, 33, 34});
}

TEST_CASE("nat: bad input is named") {
  const Clean c = clean_motion();
  CHECK_THROWS_AS(naturalness(*c.lc.character, c.motion, std::vector<double>(2, 0.0)), std::invalid_argument);
  NaturalnessReport a, b;
  a.frames = 3, a.unnatural = 1, a.flags = {0, 1, 0};
  b.frames = 1, b.unnatural = 1, b.flags = {4}, b.jerk = 1;
  a.add(b);
  CHECK(a.frames == 4);
  CHECK(a.flags.size() == 4);
  CHECK(a.natural_percent() == doctest::Approx(50.0));
}

// What eval measures is what a user gets: a half-human motion (the jerkiest kind of output, a
// decoded flow result; here a swinging arm with a spike) written by write_character_motion and
// measured from the file by plain BVH forward kinematics in its centimetres has the per-frame
// jerk and the NAT flags eval computes in memory. (The half-human file used to hold the
// full-size skeleton: every position, and so every jerk, twice what eval measured.)
TEST_CASE("nat: the jerk of a written half-human BVH read back equals eval's in-memory jerk") {
  const kin::LoadedCharacter lc = kin::load_character_by_name("half-human");
  const auto& sc = dynamic_cast<const kin::SkeletonCharacter&>(*lc.character);
  kin::Motion m;
  m.fps = 30;
  const kin::Pose rest = sc.rest_pose();
  for (int t = 0; t < kFrames; ++t) {
    kin::Pose p = rest;
    p.root_position.x() += 0.6 * t / 30.0;
    for (int j = 0; j + 1 < sc.num_bodies(); j += 3) {  // every third ball joint swings
      const double a = 0.4 * std::sin(0.3 * t + j) + (t == 31 ? 0.3 : 0.0);
      const Eigen::Quaterniond q(Eigen::AngleAxisd(a, Eigen::Vector3d::UnitY()));
      double* v = p.joint_values.data() + 4 * j;
      v[0] = q.w(), v[1] = q.x(), v[2] = q.y(), v[3] = q.z();
    }
    m.frames.push_back(p);
  }
  const std::vector<double> clearance = ground_clearances(sc, rest);
  const NaturalnessReport in_memory = naturalness(sc, m, clearance);
  REQUIRE(in_memory.jerk > 0);  // the spike is over the threshold: the comparison is not vacuous

  const std::string path = (std::filesystem::temp_directory_path() /
                            ("mf_nat_half_human_" + std::to_string(::getpid()) + ".bvh")).string();
  vq::write_character_motion(lc, m, path);
  const kin::Bvh file = kin::read_bvh(path);
  const kin::Motion back = vq::read_character_motion(lc, path, 30.0);  // through the character
  std::filesystem::remove(path);
  const NaturalnessReport read_back = naturalness(sc, back, clearance);
  CHECK(read_back.flags == in_memory.flags);
  const int T = file.num_frames;
  REQUIRE(T == kFrames);
  std::vector<Eigen::Vector3d> x, joint_pos;
  std::vector<Eigen::Quaterniond> joint_rot;
  for (int t = 0; t < T; ++t) {
    kin::bvh_forward_kinematics(file, file.frame(t), joint_pos, joint_rot);
    for (int b = 0; b < sc.num_bodies(); ++b) x.push_back(0.01 * (sc.axis_map() * joint_pos[sc.body_bvh_joint(b)]));
  }
  const std::vector<double> from_file = largest_body_jerk(x, T, sc.num_bodies(), 1.0 / file.frame_time);
  REQUIRE(from_file.size() == in_memory.jerk_per_frame.size());
  for (int t = 0; t < T; ++t)  // the file's text rounding only: 1e-4 relative, 0.5 m/s^3 absolute
    if (std::isnan(in_memory.jerk_per_frame[t]))  // no stencil: the first and the last two frames
      CHECK(std::isnan(from_file[t]));
    else
      CHECK(std::fabs(from_file[t] - in_memory.jerk_per_frame[t]) <= 0.5 + 1e-4 * in_memory.jerk_per_frame[t]);
}

TEST_CASE("nat: jerk percentiles by nearest rank, per body group") {
  CHECK(percentile({4, 1, 3, 2}, 50) == 2);
  CHECK(percentile({4, 1, 3, 2}, 99) == 4);
  CHECK(percentile({4, 1, 3, 2}, 25) == 1);
  CHECK(std::isnan(percentile({std::nan(""), std::nan("")}, 50)));
  CHECK(percentile({std::nan(""), 7.0}, 50) == 7);
  // A spike on one foot shows in the distal group only.
  Clean c = clean_motion();
  const int k = 30;
  const kin::Character& ch = *c.lc.character;
  const std::vector<uint8_t> distal = distal_bodies(ch);
  const int foot = ch.foot_bodies().at(0);
  CHECK(distal[foot] == 1);
  CHECK(distal[0] == 0);  // the root
  std::vector<Eigen::Vector3d> x;
  kin::BodyFrames f;
  for (int t = 0; t < kFrames; ++t) {
    ch.forward_kinematics(c.motion.frames[t], f);
    for (int b = 0; b < ch.num_bodies(); ++b) x.push_back(f.position[b] + (t == k && b == foot ? Eigen::Vector3d(0, 0, 0.1) : Eigen::Vector3d::Zero()));
  }
  std::vector<uint8_t> proximal(distal.size());
  for (size_t b = 0; b < distal.size(); ++b) proximal[b] = !distal[b];
  const std::vector<double> jd = largest_body_jerk(x, kFrames, ch.num_bodies(), 30, distal);
  const std::vector<double> jp = largest_body_jerk(x, kFrames, ch.num_bodies(), 30, proximal);
  CHECK(jd[k] == doctest::Approx(0.3 * 27000));  // the stencil's weight 3 on the spiked frame
  CHECK(jp[k] < 1e-6);
  CHECK(std::isnan(jd[0]));
}
