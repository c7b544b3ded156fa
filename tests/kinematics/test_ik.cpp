// IK retargeting (kinematics/ik/ik.h): the pieces (box QP, point Jacobian), the known-answer case
// (human -> half-human), the robot guarantees (joint limits, ground, stance feet, self-contacts,
// jitter, no NaN for unreachable targets), the quadruped's two limb mappings, spec errors, and a
// real Bandai clip -> t1 (skipped without ../shared/data).
#include <doctest/doctest.h>

#include <algorithm>
#include <cmath>
#include <filesystem>
#include <random>
#include <string>
#include <vector>

#include "kinematics/formats/bvh.h"
#include "kinematics/ik/ik.h"
#include "kinematics/character/mjcf_character.h"
#include "kinematics/character/skeleton_character.h"
#include "kinematics/synth/synth.h"

using namespace mf::kin;
namespace fs = std::filesystem;

namespace {

const LoadedCharacter& human() {
  static const LoadedCharacter h = load_character_by_name("human");
  return h;
}
const SkeletonCharacter& human_skeleton() { return dynamic_cast<const SkeletonCharacter&>(*human().character); }

Motion synth_clip(const char* kind, SynthWalking walking = SynthWalking::Random, uint64_t seed = 7, double seconds = 3.0) {
  return synthesize_motion(human_skeleton(), draw_synth_params(parse_synth_kind(kind), walking, seed, seconds, 30.0));
}

// Every limited hinge/slide qpos of every frame is inside its range (no tolerance).
int64_t count_limit_violations(const MjcfModel& model, const IkResult& r) {
  int64_t bad = 0;
  for (int t = 0; t < r.report.frames; ++t) {
    const double* q = r.qpos.data() + static_cast<size_t>(t) * r.nq;
    for (const MjcfJoint& j : model.joints())
      if (j.limited && (j.type == MjcfJointType::Hinge || j.type == MjcfJointType::Slide))
        bad += q[j.qpos_adr] < j.lower || q[j.qpos_adr] > j.upper;
  }
  return bad;
}

bool all_finite(const std::vector<double>& v) {
  return std::all_of(v.begin(), v.end(), [](double x) { return std::isfinite(x); });
}

fs::path shared_data() { return fs::path(MF_SHARED_DATA_DIR); }

}  // namespace

// --- pieces ---

TEST_CASE("ik: box QP solution satisfies the KKT conditions") {
  // Random SPD H = A A^T + 0.1 I, g, boxes straddling 0; KKT: free x_i has (Hx - g)_i = 0, at
  // lo the gradient (Hx - g)_i >= 0, at hi <= 0 (tolerance 1e-9).
  std::mt19937 rng(3);
  std::uniform_real_distribution<double> u(-1, 1);
  for (int n : {1, 3, 7, 12, 29}) {
    std::vector<double> A(n * n), H(n * n), g(n), lo(n), hi(n), x(n), work(n * n + 4 * n);
    std::vector<int> state(n);
    for (double& a : A) a = u(rng);
    for (int i = 0; i < n; ++i)
      for (int j = 0; j < n; ++j) {
        double s = i == j ? 0.1 : 0.0;
        for (int k = 0; k < n; ++k) s += A[i * n + k] * A[j * n + k];
        H[i * n + j] = s;
      }
    for (int i = 0; i < n; ++i) {
      g[i] = 3 * u(rng);
      lo[i] = -0.3 * std::fabs(u(rng));
      hi[i] = 0.3 * std::fabs(u(rng));
    }
    const int solves = ik_box_qp(n, H.data(), g.data(), lo.data(), hi.data(), x.data(), work.data(), state.data());
    REQUIRE(solves > 0);
    double worst = 0;
    for (int i = 0; i < n; ++i) {
      double r = -g[i];
      for (int j = 0; j < n; ++j) r += H[i * n + j] * x[j];
      CHECK(x[i] >= lo[i]);
      CHECK(x[i] <= hi[i]);
      if (x[i] > lo[i] + 1e-12 && x[i] < hi[i] - 1e-12) worst = std::max(worst, std::fabs(r));
      else if (x[i] <= lo[i] + 1e-12) worst = std::max(worst, -r);
      else worst = std::max(worst, r);
    }
    INFO("n = " << n);
    CHECK(worst < 1e-9);
    // A not positive definite matrix is refused without touching x beyond zeroing it.
    std::vector<double> neg(n * n, 0.0);
    for (int i = 0; i < n; ++i) neg[i * n + i] = -1;
    CHECK(ik_box_qp(n, neg.data(), g.data(), lo.data(), hi.data(), x.data(), work.data(), state.data()) == -1);
    CHECK(std::all_of(x.begin(), x.end(), [](double v) { return v == 0; }));
  }
}

TEST_CASE("ik: point Jacobian matches central differences (double)") {
  // d p / d qvel for a point fixed on a body, by integrating qpos along each dof (eps 1e-6,
  // central; tolerance 1e-6 absolute on O(1) entries). Also agrees with MuJoCo's mj_jacBody.
  const LoadedCharacter robot = load_character_by_name("small-humanoid");
  const auto& mc = dynamic_cast<const MjcfCharacter&>(*robot.character);
  const MjcfModel& model = mc.model();
  const int nq = model.nq(), nv = model.nv();
  MjcfData data(model);
  std::vector<double> q0(model.keyframe_qpos(model.keyframe_id("home")), model.keyframe_qpos(model.keyframe_id("home")) + nq);
  std::mt19937 rng(5);
  std::uniform_real_distribution<double> u(-0.3, 0.3);
  std::vector<double> dq(nv);
  for (double& v : dq) v = u(rng);
  mjcf_integrate(model, q0.data(), dq.data(), 1.0);
  mjcf_clamp_to_limits(model, q0.data());
  for (const char* name : {"left_hand", "right_foot", "head"}) {
    const int b = model.body_id(name);
    REQUIRE(b > 0);
    std::copy(q0.begin(), q0.end(), data.qpos());
    mjcf_kinematics(model, data);
    const Eigen::Vector3d p = mjcf_body_position(model, data, b);
    const Eigen::Quaterniond R = mjcf_body_rotation(model, data, b);
    const Eigen::Vector3d local(0.03, -0.02, 0.05);  // body frame
    const Eigen::Vector3d point = p + R * local;
    std::vector<double> jacp(3 * nv), jacr(3 * nv), mjp(3 * nv), mjr(3 * nv);
    ik_point_jacobian(model, data, b, point, jacp.data(), jacr.data());
    mjcf_jacobian_body(model, data, b, mjp.data(), mjr.data());
    for (int k = 0; k < 3 * nv; ++k) CHECK(jacr[k] == doctest::Approx(mjr[k]).epsilon(1e-9));
    const double eps = 1e-6;
    double worst = 0;
    for (int c = 0; c < nv; ++c) {
      std::vector<double> e(nv, 0.0);
      Eigen::Vector3d side[2];
      for (int s = 0; s < 2; ++s) {
        std::vector<double> q = q0;
        e[c] = s == 0 ? eps : -eps;
        mjcf_integrate(model, q.data(), e.data(), 1.0);
        std::copy(q.begin(), q.end(), data.qpos());
        mjcf_kinematics(model, data);
        side[s] = mjcf_body_position(model, data, b) + mjcf_body_rotation(model, data, b) * local;
      }
      const Eigen::Vector3d fd = (side[0] - side[1]) / (2 * eps);
      for (int r = 0; r < 3; ++r) worst = std::max(worst, std::fabs(fd[r] - jacp[r * nv + c]));
    }
    INFO("body " << name);
    CHECK(worst < 1e-6);
  }
}

// --- the known answer ---

TEST_CASE("ik: human to half-human copies joint rotations and halves the root translation") {
  const LoadedCharacter half = load_character_by_name("half-human");
  IkRetargeter r(human(), half);
  CHECK_FALSE(r.target_is_mjcf());
  CHECK(r.config().root.scale == doctest::Approx(0.5).epsilon(1e-9));
  for (const char* kind : {"walk", "turn", "wave-both", "jump"}) {
    const Motion m = synth_clip(kind, SynthWalking::Walk, 4);
    const IkResult res = r.retarget(m);
    REQUIRE(res.motion.frames.size() == m.frames.size());
    double worst_rot = 0, worst_root = 0;
    for (size_t t = 0; t < m.frames.size(); ++t) {
      const Pose& a = m.frames[t];
      const Pose& b = res.motion.frames[t];
      REQUIRE(a.joint_values.size() == b.joint_values.size());
      for (size_t k = 0; k < a.joint_values.size(); ++k)
        worst_rot = std::max(worst_rot, std::fabs(a.joint_values[k] - b.joint_values[k]));
      worst_rot = std::max(worst_rot, a.root_rotation.angularDistance(b.root_rotation));
      worst_root = std::max(worst_root, (0.5 * a.root_position - b.root_position).norm());
    }
    INFO(std::string(kind));
    CHECK(worst_rot < 1e-3);
    CHECK(worst_root < 1e-3);
    // The half-size body tracks its targets exactly: hands relative to shoulders and feet.
    CHECK(res.report.ee_error_max < 1e-3);
  }
}

// --- robot guarantees ---

TEST_CASE("ik: small-humanoid keeps limits, ground, stance feet and smoothness on synthetic clips") {
  const LoadedCharacter robot = load_character_by_name("small-humanoid");
  const MjcfModel& model = dynamic_cast<const MjcfCharacter&>(*robot.character).model();
  IkRetargeter r(human(), robot);
  REQUIRE(r.target_is_mjcf());
  for (const char* kind : {"walk", "run", "side-step", "crouch-walk", "wave-left", "reach", "jump"}) {
    const Motion m = synth_clip(kind);
    const IkResult res = r.retarget(m);
    const IkReport& rep = res.report;
    INFO(std::string(kind) << ": ee mean " << rep.ee_error_mean << " p95 " << rep.ee_error_p95 << " stance gap " << rep.max_stance_gap
              << " min z " << rep.min_lowest_z << " jitter " << rep.jitter_ratio << " penetration " << rep.max_penetration);
    REQUIRE(rep.frames == static_cast<int>(m.frames.size()));
    CHECK(all_finite(res.qpos));
    CHECK(rep.nonfinite_steps == 0);
    CHECK(rep.limit_violations == 0);
    CHECK(count_limit_violations(model, res) == 0);
    // Bounds measured on these clips with margin (docs/datasets.md has the real-data figures).
    CHECK(rep.ee_error_p95 < 0.08);
    CHECK(rep.min_lowest_z > -1e-6);         // nothing below the ground
    if (rep.stance_frames > 0) CHECK(rep.max_stance_gap < 0.01);  // a stance foot touches it (1 cm)
    CHECK(rep.jitter_ratio < 1.5);           // no jitter beyond the scaled source's own
    CHECK(rep.max_penetration < 0.01);
  }
}

TEST_CASE("ik: retargeting is deterministic and warm starts do not leak between clips") {
  const LoadedCharacter robot = load_character_by_name("small-humanoid");
  const Motion walk = synth_clip("walk"), wave = synth_clip("wave-both");
  IkRetargeter a(human(), robot), b(human(), robot);
  const IkResult first = a.retarget(walk);
  a.retarget(wave);  // a clip in between must not change the next result
  const IkResult again = a.retarget(walk);
  const IkResult fresh = b.retarget(walk);
  CHECK(first.qpos == again.qpos);
  CHECK(first.qpos == fresh.qpos);
  // Warm start: later frames converge in the few iterations they get (same error level as a
  // solve with many iterations per frame).
  IkConfig many = make_ik_config(human(), robot);
  many.options.iterations = 30;
  many.options.step_tolerance = 0;
  IkRetargeter slow(human(), robot, many);
  const IkResult ref = slow.retarget(walk);
  INFO("default " << first.report.ee_error_mean << " vs 30 iterations " << ref.report.ee_error_mean);
  CHECK(first.report.ee_error_mean < 1.25 * ref.report.ee_error_mean + 2e-3);
}

TEST_CASE("ik: self-contacts are detected and pushed apart (shared data)") {
  // A deep bow makes T1's arms and head meet its legs. With the collision task the output
  // has fewer penetrating frames than without it. (The synthetic clips on the small humanoid
  // have no self-contact at all, before or after.)
  const fs::path root = shared_data();
  const fs::path bow = root / "mocap/bandai_namco/actions/dataset-1_bow_active_001.bvh";
  if (!fs::exists(bow) || !fs::exists(root / "models/booster_t1/t1.xml")) {
    MESSAGE("skipped: " << root.string() << " (shared data) is absent");
    return;
  }
  const SpecSearchPaths roots{{root, root / "models"}};
  const LoadedCharacter bandai = load_character_by_name("bandai-human", roots);
  const LoadedCharacter t1 = load_character_by_name("t1", roots);
  const Motion m = bandai.character->read_motion_file(bow.string());
  IkConfig on = make_ik_config(bandai, t1);
  IkConfig off = on;
  off.options.self_collision = false;
  const IkResult without = IkRetargeter(bandai, t1, off).retarget(m);
  const IkResult with = IkRetargeter(bandai, t1, on).retarget(m);
  INFO("penetrating frames without " << without.report.frames_with_penetration << " (depth "
                                     << without.report.max_penetration << "), with " << with.report.frames_with_penetration
                                     << " (depth " << with.report.max_penetration << ")");
  REQUIRE(without.report.frames_with_penetration > 0);  // the case really collides
  CHECK(with.report.frames_with_penetration_before > 0);
  CHECK(with.report.frames_with_penetration < without.report.frames_with_penetration);
  // A round that would deepen the deepest penetration is undone, so it never gets deeper
  // (measured: 71 -> 58 frames, deepest 3.3 cm either way: mesh-mesh contact normals).
  CHECK(with.report.max_penetration <= without.report.max_penetration + 1e-4);
}

TEST_CASE("ik: unreachable targets give finite output within limits") {
  // Every anchor task asks for 10x the human's reach, and the root flies 3 m up and back.
  const LoadedCharacter robot = load_character_by_name("small-humanoid");
  const MjcfModel& model = dynamic_cast<const MjcfCharacter&>(*robot.character).model();
  IkConfig cfg = make_ik_config(human(), robot);
  for (IkPointTask& t : cfg.points)
    if (t.frame == IkPointFrame::Anchor) t.scale *= 10;
  Motion m = synth_clip("wave-both", SynthWalking::Stand);
  for (size_t t = 0; t < m.frames.size(); ++t) m.frames[t].root_position.z() += 3.0 * std::sin(M_PI * t / m.frames.size());
  const IkResult res = IkRetargeter(human(), robot, cfg).retarget(m);
  CHECK(all_finite(res.qpos));
  CHECK(res.report.nonfinite_steps == 0);
  CHECK(count_limit_violations(model, res) == 0);
  CHECK(std::isfinite(res.report.ee_error_mean));
  CHECK(res.report.ee_error_mean > 0.1);  // it really was out of reach
  // Misuse: an empty clip or poses of the wrong size are refused by name.
  Motion empty;
  CHECK_THROWS_WITH_AS(IkRetargeter(human(), robot).retarget(empty), doctest::Contains("no frames"), std::invalid_argument);
  Motion bad = synth_clip("walk");
  bad.frames[2].joint_values.pop_back();
  CHECK_THROWS_WITH_AS(IkRetargeter(human(), robot).retarget(bad), doctest::Contains("frame 2"), std::invalid_argument);
}

TEST_CASE("ik: the quadruped maps hands to the gripper or to the front feet, as its spec says") {
  for (const char* spec : {"quadruped-arm", "quadruped-arm-front-feet"}) {
    const LoadedCharacter robot = load_character_by_name(spec);
    const MjcfModel& model = dynamic_cast<const MjcfCharacter&>(*robot.character).model();
    const IkConfig cfg = make_ik_config(human(), robot);
    const Character& T = *robot.character;
    const Character& S = *human().character;
    auto has_task = [&](const std::string& target_body, const std::string& source_body) {
      for (const IkPointTask& t : cfg.points)
        if (T.body_names()[t.target_body] == target_body && S.body_names()[t.source_body] == source_body) return true;
      return false;
    };
    const bool gripper = std::string(spec) == "quadruped-arm";
    INFO(std::string(spec));
    if (gripper) {
      CHECK(has_task("arm_tool", "Hand_R"));
      CHECK(has_task("front_left_foot", "Foot_L"));  // diagonal pairing
      CHECK(has_task("rear_right_foot", "Foot_L"));
    } else {
      CHECK(has_task("front_left_foot", "Hand_L"));
      CHECK(has_task("front_right_foot", "Hand_R"));
      CHECK(has_task("rear_left_foot", "Foot_L"));
    }
    CHECK(cfg.root.upright);
    // A hand waved above the head is out of a front leg's reach, so the front-feet mapping is
    // checked on motions that keep the hands low.
    const std::vector<const char*> kinds =
        gripper ? std::vector<const char*>{"walk", "wave-right", "punch"} : std::vector<const char*>{"walk", "punch", "clap"};
    for (const char* kind : kinds) {
      const IkResult res = IkRetargeter(human(), robot, cfg).retarget(synth_clip(kind));
      INFO(std::string(kind) << ": ee mean " << res.report.ee_error_mean << " p95 " << res.report.ee_error_p95);
      CHECK(all_finite(res.qpos));
      CHECK(count_limit_violations(model, res) == 0);
      CHECK(res.report.ee_error_p95 < 0.12);
      CHECK(res.report.min_lowest_z > -1e-6);
    }
  }
}

TEST_CASE("ik: spec weights are read and bad ik fields name the field") {
  const fs::path dir = fs::path(MF_SOURCE_DIR) / "assets" / "characters";
  nlohmann::json doc = nlohmann::json::parse(read_resolved_text(dir / "small-humanoid.json"));
  doc["ik"]["root"] = {{"position_weight", 7.5}, {"tilt_weight", 0.25}};
  doc["ik"]["options"] = {{"iterations", 6}, {"posture_weight", 0.01}};
  {
    const LoadedCharacter robot = load_character(parse_character_spec(doc, dir));
    const IkConfig cfg = make_ik_config(human(), robot);
    CHECK(cfg.root.position_weight == 7.5);
    CHECK(cfg.root.tilt_weight == 0.25);
    CHECK(cfg.options.iterations == 6);
    CHECK(cfg.options.posture_weight == 0.01);
    CHECK(cfg.orientations.size() == 2);
    CHECK(cfg.orientations[1].weight == 0.5);
  }
  auto message = [&](const nlohmann::json& ik) {
    nlohmann::json d = doc;
    d["ik"] = ik;
    try {
      const LoadedCharacter robot = load_character(parse_character_spec(d, dir));
      make_ik_config(human(), robot);
    } catch (const SpecError& e) {
      return std::string(e.what());
    }
    return std::string("no error");
  };
  CHECK(message({{"tasks", {{{"target", "no_such_body"}, {"source", "left-hand"}}}}}).find("ik.tasks[0].target") !=
        std::string::npos);
  CHECK(message({{"tasks", {{{"target", "left-hand"}, {"source", "Hand_X"}}}}}).find("ik.tasks[0].source") !=
        std::string::npos);
  CHECK(message({{"options", {{"iterations", 0}}}}).find("ik.options.iterations") != std::string::npos);
  CHECK(message({{"options", {{"speed", 1}}}}).find("ik.options.speed") != std::string::npos);
  CHECK(message({{"rest_keyframe", "nope"}}).find("ik.rest_keyframe") != std::string::npos);
}

TEST_CASE("ik: a source spec's body_aliases name its own body for a human body name") {
  // The small humanoid's torso task reads the source body "Chest"; a source skeleton that calls
  // it something else maps the name with "body_aliases" (the CMU specs: Chest -> Spine1).
  const fs::path dir = fs::path(MF_SOURCE_DIR) / "assets" / "characters";
  nlohmann::json robot_doc = nlohmann::json::parse(read_resolved_text(dir / "small-humanoid.json"));
  robot_doc["ik"]["orientations"][0]["source"] = "UpperTorso";  // a name the human skeleton lacks
  const LoadedCharacter robot = load_character(parse_character_spec(robot_doc, dir));
  nlohmann::json human_doc = nlohmann::json::parse(read_resolved_text(dir / "human.json"));
  std::string message = "no error";
  try {
    make_ik_config(load_character(parse_character_spec(human_doc, dir)), robot);
  } catch (const SpecError& e) {
    message = e.what();
  }
  CHECK(message.find("ik.orientations[0].source") != std::string::npos);
  CHECK(message.find("body_aliases") != std::string::npos);
  human_doc["body_aliases"] = {{"UpperTorso", "Chest"}};
  const LoadedCharacter aliased = load_character(parse_character_spec(human_doc, dir));
  const IkConfig cfg = make_ik_config(aliased, robot);
  REQUIRE(cfg.orientations.size() == 2);
  CHECK(cfg.orientations[0].source_body == aliased.character->body_index("Chest"));
  CHECK(cfg.orientations[0].source_body >= 0);
}

// --- real data ---

TEST_CASE("ik: the reference pose of the Bandai skeleton is a T-pose like the human's (shared data)") {
  // Its zero pose is a straight line; the reference pose puts its bones along the built-in
  // human's T-pose directions, standing on z = 0. The human keeps its own rest.
  const Pose hr = ik_reference_pose(human());
  const Pose h0 = human().character->rest_pose();
  CHECK(hr.joint_values == h0.joint_values);
  CHECK(hr.root_position == h0.root_position);
  const fs::path root = shared_data();
  if (!fs::exists(root / "mocap/bandai_namco/locomotion/dataset-1_walk_normal_001.bvh")) {
    MESSAGE("skipped: " << root.string() << " (shared data) is absent");
    return;
  }
  const LoadedCharacter bandai = load_character_by_name("bandai-human", SpecSearchPaths{{root}});
  const Character& b = *bandai.character;
  const Character& h = *human().character;
  BodyFrames fb, fh;
  b.forward_kinematics(ik_reference_pose(bandai), fb);
  h.forward_kinematics(h0, fh);
  // Bones from a body with one child follow the template exactly; the hips -> thigh and
  // chest -> shoulder offsets are a best fit (Kabsch over siblings whose proportions differ
  // from the human's: measured 15 and 12 degrees).
  std::vector<int> kids(b.num_bodies(), 0);
  for (int k = 1; k < b.num_bodies(); ++k) ++kids[b.body_parent()[k]];
  double worst_chain = 0, worst_fit = 0, lowest = 1e9;
  int bones = 0;
  for (int k = 1; k < b.num_bodies(); ++k) {
    const int hk = h.body_index(b.body_names()[k]);
    const int p = b.body_parent()[k];
    if (hk < 0 || h.body_names()[h.body_parent()[hk]] != b.body_names()[p]) continue;
    const Eigen::Vector3d db = fb.position[k] - fb.position[p], dh = fh.position[hk] - fh.position[h.body_parent()[hk]];
    if (db.norm() < 1e-6 || dh.norm() < 1e-6) continue;
    const double angle = std::acos(std::clamp(db.normalized().dot(dh.normalized()), -1.0, 1.0)) * 180 / M_PI;
    INFO(b.body_names()[k] << ": " << angle << " degrees");
    if (kids[p] == 1) worst_chain = std::max(worst_chain, angle);
    else worst_fit = std::max(worst_fit, angle);
    ++bones;
  }
  CHECK(bones >= 18);
  CHECK(worst_chain < 1.0);
  CHECK(worst_fit < 20.0);
  for (int f : b.foot_bodies()) lowest = std::min(lowest, fb.position[f].z());
  CHECK(std::fabs(lowest) < 1e-9);
  // Its zero pose really is far from it (so the test would catch a fallback to rest_pose()).
  b.forward_kinematics(b.rest_pose(), fb);
  CHECK(std::fabs(fb.position[b.body_index("Foot_L")].z() - fb.position[b.body_index("Head")].z()) < 0.5);
}

TEST_CASE("ik: a real Bandai walk and bow to t1 (shared data)") {
  const fs::path root = shared_data();
  const fs::path walk = root / "mocap/bandai_namco/locomotion/dataset-1_walk_normal_001.bvh";
  if (!fs::exists(walk) || !fs::exists(root / "models/booster_t1/t1.xml")) {
    MESSAGE("skipped: " << root.string() << " (shared data) is absent");
    return;
  }
  const SpecSearchPaths roots{{root, root / "models"}};
  const LoadedCharacter bandai = load_character_by_name("bandai-human", roots);
  const LoadedCharacter t1 = load_character_by_name("t1", roots);
  const MjcfModel& model = dynamic_cast<const MjcfCharacter&>(*t1.character).model();
  IkRetargeter r(bandai, t1);
  for (const fs::path& clip : {walk, root / "mocap/bandai_namco/actions/dataset-1_bow_active_001.bvh"}) {
    Motion m = bandai.character->read_motion_file(clip.string());
    if (m.frames.size() > 150) m.frames.resize(150);  // keep the test short
    const IkResult res = r.retarget(m);
    const IkReport& rep = res.report;
    INFO(clip.filename().string() << ": ee mean " << rep.ee_error_mean << " p95 " << rep.ee_error_p95 << " hits "
                                  << rep.limit_hits << "/" << rep.joint_frames << " gap " << rep.max_stance_gap);
    CHECK(all_finite(res.qpos));
    CHECK(count_limit_violations(model, res) == 0);
    // Stated bound: mean below 4 cm and p95 below 12 cm (hands relative to shoulders, feet in
    // the world, after scaling to T1's size; measured 1.3 / 4.8 cm on the walk, 2.9 / 7.9 cm on
    // the bow, whose trunk flexion T1 cannot follow fully).
    CHECK(rep.ee_error_mean < 0.04);
    CHECK(rep.ee_error_p95 < 0.12);
    CHECK(rep.min_lowest_z > -1e-6);
    if (rep.stance_frames > 0) CHECK(rep.max_stance_gap < 0.01);
  }
}

// The Ground tasks' offset yaw (issue #22): the foot's own heading only where it is planted; in
// swing the root's heading plus the foot-root difference interpolated the short way round.
TEST_CASE("ik: ground offset yaw follows the planted foot and interpolates through the swing") {
  const double pi = 3.14159265358979323846, deg = pi / 180;
  // one point task (P = 1), 7 frames: stance at 0-1 and 5-6, swing at 2-4 where the foot's own
  // heading is garbage (a toe-off: the forward axis near vertical)
  const std::vector<uint8_t> stance = {1, 1, 0, 0, 0, 1, 1};
  const std::vector<double> root = {0, 0, 0.1, 0.2, 0.3, 0.4, 0.4};
  const std::vector<double> foot = {170 * deg, 170 * deg, 1.0, -2.0, 3.0, 0.4 - 170 * deg, 0.4 - 170 * deg};
  const std::vector<double> y = ground_offset_yaws(foot, root, stance, 0, 1);
  REQUIRE(y.size() == 7);
  CHECK(y[0] == foot[0]);
  CHECK(y[6] == foot[6]);
  // d goes from +170 deg (frame 1) to -170 deg (frame 5) through 180 deg, not through 0:
  // +175, +180, +185 deg at frames 2, 3, 4
  for (int t = 2; t <= 4; ++t) {
    const double d = (170 + 5.0 * (t - 1)) * deg;
    CHECK(std::fabs(std::remainder(y[t] - (root[t] + d), 2 * pi)) < 1e-12);
  }
  // held before the first and after the last stance frame; the root's heading with no stance
  const std::vector<uint8_t> late = {0, 0, 1, 0};
  const std::vector<double> r4 = {0.5, 0.6, 0.7, 0.8}, f4 = {9, 9, 1.0, 9};
  const std::vector<double> y4 = ground_offset_yaws(f4, r4, late, 0, 1);
  CHECK(y4[0] == doctest::Approx(0.5 + (1.0 - 0.7)));
  CHECK(y4[3] == doctest::Approx(0.8 + (1.0 - 0.7)));
  const std::vector<double> none = ground_offset_yaws(f4, r4, {0, 0, 0, 0}, 0, 1);
  CHECK(none == r4);
}

// The ground rule on stance frames (issue #22): Spot's diagonal pairs hand the ground over every
// step, and the landing pair reaches the ground a frame or two before its source foot's stance
// flag rises. Putting the lowest stance foot on z = 0 then ran extra "stance round" steps on just
// those frames to lift the landing foot, and the vertical shift of the whole robot jumped by
// 2 cm (a jerk spike on every body). With the lowest foot on z = 0 the shift changes by less
// than 1 cm from one stance frame to the next on a walk (measured 5.2 mm; 20.9 mm with the old
// rule, ik.options.ground_from_lowest_foot = false).
TEST_CASE("ik: Spot's ground shift is continuous where the diagonal pairs hand over the ground (shared data)") {
  const fs::path root = shared_data();
  const fs::path walk = root / "mocap/bandai_namco/locomotion/dataset-2_walk_normal_001.bvh";
  if (!fs::exists(walk) || !fs::exists(root / "models/boston_dynamics_spot/spot_arm.xml")) {
    MESSAGE("skipped: " << root.string() << " (shared data) is absent");
    return;
  }
  const SpecSearchPaths roots{{root, root / "models"}};
  const LoadedCharacter bandai = load_character_by_name("bandai-human", roots);
  const LoadedCharacter spot = load_character_by_name("spot", roots);
  const IkConfig cfg = make_ik_config(bandai, spot);
  CHECK(cfg.options.ground_from_lowest_foot);
  const Motion m = bandai.character->read_motion_file(walk.string());
  const IkTargets tg = make_ik_targets(*bandai.character, cfg, m);
  const IkResult res = IkRetargeter(bandai, spot, cfg).retarget(m);
  const int rq = dynamic_cast<const MjcfCharacter&>(*spot.character).pose_map().root_qpos;
  REQUIRE(rq >= 0);
  const int P = static_cast<int>(cfg.points.size());
  auto in_stance = [&](int t) {
    for (int i = 0; i < P; ++i)
      if (cfg.points[i].frame == IkPointFrame::Ground && tg.stance[static_cast<size_t>(t) * P + i]) return true;
    return false;
  };
  // shift(t) = output root height - root target height: the ground rule's vertical shift
  auto shift = [&](int t) { return res.qpos[static_cast<size_t>(t) * res.nq + rq + 2] - tg.root_position[t].z(); };
  double worst = 0;
  int handovers = 0;
  for (int t = 0; t + 1 < tg.frames; ++t) {
    if (!in_stance(t) || !in_stance(t + 1)) continue;
    worst = std::max(worst, std::fabs(shift(t + 1) - shift(t)));
    for (int i = 0; i < P; ++i) handovers += tg.stance[static_cast<size_t>(t) * P + i] != tg.stance[static_cast<size_t>(t + 1) * P + i];
  }
  INFO("largest change of the ground shift between stance frames: " << worst << " m");
  CHECK(handovers > 10);  // the clip does exercise the hand-over
  CHECK(worst < 0.01);
  CHECK(res.report.min_lowest_z > -1e-6);
  CHECK(res.report.max_stance_gap < 0.03);  // a lifting stance foot may float (measured 1.3 cm)
}
