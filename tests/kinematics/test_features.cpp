// Character specs (built-in human / half-human, errors naming file and field) and the motion
// representation: layout (and its listing in docs/kinematics.md), encode/decode (synthetic,
// real Bandai and CMU clips, and MJCF robots through qpos rows, within 1 mm in float32),
// contacts, normalisation statistics, windows.
#include <doctest/doctest.h>

#include <cmath>
#include <filesystem>
#include <fstream>
#include <set>

#include "kinematics/formats/bvh.h"
#include "kinematics/character/mjcf_character.h"
#include "kinematics/character/motion_features.h"
#include "kinematics/character/qpos_csv.h"
#include "kinematics/dataset/resample.h"
#include "kinematics/character/rotation.h"
#include "kinematics/character/skeleton_character.h"
#include "kinematics/character/spec.h"
#include "tests/kinematics/kin_test_motions.h"
#include "tests/support/check.h"
#include "tests/support/shared_data.h"

using namespace mf;
using namespace mf::kin;
namespace fs = std::filesystem;

using mf::test::kBandaiWalk;
using mf::test::kCmuWalk;
using mf::test::shared_file;
using mf::test::have_shared;
using mf::test::characters_dir;

namespace {


// A synthetic clip: the root follows p_{t+1} = p_t + Rz(yaw_t) (speed, 0, 0) / fps with
// yaw_{t+1} = yaw_t + yaw_rate / fps, bobbing in height, every ball joint swinging about its own axis.
Motion synthetic_walk(const Character& c, int frames, double fps, double speed, double yaw_rate, double yaw0 = 0.3) {
  Motion m;
  m.fps = fps;
  Eigen::Vector3d p(0.4, -1.0, 0);
  double yaw = yaw0;
  const Pose rest = c.rest_pose();
  for (int t = 0; t < frames; ++t) {
    Pose pose = rest;
    const double time = t / fps;
    pose.root_position = Eigen::Vector3d(p.x(), p.y(), rest.root_position.z() + 0.02 * std::sin(6.0 * time));
    const Eigen::Quaterniond tilt(Eigen::AngleAxisd(0.05 * std::sin(3.0 * time), Eigen::Vector3d::UnitY()));
    pose.root_rotation = yaw_rotation(yaw) * tilt * c.root_reference().conjugate();
    for (size_t j = 0; j < c.joints().size(); ++j) {
      const Eigen::Vector3d axis = Eigen::Vector3d(std::sin(1.0 + j), std::cos(2.0 * j), 0.5).normalized();
      const Eigen::Quaterniond q(Eigen::AngleAxisd(0.4 * std::sin(2.0 * time + 0.7 * j), axis));
      const int o = c.joints()[j].value_offset;
      pose.joint_values[o] = q.w(), pose.joint_values[o + 1] = q.x(), pose.joint_values[o + 2] = q.y(),
      pose.joint_values[o + 3] = q.z();
    }
    m.frames.push_back(pose);
    p += yaw_rotation(yaw) * Eigen::Vector3d(speed / fps, 0, 0);
    yaw += yaw_rate / fps;
  }
  return m;
}

double max_world_error(const Character& c, const Motion& a, const Motion& b) {
  BodyFrames fa, fb;
  double worst = 0;
  for (size_t t = 0; t < a.frames.size(); ++t) {
    c.forward_kinematics(a.frames[t], fa);
    c.forward_kinematics(b.frames[t], fb);
    for (int j = 0; j < c.num_bodies(); ++j) worst = std::max(worst, (fa.position[j] - fb.position[j]).norm());
  }
  return worst;
}

std::string spec_error(const nlohmann::json& doc) {
  try {
    parse_character_spec(doc, characters_dir());
  } catch (const SpecError& e) {
    return e.what();
  }
  return "";
}

}  // namespace

TEST_CASE("spec: built-in human and half-human load with end-effectors, limbs, feet and measured lengths") {
  const LoadedCharacter h = load_character_by_name("human");
  const LoadedCharacter hh = load_character_by_name("half-human");
  const Character& c = *h.character;
  CHECK(c.name() == "human");
  CHECK(c.num_bodies() == 21);  // 22 BVH joints minus joint_Root above the root body Hips
  CHECK(c.body_names()[0] == "Hips");
  CHECK(c.joints().size() == 20);
  REQUIRE(c.end_effectors().size() == 9);
  const EndEffector& lh = c.end_effectors()[0];
  CHECK(lh.name == "left-hand");
  CHECK(c.body_names()[lh.body] == "Hand_L");
  CHECK(c.body_names()[lh.anchor_body] == "UpperArm_L");
  CHECK(lh.limb_length == doctest::Approx(0.29 + 0.26));  // upper arm + forearm of human.bvh
  CHECK(hh.character->end_effectors()[0].limb_length == doctest::Approx(0.5 * (0.29 + 0.26)));
  CHECK(c.foot_bodies().size() == 4);
  // Leg: Hips -> UpperLeg_L (9, -6, 0) cm -> knee 42 cm -> ankle 41 cm.
  CHECK(c.leg_length() == doctest::Approx(std::hypot(0.09, 0.06) + 0.42 + 0.41));
  // Root above the lowest foot body (the toes, 2 cm above the ground) in the rest pose.
  CHECK(c.standing_root_height() == doctest::Approx(0.97 - 0.02));
  CHECK(hh.character->standing_root_height() == doctest::Approx(0.5 * 0.95));
  CHECK(h.spec.find_limb("both-arms")->size() == 4);
  CHECK(h.contact.height == doctest::Approx(0.15 * c.leg_length()));
  // The rest pose stands upright facing +X: head above the hips, left hand at +Y.
  BodyFrames fr;
  c.forward_kinematics(c.rest_pose(), fr);
  CHECK(fr.position[c.body_index("Head")].z() > fr.position[0].z() + 0.5);
  CHECK(fr.position[c.body_index("Hand_L")].y() > 0.6);
  CHECK(std::fabs(fr.position[c.body_index("Toes_L")].z() - 0.0) < 1e-12);
  CHECK(fr.position[c.body_index("Toes_L")].x() > fr.position[c.body_index("Foot_L")].x());
  // The asset is also embedded in the library.
  CHECK(!read_resolved_text("embedded:skeletons/human.bvh").empty());
  const LoadedCharacter e = load_character("embedded:characters/human.json");
  CHECK(e.character->num_bodies() == 21);
}

TEST_CASE("spec: loading errors name the file and the JSON field") {
  const nlohmann::json good = nlohmann::json::parse(std::ifstream(characters_dir() / "human.json"));
  CHECK(spec_error(good).empty());
  auto with = [&](const std::function<void(nlohmann::json&)>& edit) {
    nlohmann::json d = good;
    edit(d);
    return spec_error(d);
  };
  CHECK(with([](auto& d) { d.erase("name"); }).find("field 'name': missing") != std::string::npos);
  CHECK(with([](auto& d) { d["source"] = {{"bvh", "x.bvh"}, {"mjcf", "y.xml"}}; }).find("field 'source'") != std::string::npos);
  CHECK(with([](auto& d) { d["source"]["units"] = "furlong"; }).find("field 'source.units'") != std::string::npos);
  CHECK(with([](auto& d) { d["source"]["scale"] = -1; }).find("field 'source.scale': expected a positive number") !=
        std::string::npos);
  CHECK(with([](auto& d) { d["source"]["bvh"] = "missing.bvh"; }).find("not found; tried:") != std::string::npos);
  CHECK(with([](auto& d) { d["end_effectors"][1]["limb_lenght"] = 1; }).find("field 'end_effectors[1].limb_lenght': unknown field") !=
        std::string::npos);
  CHECK(with([](auto& d) { d["end_effectors"][2].erase("anchor"); }).find("field 'end_effectors[2].anchor': missing") !=
        std::string::npos);
  CHECK(with([](auto& d) { d["limbs"]["left-arm"][0] = "left-paw"; }).find("field 'limbs.left-arm[0]': no end-effector named 'left-paw'") !=
        std::string::npos);
  CHECK(with([](auto& d) { d["correspondence"] = {{"left-arm", "nothing"}}; }).find("field 'correspondence.left-arm'") !=
        std::string::npos);
  CHECK(with([](auto& d) { d["root_forward"] = {1, 2}; }).find("field 'root_forward': expected an array of 3 numbers") !=
        std::string::npos);
  CHECK(with([](auto& d) { d["conditions"].push_back("root-vel"); }).find("duplicate condition") != std::string::npos);
  // Errors found while building the character: unknown bodies, with the spec file's name.
  const fs::path tmp = fs::temp_directory_path() / "mf_test_bad_spec.json";
  nlohmann::json bad = good;
  bad["source"]["bvh"] = (characters_dir() / "../skeletons/human.bvh").string();
  bad["end_effectors"][3]["body"] = "Elbow_X";
  std::ofstream(tmp) << bad.dump();
  std::string msg;
  try {
    load_character(tmp);
  } catch (const SpecError& e) {
    msg = e.what();
  }
  CHECK(msg.find(tmp.string() + ": field 'end_effectors[3].body'") == 0);
  CHECK(msg.find("'Elbow_X'") != std::string::npos);
  bad = good;
  bad["source"]["bvh"] = (characters_dir() / "../skeletons/human.bvh").string();
  bad["feet"][0] = "Paw";
  std::ofstream(tmp) << bad.dump();
  CHECK_THROWS_WITH_AS(load_character(tmp), doctest::Contains("field 'feet[0]'"), SpecError);
  bad["feet"][0] = "Foot_L";
  bad["root_body"] = "Pelvis";
  std::ofstream(tmp) << bad.dump();
  CHECK_THROWS_WITH_AS(load_character(tmp), doctest::Contains("field 'root_body'"), SpecError);
  std::ofstream(tmp) << "{\"name\": \"x\", ";
  CHECK_THROWS_WITH_AS(load_character(tmp), doctest::Contains("invalid JSON"), SpecError);
  // Found by tests/fuzz/fuzz_spec: a number too large for a double is nlohmann's out_of_range
  // (406), not a parse_error, and escaped the reader as a foreign exception.
  std::ofstream(tmp) << "{\"name\": 1e999}";
  CHECK_THROWS_WITH_AS(load_character(tmp), doctest::Contains((tmp.string() + ": invalid JSON").c_str()), SpecError);
  CHECK_THROWS_WITH_AS(load_character(tmp), doctest::Contains("number overflow parsing '1e999'"), SpecError);
  fs::remove(tmp);
  CHECK_THROWS_WITH_AS(load_character_by_name("no-such-character"), doctest::Contains("built-in: "), SpecError);
  // Paths relative to a search root (as for a models folder).
  SpecSearchPaths roots;
  roots.roots.push_back(fs::path(MF_SOURCE_DIR) / "assets");
  nlohmann::json rel = good;
  rel["source"]["bvh"] = "skeletons/human.bvh";
  CHECK(parse_character_spec(rel, "/nonexistent", roots).resolved_source == fs::path(MF_SOURCE_DIR) / "assets/skeletons/human.bvh");
  CHECK(metres_per_unit_from_name("cmu").value() == doctest::Approx(0.0254 / 0.45));
  CHECK(!metres_per_unit_from_name("furlong"));
}

TEST_CASE("features: layout names every channel once, offsets follow [p r v c]") {
  const LoadedCharacter h = load_character_by_name("human");
  const FeatureLayout L = make_feature_layout(*h.character);
  CHECK(L.dim == 3 * 20 + 6 + 6 * 20 + 5 + 4);
  CHECK(static_cast<int>(L.names.size()) == L.dim);
  CHECK(std::set<std::string>(L.names.begin(), L.names.end()).size() == L.names.size());
  CHECK(L.names[0] == "p.Spine.x");
  CHECK(L.names[L.root_tilt_offset] == "r.root_tilt.0");
  CHECK(L.names[L.joint_offset[0]] == "r.Spine.0");
  CHECK(L.names[L.root_velocity_offset] == "v.vx");
  CHECK(L.names[L.yaw_rate_offset] == "v.yaw_rate");
  CHECK(L.names[L.root_height_offset] == "v.root_height");
  CHECK(L.names[L.contact_offset] == "c.Foot_L");
  CHECK(L.position_index(0, 0) == -1);
  CHECK(L.rotation_offset + L.rotation_count == L.root_velocity_offset);
}

TEST_CASE("features: encode then decode gives back the motion (synthetic turning walk, double)") {
  const LoadedCharacter h = load_character_by_name("human");
  const Character& c = *h.character;
  const Motion m = synthetic_walk(c, 90, 30.0, 1.3, 0.8);
  const TensorD f = encode_motion_double(c, m, h.contact);
  CHECK(f.size(0) == 90);
  const Motion back = decode_motion(c, f, m.fps, trajectory_start(c, m));
  CHECK(max_world_error(c, m, back) < 1e-9);
  const auto world = decode_world_positions(c, f, m.fps, trajectory_start(c, m));
  BodyFrames fr;
  double worst = 0;
  for (size_t t = 0; t < m.frames.size(); ++t) {
    c.forward_kinematics(m.frames[t], fr);
    for (int j = 0; j < c.num_bodies(); ++j) worst = std::max(worst, (world[t][j] - fr.position[j]).norm());
  }
  CHECK(worst < 1e-9);
  // Straight segment facts: heading-frame velocity and yaw rate are what the walk was built with.
  const FeatureLayout L = make_feature_layout(c);
  for (int t = 0; t < 89; ++t) {
    const double* x = f.data() + t * L.dim;
    CHECK(x[L.root_velocity_offset] == doctest::Approx(1.3).epsilon(1e-9));
    CHECK(std::fabs(x[L.root_velocity_offset + 1]) < 1e-9);
    CHECK(x[L.yaw_rate_offset] == doctest::Approx(0.8).epsilon(1e-9));
  }
  // A different start places the decoded trajectory there.
  TrajectoryStart s{2.0, 3.0, 1.0};
  const Motion moved = decode_motion(c, f, m.fps, s);
  CHECK((moved.frames[0].root_position.head<2>() - Eigen::Vector2d(2, 3)).norm() < 1e-12);
  CHECK(heading_yaw(moved.frames[0].root_rotation * c.root_reference()) == doctest::Approx(1.0));
  // Misuse.
  CHECK_THROWS_AS(decode_motion(c, TensorD::zeros(Shape{5, L.dim + 1}), 30.0), ShapeError);
  CHECK_THROWS_AS(encode_motion(c, Motion{}, h.contact), std::invalid_argument);
}

TEST_CASE("features: a real Bandai clip encodes and decodes (float32) to world joint positions within 1 mm") {
  if (!have_shared(kBandaiWalk)) return;
  SpecSearchPaths roots;
  roots.roots.push_back(MF_SHARED_DATA_DIR);
  const LoadedCharacter h = load_character(characters_dir() / "bandai-human.json", roots);
  const Character& sc = *h.character;
  const Motion m = sc.read_motion_file(shared_file(kBandaiWalk));
  const Tensor f = encode_motion(sc, m, h.contact);
  const Motion back = decode_motion(sc, f, m.fps, trajectory_start(sc, m));
  const double err = max_world_error(sc, m, back);
  MESSAGE("Bandai walk, " << m.frames.size() << " frames: max world joint error after float32 encode/decode " << err * 1e3
                          << " mm");
  CHECK(err < 1e-3);
  // Contacts: the walk alternates feet, so each foot is in contact sometimes but not always.
  const FeatureLayout L = make_feature_layout(sc);
  for (int foot = 0; foot < L.contact_count; ++foot) {
    int on = 0;
    for (int64_t t = 0; t < f.size(0); ++t) on += f.data()[t * L.dim + L.contact_offset + foot] > 0.5f;
    INFO(L.names[L.contact_offset + foot]);
    CHECK(on > 10);
    CHECK(on < f.size(0) - 10);
  }
}

TEST_CASE("features: foot contacts follow the height and speed thresholds") {
  const LoadedCharacter h = load_character_by_name("human");
  const Character& c = *h.character;
  // Standing still: every foot body at or below the rest height of the ankle (8 cm) is in contact.
  Motion still = synthetic_walk(c, 3, 30.0, 0.0, 0.0);
  for (auto& p : still.frames) p = c.rest_pose();
  ContactThresholds th{0.1, 0.5};
  const TensorD f = encode_motion_double(c, still, th);
  const FeatureLayout L = make_feature_layout(c);
  for (int k = 0; k < 4; ++k) CHECK(f.data()[L.contact_offset + k] == 1.0);
  // Lifted 20 cm: no contact. Sliding at 1 m/s on the ground: no contact either.
  Motion lifted = still, sliding = still;
  for (auto& p : lifted.frames) p.root_position.z() += 0.2;
  for (size_t t = 0; t < sliding.frames.size(); ++t) sliding.frames[t].root_position.x() += t / 30.0;
  const TensorD fl = encode_motion_double(c, lifted, th), fs_ = encode_motion_double(c, sliding, th);
  for (int k = 0; k < 4; ++k) {
    CHECK(fl.data()[L.contact_offset + k] == 0.0);
    CHECK(fs_.data()[L.contact_offset + k] == 0.0);
  }
}

TEST_CASE("features: normalisation statistics, save/load, normalise/denormalise") {
  const LoadedCharacter h = load_character_by_name("human");
  const Character& c = *h.character;
  // Walks lifted 1 m off the ground: the contact channels stay 0.
  auto lifted = [](Motion m) {
    for (auto& p : m.frames) p.root_position.z() += 1.0;
    return m;
  };
  const Tensor a = encode_motion(c, lifted(synthetic_walk(c, 40, 30.0, 1.0, 0.3)), h.contact);
  const Tensor b = encode_motion(c, lifted(synthetic_walk(c, 25, 30.0, 0.5, -0.6, 1.0)), h.contact);
  const FeatureStats s = compute_feature_stats({a, b});
  const int D = static_cast<int>(a.size(1));
  REQUIRE(static_cast<int>(s.mean.size()) == D);
  // Hand computation for a few channels.
  for (int d : {0, 7, D - 6, D - 5}) {
    double sum = 0, sq = 0;
    for (const Tensor* t : {&a, &b})
      for (int64_t i = 0; i < t->size(0); ++i) sum += t->data()[i * D + d];
    const double mean = sum / 65.0;
    for (const Tensor* t : {&a, &b})
      for (int64_t i = 0; i < t->size(0); ++i) sq += std::pow(t->data()[i * D + d] - mean, 2);
    CHECK(s.mean[d] == doctest::Approx(mean).epsilon(1e-9));
    const double sd = std::sqrt(sq / 65.0);
    CHECK(s.std[d] == doctest::Approx(sd < 1e-3 ? 1.0 : sd).epsilon(1e-9));
  }
  // Constant channels (the contacts here) get std 1: they stay in their units.
  const FeatureLayout L = make_feature_layout(c);
  CHECK(s.std[L.contact_offset] == 1.0);
  const Tensor n = normalize_features(a, s);
  const Tensor back = denormalize_features(n, s);
  CHECK_ALLCLOSE(back, a, 1e-5, 1e-5);
  // Normalised channels of the stats' own data have mean 0.
  double m0 = 0;
  for (int64_t i = 0; i < a.size(0); ++i) m0 += n.data()[i * D + 1];
  for (int64_t i = 0; i < b.size(0); ++i) m0 += normalize_features(b, s).data()[i * D + 1];
  CHECK(std::fabs(m0 / 65.0) < 1e-4);
  const fs::path tmp = fs::temp_directory_path() / "mf_test_stats.json";
  save_feature_stats(s, tmp.string(), &L);
  const FeatureStats r = load_feature_stats(tmp.string());
  CHECK(r.mean == s.mean);
  CHECK(r.std == s.std);
  std::ofstream(tmp) << "{\"format\": \"moreflow-feature-stats\", \"version\": 1, \"mean\": [0, 1], \"std\": [1, 0]}";
  CHECK_THROWS_WITH_AS(load_feature_stats(tmp.string()), doctest::Contains("field 'std'"), std::runtime_error);
  // The JSON number overflow fuzz_spec found in spec files (nlohmann's out_of_range 406).
  std::ofstream(tmp) << "{\"mean\": [1e999]}";
  CHECK_THROWS_WITH_AS(load_feature_stats(tmp.string()), doctest::Contains((tmp.string() + ": invalid JSON").c_str()),
                       std::runtime_error);
  fs::remove(tmp);
  CHECK_THROWS_AS(normalize_features(Tensor::zeros(Shape{3, D + 2}), s), ShapeError);
}

TEST_CASE("features: 32-frame windows with a configurable stride") {
  CHECK(window_starts(100, 32, 8) == std::vector<int>{0, 8, 16, 24, 32, 40, 48, 56, 64});
  CHECK(window_starts(32, 32, 1) == std::vector<int>{0});
  CHECK(window_starts(31, 32, 1).empty());
  CHECK(window_starts(40).size() == 9);
  CHECK_THROWS_AS(window_starts(40, 32, 0), std::invalid_argument);
  Tensor f = Tensor::empty(Shape{50, 3});
  for (int64_t i = 0; i < f.numel(); ++i) f.data()[i] = static_cast<float>(i);
  const Tensor w = extract_windows(f, 32, 9);
  REQUIRE(w.shape() == Shape({3, 32, 3}));
  for (int k = 0; k < 3; ++k)
    for (int t = 0; t < 32; ++t)
      for (int d = 0; d < 3; ++d) CHECK(w.data()[(k * 32 + t) * 3 + d] == f.data()[(9 * k + t) * 3 + d]);
  CHECK(extract_windows(f.narrow0(0, 20), 32, 1).size(0) == 0);
}

namespace {

std::string read_text_file(const fs::path& p) {
  std::ifstream f(p, std::ios::binary);
  return std::string(std::istreambuf_iterator<char>(f), std::istreambuf_iterator<char>());
}

std::string trim(const std::string& s) {
  const size_t a = s.find_first_not_of(" \n");
  const size_t b = s.find_last_not_of(" \n");
  return a == std::string::npos ? "" : s.substr(a, b - a + 1);
}

// Both roots of the shared data: the mocap specs name mocap/..., the robot specs booster_t1/...
SpecSearchPaths shared_roots() {
  SpecSearchPaths roots;
  roots.roots.push_back(MF_SHARED_DATA_DIR);
  roots.roots.push_back(std::string(MF_SHARED_DATA_DIR) + "/models");
  return roots;
}


}  // namespace

TEST_CASE("features: the layouts listed in docs/kinematics.md are those of the shipped characters") {
  const std::string doc = read_text_file(fs::path(MF_SOURCE_DIR) / "docs" / "kinematics.md");
  REQUIRE(!doc.empty());
  const bool shared = fs::exists(std::string(MF_SHARED_DATA_DIR) + "/models") && fs::exists(shared_file(kBandaiWalk));
  if (!shared) MESSAGE("skipped the real-data characters: ../shared/data is absent");
  struct Entry {
    const char* name;
    bool needs_shared;
  };
  for (const Entry e : {Entry{"human", false}, Entry{"half-human", false}, Entry{"small-humanoid", false},
                        Entry{"quadruped-arm", false}, Entry{"bandai-human", true}, Entry{"cmu-human", true},
                        Entry{"cmu-max-human", true}, Entry{"t1", true}, Entry{"spot", true}}) {
    INFO(std::string(e.name));
    const std::string head = std::string("### `") + e.name + "`\n";
    const size_t at = doc.find(head);
    REQUIRE(at != std::string::npos);  // every shipped character has its section
    if (e.needs_shared && !shared) continue;
    const size_t begin = at + head.size();
    const size_t end = doc.find("\n#", begin);
    const std::string section = trim(doc.substr(begin, end == std::string::npos ? std::string::npos : end - begin));
    const LoadedCharacter lc = load_character_by_name(e.name, shared_roots());
    const std::string want = trim(feature_layout_summary(*lc.character, make_feature_layout(*lc.character)));
    CHECK(section == want);
  }
}

TEST_CASE("features: MJCF robots encode and decode (float32) to qpos rows whose FK is within 1 mm") {
  const bool shared = fs::exists(std::string(MF_SHARED_DATA_DIR) + "/models/booster_t1/t1.xml");
  if (!shared) MESSAGE("t1 and spot skipped: ../shared/data/models is absent");
  const fs::path csv = fs::temp_directory_path() / "mf_test_decoded_qpos.csv";
  for (const char* name : {"small-humanoid", "quadruped-arm", "t1", "spot"}) {
    INFO(std::string(name));
    if (!shared && (std::string(name) == "t1" || std::string(name) == "spot")) continue;
    const LoadedCharacter lc = load_character_by_name(name, shared_roots());
    const auto& mc = dynamic_cast<const MjcfCharacter&>(*lc.character);
    const Motion m = test_motions::robot_walk(mc, 60, 30.0);
    const Tensor f = encode_motion(mc, m, lc.contact);
    CHECK(f.size(1) == make_feature_layout(mc).dim);
    const Motion back = decode_motion(mc, f, m.fps, trajectory_start(mc, m));
    // A decoded frame becomes a qpos row; write the rows as CSV, read them back, run FK on them.
    write_motion_qpos_csv(csv.string(), mc, back);
    const QposTrack track = read_qpos_csv(csv.string(), mc.model());
    REQUIRE(track.frames() == static_cast<int>(m.frames.size()));
    CHECK(track.fps == doctest::Approx(30.0).epsilon(1e-9));
    BodyFrames want, got;
    double worst = 0;
    for (int t = 0; t < track.frames(); ++t) {
      mc.forward_kinematics(m.frames[t], want);
      mc.forward_kinematics_qpos(track.row(t), got);
      for (int b = 0; b < mc.num_bodies(); ++b) worst = std::max(worst, (want.position[b] - got.position[b]).norm());
    }
    MESSAGE(std::string(name) << ": max world body error after float32 encode/decode -> qpos CSV -> FK " << worst * 1e3 << " mm");
    CHECK(worst < 1e-3);
    CHECK(worst > 0.0);  // float32 rounding is there: the check compares two different computations
  }
  fs::remove(csv);
}

TEST_CASE("features: decoding clamps limited hinge joints into their range, values inside unchanged") {
  const LoadedCharacter lc = load_character_by_name("small-humanoid");
  const Character& mc = *lc.character;
  const Motion m = test_motions::robot_walk(mc, 8, 30.0);
  TensorD f = encode_motion_double(mc, m, lc.contact);
  const FeatureLayout L = make_feature_layout(mc);
  int limited = -1;
  for (size_t j = 0; j < mc.joints().size(); ++j)
    if (mc.joints()[j].kind == JointKind::Hinge && mc.joints()[j].limited) { limited = static_cast<int>(j); break; }
  REQUIRE(limited >= 0);
  const JointInfo& ji = mc.joints()[limited];
  const int col = L.joint_offset[limited];
  f.data()[0 * L.dim + col] = ji.upper + 0.5;  // a decoder overshooting both ways
  f.data()[1 * L.dim + col] = ji.lower - 0.5;
  const Motion back = decode_motion(mc, f, m.fps, trajectory_start(mc, m));
  CHECK(back.frames[0].joint_values[ji.value_offset] == ji.upper);
  CHECK(back.frames[1].joint_values[ji.value_offset] == ji.lower);
  for (int t = 2; t < 8; ++t) CHECK(back.frames[t].joint_values[ji.value_offset] == doctest::Approx(m.frames[t].joint_values[ji.value_offset]).epsilon(1e-9));
}

TEST_CASE("features: a CMU clip (120 fps, CMU units inferred) resamples to 30 fps and encodes and decodes within 1 mm") {
  if (!have_shared(kCmuWalk)) return;
  const LoadedCharacter h = load_character_by_name("cmu-human", shared_roots());
  const auto& sc = dynamic_cast<const SkeletonCharacter&>(*h.character);
  CHECK(sc.metres_per_unit() == kCmuMetresPerUnit);
  const Bvh clip = read_bvh(shared_file(kCmuWalk));
  CHECK(infer_bvh_metres_per_unit(clip) == kCmuMetresPerUnit);  // the same without the spec's "units"
  const Motion m120 = sc.motion_from_bvh(clip);
  CHECK(m120.fps == doctest::Approx(120.0).epsilon(1e-4));
  const Motion m = resample_motion(sc, m120);
  CHECK(m.fps == 30.0);
  CHECK(std::fabs(m.duration() - m120.duration()) < 1.0 / 30.0);
  // A human in metres: pelvis about a metre above the feet, legs 0.8-1 m.
  CHECK(sc.standing_root_height() > 0.8);
  CHECK(sc.standing_root_height() < 1.1);
  CHECK(sc.leg_length() > 0.75);
  CHECK(sc.leg_length() < 1.05);
  const Tensor f = encode_motion(sc, m, h.contact);
  const Motion back = decode_motion(sc, f, m.fps, trajectory_start(sc, m));
  const double err = max_world_error(sc, m, back);
  MESSAGE("CMU walk at 30 fps, " << m.frames.size() << " frames: max world joint error " << err * 1e3 << " mm");
  CHECK(err < 1e-3);
  // Subject 01 of the same conversion names its finger joints differently: refused, naming the joint.
  const char* other = "mocap/cmu_mb/locomotion/01_01.bvh";
  if (fs::exists(shared_file(other)))
    CHECK_THROWS_WITH_AS(sc.motion_from_bvh(read_bvh(shared_file(other))), doctest::Contains("'LFingers'"),
                         std::invalid_argument);
}
