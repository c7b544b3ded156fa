// Condition features Phi: hand-computed cases (straight walk at 1.2 m/s, constant yaw rate, a
// half-size arm), the differentiable form agreeing with the plain one (synthetic and real Bandai
// windows, MJCF robots), gradient checks of the differentiable form, condition sets per
// character pair (the Spot boxing remap on the shipped quadruped specs), the features CSV.
#include <doctest/doctest.h>

#include <charconv>
#include <cmath>
#include <filesystem>
#include <fstream>
#include <sstream>

#include "core/autograd.h"
#include "kinematics/formats/bvh.h"
#include "kinematics/character/conditions.h"
#include "kinematics/character/rotation.h"
#include "kinematics/dataset/resample.h"
#include "kinematics/character/skeleton_character.h"
#include "tests/kinematics/kin_test_motions.h"
#include "tests/support/check.h"
#include "tests/support/gradcheck.h"
#include "tests/support/shared_data.h"

using namespace mf;
using namespace mf::kin;
namespace fs = std::filesystem;

using mf::test::kBandaiWalk;
using mf::test::shared_file;
using mf::test::have_shared;
using mf::test::characters_dir;

namespace {


struct WalkOptions {
  double speed = 1.2, yaw_rate = 0.0, yaw0 = 0.3;
  double bob = 0.0, tilt = 0.0;  // root height and pitch oscillation amplitudes (m, rad)
  double root_scale = 1.0;       // scales the root trajectory (for a scaled character)
};
// The root follows p_{t+1} = p_t + Rz(yaw_t) (speed, 0, 0) / fps, yaw_{t+1} = yaw_t + yaw_rate / fps;
// every ball joint swings about its own axis.
Motion walk(const Character& c, int frames, double fps, const WalkOptions& o) {
  Motion m;
  m.fps = fps;
  Eigen::Vector3d p(0.4, -1.0, 0);
  double yaw = o.yaw0;
  const Pose rest = c.rest_pose();
  for (int t = 0; t < frames; ++t) {
    Pose pose = rest;
    const double time = t / fps;
    pose.root_position = o.root_scale * Eigen::Vector3d(p.x(), p.y(), 0) +
                         Eigen::Vector3d(0, 0, rest.root_position.z() + o.bob * std::sin(6.0 * time));
    const Eigen::Quaterniond tilt(Eigen::AngleAxisd(o.tilt * std::sin(3.0 * time), Eigen::Vector3d(0.3, 1, 0).normalized()));
    pose.root_rotation = yaw_rotation(yaw) * tilt * c.root_reference().conjugate();
    for (size_t j = 0; j < c.joints().size(); ++j) {
      const Eigen::Vector3d axis = Eigen::Vector3d(std::sin(1.0 + j), std::cos(2.0 * j), 0.5).normalized();
      const Eigen::Quaterniond q(Eigen::AngleAxisd(0.4 * std::sin(2.0 * time + 0.7 * j), axis));
      const int vo = c.joints()[j].value_offset;
      pose.joint_values[vo] = q.w(), pose.joint_values[vo + 1] = q.x(), pose.joint_values[vo + 2] = q.y(),
      pose.joint_values[vo + 3] = q.z();
    }
    m.frames.push_back(pose);
    p += yaw_rotation(yaw) * Eigen::Vector3d(o.speed / fps, 0, 0);
    yaw += o.yaw_rate / fps;
  }
  return m;
}

// A small target character on tests/kinematics/data/tiny.bvh with an "arm" and a
// "front-right-leg" limb, mapped from the human's right arm / right hand.
LoadedCharacter tiny_target() {
  nlohmann::json d = {
      {"name", "tiny"},
      {"source", {{"bvh", std::string(MF_SOURCE_DIR) + "/tests/kinematics/data/tiny.bvh"}, {"units", "cm"}}},
      {"end_effectors",
       {{{"name", "gripper"}, {"body", "Shin"}, {"anchor", "Thigh"}},
        {{"name", "gripper-elbow"}, {"body", "Thigh"}, {"anchor", "Pelvis"}},
        {{"name", "fr-foot"}, {"body", "Marker"}, {"anchor", "Pelvis"}},
        {{"name", "fr-knee"}, {"body", "Torso"}, {"anchor", "Pelvis"}}}},
      {"limbs", {{"arm", {"gripper", "gripper-elbow"}}, {"front-right-leg", {"fr-foot", "fr-knee"}}}},
      {"correspondence", {{"right-arm", "arm"}, {"right-hand", "gripper"}}},
      {"conditions",
       {"root-vel", "local-ee:right-arm", "local-ee:right-arm>front-right-leg", "world-ee:right-hand", "world-xy"}}};
  return load_character(parse_character_spec(d, "/"));
}

ConditionTerm term_of(const LoadedCharacter& lc, const std::string& name) { return resolve_condition(lc, name); }

// Normalised [N, W, D] windows of a motion, with the stats of that motion.
TensorD normalized_windows(const LoadedCharacter& lc, const Motion& m, int window, int stride, FeatureStats& stats) {
  const TensorD f = encode_motion_double(*lc.character, m, lc.contact);
  Tensor ff = Tensor::empty(f.shape());
  for (int64_t i = 0; i < f.numel(); ++i) ff.data()[i] = static_cast<float>(f.data()[i]);
  stats = compute_feature_stats({ff});
  TensorD w = extract_windows(f, window, stride);
  const int64_t D = f.size(1);
  for (int64_t i = 0; i < w.numel(); ++i) w.data()[i] = (w.data()[i] - stats.mean[i % D]) / stats.std[i % D];
  return w;
}

}  // namespace

TEST_CASE("conditions: names parse, dims and column names follow the family") {
  const ConditionName a = parse_condition_name("local-ee:right-arm>front-right-leg");
  CHECK(a.family == ConditionFamily::LocalEE);
  CHECK(a.set == "right-arm");
  CHECK(a.target_set == "front-right-leg");
  CHECK(parse_condition_name("root-vel").family == ConditionFamily::RootVel);
  CHECK(parse_condition_name("world-ee:hands").set == "hands");
  for (const char* bad : {"root-velocity", "local-ee", "local-ee:", "world-xy:hands", "local-ee:a>", "local-ee:a>b>c"})
    CHECK_THROWS_AS(parse_condition_name(bad), std::invalid_argument);
  const LoadedCharacter h = load_character_by_name("human");
  const ConditionTerm rv = term_of(h, "root-vel");
  CHECK(rv.dim() == 6);
  CHECK(rv.column_names(*h.character) == std::vector<std::string>{"vx", "vy", "vz", "wx", "wy", "wz"});
  const ConditionTerm arms = term_of(h, "local-ee:both-arms");
  CHECK(arms.dim() == 12);
  CHECK(arms.column_names(*h.character)[0] == "left-hand.x");
  CHECK(term_of(h, "null").dim() == 0);
  CHECK(term_of(h, "root-vel-planar").dim() == 3);
  CHECK(term_of(h, "world-xy").dim() == 2);
  CHECK(term_of(h, "world-z").dim() == 1);
}

TEST_CASE("conditions: a straight walk at 1.2 m/s gives root-vel (1.2, 0, 0, 0, 0, 0)") {
  const LoadedCharacter h = load_character_by_name("human");
  const Character& c = *h.character;
  for (double yaw0 : {0.0, 0.3, -2.5}) {  // any heading: the result is in the root-aligned frame
    WalkOptions o;
    o.yaw0 = yaw0;
    const Motion m = walk(c, 64, 30.0, o);
    const TensorD phi = condition_windows(c, m, term_of(h, "root-vel"), 32, 16);
    REQUIRE(phi.size(0) == 3);
    for (int64_t w = 0; w < phi.size(0); ++w) {
      const double expected[6] = {1.2, 0, 0, 0, 0, 0};
      for (int k = 0; k < 6; ++k) CHECK(std::fabs(phi.data()[w * 6 + k] - expected[k]) < 1e-4);
    }
    // The planar variant and the differentiable form say the same.
    const TensorD planar = condition_windows(c, m, term_of(h, "root-vel-planar"), 32, 16);
    CHECK(std::fabs(planar.data()[0] - 1.2) < 1e-4);
    FeatureStats st;
    const TensorD win = normalized_windows(h, m, 32, 16, st);
    const TensorD diff = condition_features(win, st, c, term_of(h, "root-vel"), m.fps);
    CHECK_ALLCLOSE(diff, phi, 1e-9, 0.0);
  }
}

TEST_CASE("conditions: a turn at a constant yaw rate gives that rate (also across +-pi)") {
  const LoadedCharacter h = load_character_by_name("human");
  const Character& c = *h.character;
  for (double rate : {0.5, -1.3}) {
    WalkOptions o;
    o.speed = 1.0;
    o.yaw_rate = rate;
    o.yaw0 = 3.0;  // the heading wraps through pi inside the windows
    const Motion m = walk(c, 96, 30.0, o);
    const TensorD phi = condition_windows(c, m, term_of(h, "root-vel"), 32, 8);
    for (int64_t w = 0; w < phi.size(0); ++w) {
      CHECK(phi.data()[w * 6 + 0] == doctest::Approx(1.0).epsilon(1e-9));
      CHECK(std::fabs(phi.data()[w * 6 + 1]) < 1e-9);
      CHECK(phi.data()[w * 6 + 5] == doctest::Approx(rate).epsilon(1e-9));
    }
    // world-xy of a circle: mean of the chord positions k steps along (hand-computed sum).
    const TensorD xy = condition_windows(c, m, term_of(h, "world-xy"), 32, 32);
    double sx = 0, sy = 0;
    Eigen::Vector2d p(0, 0);
    for (int k = 0; k < 32; ++k) {
      sx += p.x(), sy += p.y();
      p += Eigen::Vector2d(std::cos(k * rate / 30.0), std::sin(k * rate / 30.0)) / 30.0;
    }
    CHECK(xy.data()[0] == doctest::Approx(sx / 32).epsilon(1e-9));
    CHECK(xy.data()[1] == doctest::Approx(sy / 32).epsilon(1e-9));
  }
}

TEST_CASE("conditions: limb normalisation makes a half-size arm give the same local-ee feature") {
  const LoadedCharacter h = load_character_by_name("human");
  const LoadedCharacter hh = load_character_by_name("half-human");
  WalkOptions o;
  o.yaw_rate = 0.4;
  o.bob = 0.02;
  o.tilt = 0.1;
  const Motion m = walk(*h.character, 40, 30.0, o);
  WalkOptions oh = o;
  oh.root_scale = 0.5;
  oh.bob = 0.5 * o.bob;
  const Motion mh = walk(*hh.character, 40, 30.0, oh);  // the same joint angles on the half-size body
  for (const char* name : {"local-ee:left-arm", "local-ee:both-arms", "local-ee:legs"}) {
    INFO(std::string(name));
    const TensorD full = condition_windows(*h.character, m, term_of(h, name), 32, 4);
    const TensorD half = condition_windows(*hh.character, mh, term_of(hh, name), 32, 4);
    CHECK_ALLCLOSE(half, full, 1e-12, 0.0);
    // Not trivially zero: the hand sits most of a limb length from the shoulder.
    const double reach = std::sqrt(full.data()[0] * full.data()[0] + full.data()[1] * full.data()[1] +
                                   full.data()[2] * full.data()[2]);
    CHECK(reach > 0.5);
    CHECK(reach <= 1.0);
  }
  // Unnormalised world positions do halve.
  const TensorD wf = condition_windows(*h.character, m, term_of(h, "world-ee:left-hand"), 32, 4);
  const TensorD wh = condition_windows(*hh.character, mh, term_of(hh, "world-ee:left-hand"), 32, 4);
  for (int64_t i = 0; i < wf.numel(); ++i) CHECK(wh.data()[i] == doctest::Approx(0.5 * wf.data()[i]).epsilon(1e-9));
}

TEST_CASE("conditions: the differentiable form on normalised features agrees with the plain form") {
  const LoadedCharacter h = load_character_by_name("human");
  const Character& c = *h.character;
  WalkOptions o;
  o.yaw_rate = 0.7;
  o.bob = 0.03;
  o.tilt = 0.15;
  o.yaw0 = 2.8;
  const Motion m = walk(c, 80, 30.0, o);
  FeatureStats st;
  const TensorD win = normalized_windows(h, m, 32, 8, st);
  Tensor winf = Tensor::empty(win.shape());
  for (int64_t i = 0; i < win.numel(); ++i) winf.data()[i] = static_cast<float>(win.data()[i]);
  for (const char* name : {"root-vel", "root-vel-planar", "local-ee:both-arms", "local-ee:legs", "world-ee:hands",
                           "world-ee:head", "world-xy", "world-z", "null"}) {
    INFO(std::string(name));
    const ConditionTerm t = term_of(h, name);
    const TensorD plain = condition_windows(c, m, t, 32, 8);
    const TensorD diff = condition_features(win, st, c, t, m.fps);
    CHECK_ALLCLOSE(diff, plain, 1e-9, 0.0);  // double: the same numbers up to rounding
    const Tensor difff = condition_features(winf, st, c, t, m.fps);
    CHECK_ALLCLOSE(difff, plain, 2e-4, 1e-4);  // float32 features and ops
  }
  if (!have_shared(kBandaiWalk)) return;
  SpecSearchPaths roots;
  roots.roots.push_back(MF_SHARED_DATA_DIR);
  const LoadedCharacter b = load_character(characters_dir() / "bandai-human.json", roots);
  const Character& sc = *b.character;
  const Motion mb = sc.read_motion_file(shared_file(kBandaiWalk));
  FeatureStats sb;
  const TensorD wb = normalized_windows(b, mb, 32, 16, sb);
  for (const char* name : {"root-vel", "local-ee:both-arms", "world-ee:hands", "world-xy", "world-z"}) {
    INFO(std::string(name));
    const ConditionTerm t = term_of(b, name);
    CHECK_ALLCLOSE(condition_features(wb, sb, sc, t, mb.fps), condition_windows(sc, mb, t, 32, 16), 1e-9, 0.0);
  }
}

TEST_CASE("conditions: the differentiable form passes a double-precision gradient check") {
  const LoadedCharacter tiny = tiny_target();
  const Character& c = *tiny.character;
  WalkOptions o;
  o.yaw_rate = 0.9;
  o.bob = 0.03;
  o.tilt = 0.2;
  const Motion m = walk(c, 12, 30.0, o);
  FeatureStats st;
  TensorD win = normalized_windows(tiny, m, 4, 5, st);  // [2, 4, D]
  REQUIRE(win.size(0) == 2);
  // Move the inputs off the exact encoding so the check is generic (6-D columns no longer orthonormal).
  Rng rng(21);
  for (int64_t i = 0; i < win.numel(); ++i) win.data()[i] += 0.05 * (2 * rng.uniform_double() - 1);
  win.set_requires_grad(true);
  for (const char* name : {"root-vel", "root-vel-planar", "local-ee:right-arm", "local-ee:right-arm>front-right-leg",
                           "world-ee:right-hand", "world-xy", "world-z"}) {
    INFO(std::string(name));
    const ConditionTerm t = term_of(tiny, name);
    auto f = [&](const std::vector<TensorD>& in) { return condition_features(in[0], st, c, t, m.fps); };
    // eps 1e-6, atol 1e-5, rtol 1e-3 (torch.autograd.gradcheck's defaults).
    CHECK_GRADCHECK(f, std::vector<TensorD>{win});
  }
}

TEST_CASE("conditions: condition sets per character pair, remaps and errors") {
  const LoadedCharacter h = load_character_by_name("human");
  const LoadedCharacter hh = load_character_by_name("half-human");
  const auto same = build_condition_set(h, hh);
  REQUIRE(same.size() == h.spec.conditions.size());
  CHECK(same[0].name == "null");
  for (const auto& pc : same) CHECK(pc.source.end_effectors == pc.target.end_effectors);  // identity by name
  const LoadedCharacter tiny = tiny_target();
  const auto set = build_condition_set(h, tiny);
  REQUIRE(set.size() == 6);  // null added first
  CHECK(set[0].name == "null");
  auto ee_names = [](const LoadedCharacter& lc, const std::vector<int>& idx) {
    std::vector<std::string> n;
    for (int i : idx) n.push_back(lc.character->end_effectors()[i].name);
    return n;
  };
  CHECK(set[2].name == "local-ee:right-arm");
  CHECK(ee_names(h, set[2].source.end_effectors) == std::vector<std::string>{"right-hand", "right-elbow"});
  CHECK(ee_names(tiny, set[2].target.end_effectors) == std::vector<std::string>{"gripper", "gripper-elbow"});
  // One human limb, two target limbs under two names (the Spot boxing remap).
  CHECK(ee_names(tiny, set[3].target.end_effectors) == std::vector<std::string>{"fr-foot", "fr-knee"});
  CHECK(ee_names(tiny, set[4].target.end_effectors) == std::vector<std::string>{"gripper"});
  // The single-character view used by `moreflow features` resolves the target side.
  CHECK(term_of(tiny, "local-ee:right-arm>front-right-leg").end_effectors == set[3].target.end_effectors);
  // Errors name the target spec and the condition.
  CHECK_THROWS_WITH_AS(build_condition_set(h, tiny, {"local-ee:left-arm"}), doctest::Contains("left-arm"), SpecError);
  CHECK_THROWS_WITH_AS(build_condition_set(h, tiny, {"local-ee:both-arms>arm"}), doctest::Contains("has 4 end-effectors"),
                       SpecError);
  CHECK_THROWS_WITH_AS(build_condition_set(h, tiny, {"spin-rate"}), doctest::Contains("field 'conditions'"), SpecError);
  CHECK_THROWS_WITH_AS(build_condition_set(h, tiny, {"local-ee:tail"}), doctest::Contains("'tail'"), SpecError);
  // Misuse of the feature tensor.
  FeatureStats st;
  st.mean.assign(3, 0.0);
  st.std.assign(3, 1.0);
  CHECK_THROWS_AS(condition_features(TensorD::zeros(Shape{1, 4, 3}), st, *tiny.character, term_of(tiny, "world-z"), 30.0),
                  ShapeError);
}

namespace {

std::vector<std::string> split(const std::string& line, char sep) {
  std::vector<std::string> out;
  std::stringstream ss(line);
  std::string field;
  while (std::getline(ss, field, sep)) out.push_back(field);
  return out;
}

std::vector<std::string> names_of(const LoadedCharacter& lc, const std::vector<int>& idx) {
  std::vector<std::string> n;
  for (int i : idx) n.push_back(lc.character->end_effectors()[i].name);
  return n;
}

const PairCondition* find_pair(const std::vector<PairCondition>& set, const std::string& name) {
  for (const auto& pc : set)
    if (pc.name == name) return &pc;
  return nullptr;
}

}  // namespace

TEST_CASE("conditions: the features CSV has the header of the issue and the plain values") {
  const LoadedCharacter h = load_character_by_name("human");
  const Character& c = *h.character;
  WalkOptions o;
  o.yaw_rate = 0.5;
  o.tilt = 0.1;
  const Motion m = walk(c, 50, 30.0, o);
  const std::string csv = condition_csv(c, m, term_of(h, "root-vel"), 32, 4);
  std::vector<std::string> lines = split(csv, '\n');
  REQUIRE(lines.size() == 1 + window_starts(50, 32, 4).size());
  CHECK(lines[0] == "window,start_frame,vx,vy,vz,wx,wy,wz");
  const TensorD phi = condition_windows(c, m, term_of(h, "root-vel"), 32, 4);
  for (size_t w = 0; w + 1 < lines.size(); ++w) {
    const auto f = split(lines[w + 1], ',');
    REQUIRE(f.size() == 8);
    CHECK(f[0] == std::to_string(w));
    CHECK(f[1] == std::to_string(4 * w));
    for (int k = 0; k < 6; ++k) {
      double v = 0;
      const auto r = std::from_chars(f[2 + k].data(), f[2 + k].data() + f[2 + k].size(), v);
      CHECK(r.ec == std::errc());
      CHECK(v == phi.data()[w * 6 + k]);  // shortest round-trip form: exactly the plain value
    }
  }
  CHECK(split(condition_csv(c, m, term_of(h, "local-ee:left-arm"), 32, 8), '\n')[0] ==
        "window,start_frame,left-hand.x,left-hand.y,left-hand.z,left-elbow.x,left-elbow.y,left-elbow.z");
  CHECK(split(condition_csv(c, m, term_of(h, "world-xy"), 32, 8), '\n')[0] == "window,start_frame,x,y");
  CHECK(split(condition_csv(c, m, term_of(h, "world-z"), 32, 8), '\n')[0] == "window,start_frame,z");
  CHECK(split(condition_csv(c, m, term_of(h, "root-vel-planar"), 32, 8), '\n')[0] == "window,start_frame,vx,vy,wz");
  CHECK(condition_csv(c, m, term_of(h, "null"), 32, 16) == "window,start_frame\n0,0\n1,16\n");
  CHECK_THROWS_WITH_AS(condition_csv(c, m, term_of(h, "root-vel"), 64, 1), doctest::Contains("fewer than one window"),
                       std::invalid_argument);
  CHECK_THROWS_AS(condition_csv(c, m, term_of(h, "root-vel"), 32, 0), std::invalid_argument);
}

TEST_CASE("conditions: the Spot boxing remap on the shipped quadruped specs (right arm -> gripper or front-right leg)") {
  const LoadedCharacter h = load_character_by_name("human");
  std::vector<std::string> specs = {"quadruped-arm"};
  SpecSearchPaths roots;
  roots.roots.push_back(std::string(MF_SHARED_DATA_DIR) + "/models");
  if (fs::exists(std::string(MF_SHARED_DATA_DIR) + "/models/boston_dynamics_spot/spot_arm.xml"))
    specs.push_back("spot");
  else
    MESSAGE("spot skipped: ../shared/data/models is absent");
  for (const auto& name : specs) {
    INFO(name);
    const LoadedCharacter q = load_character_by_name(name, roots);
    const auto set = build_condition_set(h, q);
    CHECK(set[0].name == "null");
    const PairCondition* gripper = find_pair(set, "local-ee:right-arm");
    const PairCondition* leg = find_pair(set, "local-ee:right-arm>front-right-leg");
    REQUIRE(gripper);
    REQUIRE(leg);
    const std::vector<std::string> arm = {"right-hand", "right-elbow"};
    CHECK(names_of(h, gripper->source.end_effectors) == arm);
    CHECK(names_of(h, leg->source.end_effectors) == arm);
    CHECK(names_of(q, gripper->target.end_effectors) == std::vector<std::string>{"gripper", "arm-elbow"});
    CHECK(names_of(q, leg->target.end_effectors) == std::vector<std::string>{"front-right-foot", "front-right-knee"});
    // Human legs pair diagonally: left foot -> front-left + rear-right.
    const PairCondition* left_leg = find_pair(set, "local-ee:left-leg");
    REQUIRE(left_leg);
    CHECK(names_of(h, left_leg->source.end_effectors) == std::vector<std::string>{"left-foot", "left-knee"});
    CHECK(names_of(q, left_leg->target.end_effectors) == std::vector<std::string>{"front-left-foot", "rear-right-foot"});
    // Every named condition has equal source and target sizes.
    for (const auto& pc : set) CHECK_MESSAGE(pc.source.dim() == pc.target.dim(), pc.name);
  }
  // The front-feet variant maps the arms to the front legs and remaps the right arm to the gripper.
  const LoadedCharacter ff = load_character_by_name("quadruped-arm-front-feet");
  const auto set = build_condition_set(h, ff);
  const PairCondition* right = find_pair(set, "local-ee:right-arm");
  REQUIRE(right);
  CHECK(names_of(ff, right->target.end_effectors) == std::vector<std::string>{"front-right-foot", "front-right-knee"});
  const PairCondition* remap = find_pair(set, "local-ee:right-arm>arm");
  REQUIRE(remap);
  CHECK(names_of(ff, remap->target.end_effectors) == std::vector<std::string>{"gripper", "arm-elbow"});
}

TEST_CASE("conditions: on MJCF robots the two forms agree and the differentiable one passes gradcheck") {
  const LoadedCharacter q = load_character_by_name("quadruped-arm");
  const Character& c = *q.character;
  const Motion m = test_motions::robot_walk(c, 70, 30.0);
  FeatureStats st;
  const TensorD win = normalized_windows(q, m, 32, 19, st);
  REQUIRE(win.size(0) == 3);  // starts 0, 19, 38
  for (const char* name : {"root-vel", "root-vel-planar", "local-ee:right-arm", "local-ee:right-arm>front-right-leg",
                           "local-ee:legs", "world-ee:right-hand", "world-xy", "world-z"}) {
    INFO(std::string(name));
    const ConditionTerm t = term_of(q, name);
    CHECK_ALLCLOSE(condition_features(win, st, c, t, m.fps), condition_windows(c, m, t, 32, 19), 1e-9, 0.0);
  }
  const LoadedCharacter sh = load_character_by_name("small-humanoid");
  const Motion ms = test_motions::robot_walk(*sh.character, 40, 30.0);
  FeatureStats ss;
  const TensorD ws = normalized_windows(sh, ms, 32, 8, ss);
  for (const char* name : {"root-vel", "local-ee:both-arms", "world-ee:hands", "world-xy"}) {
    INFO(std::string(name));
    const ConditionTerm t = term_of(sh, name);
    CHECK_ALLCLOSE(condition_features(ws, ss, *sh.character, t, ms.fps), condition_windows(*sh.character, ms, t, 32, 8),
                   1e-9, 0.0);
  }
  // Gradient check on a short window of the quadruped (hinge channels), inputs off the encoding.
  const Motion shortm = test_motions::robot_walk(c, 4, 30.0);
  TensorD small = normalized_windows(q, shortm, 3, 1, st).narrow0(0, 1).contiguous();  // [1, 3, D]
  Rng rng(5);
  for (int64_t i = 0; i < small.numel(); ++i) small.data()[i] += 0.05 * (2 * rng.uniform_double() - 1);
  small.set_requires_grad(true);
  for (const char* name : {"root-vel", "local-ee:right-arm>front-right-leg", "world-ee:right-hand", "world-xy"}) {
    INFO(std::string(name));
    const ConditionTerm t = term_of(q, name);
    auto f = [&](const std::vector<TensorD>& in) { return condition_features(in[0], st, c, t, 30.0); };
    CHECK_GRADCHECK(f, std::vector<TensorD>{small});  // eps 1e-6, atol 1e-5, rtol 1e-3
  }
}

TEST_CASE("conditions: a real CMU walk (120 fps -> 30 fps, CMU units inferred) walks forward at a human pace") {
  const std::string clip = shared_file("mocap/cmu_mb/locomotion/02_01.bvh");
  if (!have_shared("mocap/cmu_mb/locomotion/02_01.bvh")) return;
  SpecSearchPaths roots;
  roots.roots.push_back(MF_SHARED_DATA_DIR);
  const LoadedCharacter cmu = load_character_by_name("cmu-human", roots);
  const Character& sc = *cmu.character;
  const Motion m = resample_motion(sc, sc.read_motion_file(clip));
  const TensorD phi = condition_windows(sc, m, term_of(cmu, "root-vel"), 32, 8);
  REQUIRE(phi.size(0) > 0);
  double vx = 0, vy = 0;
  for (int64_t w = 0; w < phi.size(0); ++w) vx += phi.data()[w * 6], vy += phi.data()[w * 6 + 1];
  vx /= phi.size(0), vy /= phi.size(0);
  MESSAGE("CMU 02_01 walk: mean root-vel vx " << vx << " m/s, vy " << vy << " m/s");
  // Forward (x) in the root-aligned frame at a walking pace: centimetre units would give a 5.6x
  // slower walk, a wrong root_forward a sideways or backward one.
  CHECK(vx > 0.7);
  CHECK(vx < 2.0);
  CHECK(std::fabs(vy) < 0.3 * vx);
}
