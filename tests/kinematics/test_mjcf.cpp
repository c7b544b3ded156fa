// The MJCF half of kinematics: the MuJoCo 2.2.2 rewrite (mjcf_rewrite.h), the model wrapper
// (mjcf_model.h: joints, limits, qpos <-> Pose, FK, Jacobians, self-contacts), MjcfCharacter and
// its spec factory (mjcf_character.h), qpos CSV (qpos_csv.h) and the embedded assets.
// Real Menagerie models come from MF_SHARED_DATA_DIR/models; those cases skip with a message
// when the folder is absent. Small hand-written models live in tests/kinematics/data/mjcf/.
#include <doctest/doctest.h>

#include <cmath>
#include <filesystem>
#include <fstream>
#include <set>
#include <sstream>
#include <thread>

#include "core/rng.h"
#include "kinematics/formats/embedded_assets.h"
#include "kinematics/character/mjcf_character.h"
#include "kinematics/character/mjcf_model.h"
#include "kinematics/formats/mjcf_rewrite.h"
#include "kinematics/character/qpos_csv.h"
#include "kinematics/character/spec.h"

namespace {

using namespace mf::kin;
namespace fs = std::filesystem;

const std::string kData = std::string(MF_SOURCE_DIR) + "/tests/kinematics/data/mjcf/";
const std::string kModels = std::string(MF_SHARED_DATA_DIR) + "/models/";
const std::string kT1 = kModels + "booster_t1/t1.xml";
const std::string kSpotArm = kModels + "boston_dynamics_spot/spot_arm.xml";

bool present(const std::string& path) {
  if (fs::exists(path)) return true;
  MESSAGE("skipped: " << path << " not found (../shared/data is absent)");
  return false;
}

MjcfLoadOptions quiet() {
  MjcfLoadOptions o;
  o.print_warnings = false;
  return o;
}
MjcfLoadOptions into(std::ostream& sink) {
  MjcfLoadOptions o;
  o.print_warnings = true;
  o.warnings = &sink;
  return o;
}

std::string read_text(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  std::stringstream ss;
  ss << in.rdbuf();
  return ss.str();
}

template <class F>
std::string error_of(F&& f) {
  try {
    f();
  } catch (const std::exception& e) {
    return e.what();
  }
  return "";
}

int count_occurrences(const std::string& text, const std::string& what) {
  int n = 0;
  for (size_t p = text.find(what); p != std::string::npos; p = text.find(what, p + 1)) ++n;
  return n;
}

std::vector<std::string> lines_of(const std::string& text) {
  std::vector<std::string> out;
  std::istringstream in(text);
  for (std::string l; std::getline(in, l);)
    if (!l.empty()) out.push_back(l);
  return out;
}

const MjcfRewriteNote* find_note(const std::vector<MjcfRewriteNote>& notes, const std::string& kind) {
  for (const auto& n : notes)
    if (n.kind == kind) return &n;
  return nullptr;
}

// Every kind once, one printed line per kind, each naming the file.
void check_one_line_per_kind(const MjcfModel& m, const std::string& printed) {
  std::set<std::string> kinds;
  for (const auto& n : m.rewrite_notes()) CHECK_MESSAGE(kinds.insert(n.kind).second, "kind twice: " << n.kind);
  const auto lines = lines_of(printed);
  CHECK(lines.size() == m.rewrite_notes().size());
  for (size_t i = 0; i < lines.size() && i < m.rewrite_notes().size(); ++i) {
    CHECK(lines[i] == m.rewrite_notes()[i].message);
    CHECK(lines[i].rfind("moreflow: " + m.label() + ": ", 0) == 0);
  }
}

// A pose with every limited joint uniformly inside its limits (others in [-1, 1]), balls and
// the root rotation random unit quaternions.
Pose random_pose(const Character& c, uint64_t seed) {
  mf::Rng rng(seed);
  Pose p;
  p.root_position = Eigen::Vector3d(rng.uniform_double() - 0.5, rng.uniform_double() - 0.5, 0.5 + rng.uniform_double());
  auto unit_quat = [&] {
    Eigen::Quaterniond q(rng.uniform_double() - 0.5, rng.uniform_double() - 0.5, rng.uniform_double() - 0.5,
                         rng.uniform_double() - 0.5);
    return q.normalized();
  };
  p.root_rotation = unit_quat();
  p.joint_values.assign(c.num_joint_values(), 0.0);
  for (const JointInfo& j : c.joints()) {
    if (j.kind == JointKind::Ball) {
      const Eigen::Quaterniond q = unit_quat();
      p.joint_values[j.value_offset + 0] = q.w();
      p.joint_values[j.value_offset + 1] = q.x();
      p.joint_values[j.value_offset + 2] = q.y();
      p.joint_values[j.value_offset + 3] = q.z();
    } else {
      const double lo = j.limited ? j.lower : -1.0, hi = j.limited ? j.upper : 1.0;
      p.joint_values[j.value_offset] = lo + (hi - lo) * rng.uniform_double();
    }
  }
  return p;
}

Eigen::Matrix3d Rz(double a) { return Eigen::AngleAxisd(a, Eigen::Vector3d::UnitZ()).toRotationMatrix(); }
Eigen::Matrix3d Ry(double a) { return Eigen::AngleAxisd(a, Eigen::Vector3d::UnitY()).toRotationMatrix(); }

}  // namespace

// ------------------------------------------------------------------------------------------------
// The real Menagerie models.

TEST_CASE("mjcf: the real Booster T1 loads: free joint + 23 hinges, one warning line per kind") {
  if (!present(kT1)) return;
  std::ostringstream printed;
  const MjcfModel m = MjcfModel::load_file(kT1, into(printed));
  CHECK(m.count_joints(MjcfJointType::Free) == 1);
  CHECK(m.count_joints(MjcfJointType::Hinge) == 23);
  CHECK(m.joints().size() == 24);
  CHECK(m.nq() == 7 + 23);
  check_one_line_per_kind(m, printed.str());
  // What t1.xml is known to need (mjcf_rewrite.h): these kinds, and nothing about meshes.
  for (const char* kind : {"attribute:inheritrange", "attribute:kv", "attribute:actuatorfrcrange",
                           "integrator:implicitfast", "keyframe-whitespace"})
    CHECK_MESSAGE(find_note(m.rewrite_notes(), kind), "missing note " << kind);
  CHECK(find_note(m.rewrite_notes(), "missing-mesh-geoms") == nullptr);
  CHECK(find_note(m.rewrite_notes(), "attribute:actuatorfrcrange")->count == count_occurrences(read_text(kT1), "actuatorfrcrange="));
  // Limits are read from the model: every hinge of T1 is limited; two ranges as in the file.
  for (const MjcfJoint& j : m.joints())
    if (j.type == MjcfJointType::Hinge) {
      CHECK(j.limited);
      CHECK(j.lower < j.upper);
    }
  const MjcfJoint& knee = m.joints()[m.joint_id("Left_Knee_Pitch")];
  CHECK(knee.lower == doctest::Approx(0.0));
  CHECK(knee.upper == doctest::Approx(2.34));
  const MjcfJoint& elbow = m.joints()[m.joint_id("Right_Elbow_Yaw")];
  CHECK(elbow.lower == doctest::Approx(0.0));
  CHECK(elbow.upper == doctest::Approx(2.44));
  // The home keyframe survived (its qpos had trailing whitespace).
  CHECK(m.keyframe_id("home") >= 0);
}

TEST_CASE("mjcf: the real Spot with arm loads: free joint + 12 leg hinges + 7 arm joints") {
  if (!present(kSpotArm)) return;
  std::ostringstream printed;
  const MjcfModel m = MjcfModel::load_file(kSpotArm, into(printed));
  CHECK(m.count_joints(MjcfJointType::Free) == 1);
  int leg = 0, arm = 0;
  for (const MjcfJoint& j : m.joints()) {
    if (j.type != MjcfJointType::Hinge) continue;
    if (j.name.rfind("arm_", 0) == 0)
      ++arm;
    else
      ++leg;
  }
  CHECK(leg == 12);
  CHECK(arm == 7);
  CHECK(m.joints().size() == 1 + 12 + 7);
  check_one_line_per_kind(m, printed.str());
  // Spot's visual meshes are not in ../shared/data: their geoms were removed, the rest kept.
  const MjcfRewriteNote* geoms = find_note(m.rewrite_notes(), "missing-mesh-geoms");
  REQUIRE(geoms != nullptr);
  CHECK(geoms->count > 0);
  CHECK(geoms->message.find("geoms whose mesh file is missing") != std::string::npos);
  const std::string text = read_text(kSpotArm);
  const std::string worldbody = text.substr(text.find("<worldbody>"));  // defaults hold <geom> too
  CHECK(m.ngeom() + geoms->count == count_occurrences(worldbody, "<geom "));
  CHECK(find_note(m.rewrite_notes(), "autolimits"));  // spot_arm.xml relies on it
  CHECK(find_note(m.rewrite_notes(), "attribute:ellipsoidinertia"));
  for (const MjcfJoint& j : m.joints())
    if (j.type == MjcfJointType::Hinge) CHECK_MESSAGE(j.limited, j.name << " lost its limits");
  const MjcfJoint& kn = m.joints()[m.joint_id("fl_kn")];
  CHECK(kn.lower == doctest::Approx(-2.7929));
  CHECK(kn.upper == doctest::Approx(-0.254402));
}

TEST_CASE("mjcf: the rewrite is idempotent and an <include> (T1's scene.xml) is inlined") {
  if (!present(kT1)) return;
  const MjcfRewrite once = rewrite_mjcf_file(kT1);
  const MjcfRewrite twice = rewrite_mjcf_text(once.xml, "again.xml", "");
  CHECK(twice.notes.empty());
  CHECK(twice.xml == once.xml);
  const std::string scene = kModels + "booster_t1/scene.xml";
  if (!present(scene)) return;
  const MjcfModel a = MjcfModel::load_file(kT1, quiet());
  const MjcfModel s = MjcfModel::load_file(scene, quiet());
  CHECK(s.nq() == a.nq());
  CHECK(s.joints().size() == a.joints().size());
  CHECK(s.ngeom() == a.ngeom() + 1);  // the scene's floor
}

// ------------------------------------------------------------------------------------------------
// The rewrite on small hand-written files.

TEST_CASE("mjcf: attributes newer than MuJoCo 2.2.2 are dropped, one note per kind with counts") {
  std::ostringstream printed;
  const MjcfModel m = MjcfModel::load_file(kData + "newer_mujoco.xml", into(printed));
  check_one_line_per_kind(m, printed.str());
  const auto& notes = m.rewrite_notes();
  struct Expect {
    const char* kind;
    int count;
  };
  for (const Expect& e : {Expect{"attribute:ls_iterations", 1}, Expect{"attribute:eulerdamp", 1},
                          Expect{"attribute:ellipsoidinertia", 1}, Expect{"attribute:actuatorfrcrange", 2},
                          Expect{"attribute:kv", 2}, Expect{"attribute:inheritrange", 1}, Expect{"attribute:dampratio", 1},
                          Expect{"integrator:implicitfast", 1}, Expect{"keyframe-whitespace", 2}, Expect{"autolimits", 2}}) {
    const MjcfRewriteNote* n = find_note(notes, e.kind);
    REQUIRE_MESSAGE(n, "missing note " << e.kind);
    CHECK_MESSAGE(n->count == e.count, e.kind);
  }
  CHECK(notes.size() == 10);
  // Ranges became limits; the keyframe is usable.
  CHECK(m.joints()[m.joint_id("shoulder")].limited);
  CHECK(m.joints()[m.joint_id("elbow")].upper == doctest::Approx(2.0));
  REQUIRE(m.keyframe_id("home") >= 0);
  CHECK(m.keyframe_qpos(m.keyframe_id("home"))[8] == doctest::Approx(1.0));
}

TEST_CASE("mjcf: limited= from a default class is honoured (no autolimits note)") {
  const std::string xml = R"(<mujoco>
    <default><joint limited="true"/></default>
    <worldbody><body><joint name="h" type="hinge" range="-0.5 0.5"/><geom size="0.1"/></body></worldbody>
  </mujoco>)";
  const MjcfModel m = MjcfModel::load_text(xml, "default_limited.xml", "", quiet());
  CHECK(m.rewrite_notes().empty());
  CHECK(m.joints()[0].limited);
}

TEST_CASE("mjcf: meshdir is resolved relative to the file and geoms of missing meshes are removed") {
  std::ostringstream printed;
  const MjcfModel m = MjcfModel::load_file(kData + "mesh_and_missing.xml", into(printed));
  check_one_line_per_kind(m, printed.str());
  const MjcfRewriteNote* assets = find_note(m.rewrite_notes(), "missing-mesh");
  const MjcfRewriteNote* geoms = find_note(m.rewrite_notes(), "missing-mesh-geoms");
  const MjcfRewriteNote* inertial = find_note(m.rewrite_notes(), "massless-body");
  REQUIRE(assets);
  REQUIRE(geoms);
  REQUIRE(inertial);
  CHECK(assets->count == 2);
  CHECK(geoms->count == 2);  // one names its mesh, one gets it from its class
  CHECK(inertial->count == 1);
  REQUIRE(find_note(m.rewrite_notes(), "missing-mesh-default"));
  CHECK(find_note(m.rewrite_notes(), "missing-mesh-default")->count == 1);
  CHECK(m.ngeom() == 1);
  CHECK(m.geom_name(0) == "cube");
  // The mesh that exists was read: its lowest point is 0.1 below the body (cube of side 0.2).
  MjcfData d(m);
  std::copy(m.qpos0(), m.qpos0() + m.nq(), d.qpos());
  mjcf_kinematics(m, d);
  CHECK(mjcf_geom_lowest_z(m, d, 0) == doctest::Approx(0.9).epsilon(1e-9));
}

TEST_CASE("mjcf: MuJoCo's rejection is passed on with the file name and the original line") {
  const std::string e1 = error_of([] { MjcfModel::load_file(kData + "rejected_joint_type.xml", quiet()); });
  CHECK(e1.find("rejected_joint_type.xml") != std::string::npos);
  CHECK(e1.find("hinj") != std::string::npos);               // MuJoCo's own text
  CHECK(e1.find("rejected the model") != std::string::npos);
  CHECK(e1.find("line 5 of rejected_joint_type.xml") != std::string::npos);  // the <joint> line in the file
  // An unknown attribute on a kinematic element is not silently dropped: MuJoCo says what it is.
  const std::string e2 = error_of([] { MjcfModel::load_file(kData + "unknown_kinematic_attribute.xml", quiet()); });
  CHECK(e2.find("frobnicate") != std::string::npos);
  CHECK(e2.find("line 6 of unknown_kinematic_attribute.xml") != std::string::npos);
  // Inside an included file the line refers to that file.
  const std::string e3 = error_of([] { MjcfModel::load_file(kData + "include_bad_main.xml", quiet()); });
  CHECK(e3.find("frobnicate") != std::string::npos);
  CHECK(e3.find("line 6 of include_bad_part.xml") != std::string::npos);
}

TEST_CASE("mjcf: bad files give errors naming the file (syntax, missing file, include cycle)") {
  const std::string syntax = error_of([] { rewrite_mjcf_file(kData + "malformed.xml"); });
  CHECK(syntax.find("malformed.xml line") != std::string::npos);
  CHECK(syntax.find("XML syntax error") != std::string::npos);
  const std::string missing = error_of([] { MjcfModel::load_file(kData + "no_such_file.xml"); });
  CHECK(missing.find("no_such_file.xml") != std::string::npos);
  CHECK(missing.find("not found") != std::string::npos);
  const std::string cycle = error_of([] { rewrite_mjcf_file(kData + "include_cycle_a.xml"); });
  CHECK(cycle.find("cycle") != std::string::npos);
  CHECK(cycle.find("include_cycle_") != std::string::npos);
  const std::string no_root = error_of([] { rewrite_mjcf_text("<robot/>", "urdf.xml", ""); });
  CHECK(no_root.find("urdf.xml") != std::string::npos);
  CHECK(no_root.find("<mujoco>") != std::string::npos);
}

TEST_CASE("mjcf: includes resolve relative to the including file") {
  const MjcfModel m = MjcfModel::load_file(kData + "include_main.xml", quiet());
  CHECK(m.joint_id("swing") >= 0);
  CHECK(m.geom_id("floor") >= 0);
  CHECK(m.joints()[m.joint_id("swing")].limited);  // the part's compiler autolimits applied
}

TEST_CASE("mjcf: extra sites are added to named bodies and unknown bodies are refused") {
  MjcfLoadOptions o = quiet();
  MjcfExtraSite s;
  s.name = "tip2";
  s.body = "link2";
  s.pos[0] = 0.3;
  o.extra_sites.push_back(s);
  const MjcfModel m = MjcfModel::load_file(kData + "tiny_chain.xml", o);
  REQUIRE(m.site_id("tip2") >= 0);
  CHECK(m.site_body(m.site_id("tip2")) == m.body_id("link2"));
  o.extra_sites[0].body = "no_such_body";
  const std::string e = error_of([&] { MjcfModel::load_file(kData + "tiny_chain.xml", o); });
  CHECK(e.find("no_such_body") != std::string::npos);
  o.extra_sites[0] = s;
  o.extra_sites[0].name = "tip";  // already a site of the model
  CHECK(error_of([&] { MjcfModel::load_file(kData + "tiny_chain.xml", o); }).find("already has a site") != std::string::npos);
}

// ------------------------------------------------------------------------------------------------
// Kinematics on the tiny chain.

TEST_CASE("mjcf: joints and limits of the tiny chain") {
  const MjcfModel m = MjcfModel::load_file(kData + "tiny_chain.xml", quiet());
  REQUIRE(m.joints().size() == 5);
  const auto& J = m.joints();
  CHECK(J[0].type == MjcfJointType::Free);
  CHECK(J[1].type == MjcfJointType::Hinge);
  CHECK(J[2].type == MjcfJointType::Hinge);
  CHECK(J[3].type == MjcfJointType::Ball);
  CHECK(J[4].type == MjcfJointType::Slide);
  CHECK((J[1].limited && J[1].lower == -1.5 && J[1].upper == 1.5));
  CHECK((J[2].limited && J[2].lower == -2.0 && J[2].upper == 0.5));
  CHECK((J[3].limited && J[3].upper == 1.2));
  CHECK((J[4].limited && J[4].lower == -0.1 && J[4].upper == 0.25));
  CHECK(J[1].axis.isApprox(Eigen::Vector3d::UnitZ()));
  CHECK(J[4].axis.isApprox(Eigen::Vector3d::UnitX()));
  CHECK(m.nq() == 7 + 1 + 1 + 4 + 1);
  CHECK(m.nv() == 6 + 1 + 1 + 3 + 1);
  // Clamping touches limited hinge/slide entries only.
  std::vector<double> q(m.qpos0(), m.qpos0() + m.nq());
  q[7] = 3.0;
  q[8] = -5.0;
  q[13] = 1.0;
  mjcf_clamp_to_limits(m, q.data());
  CHECK(q[7] == 1.5);
  CHECK(q[8] == -2.0);
  CHECK(q[13] == 0.25);
}

TEST_CASE("mjcf: forward kinematics of a known pose matches the hand computation") {
  MjcfCharacterOptions opt;
  const auto c = load_mjcf_character(kData + "tiny_chain.xml", opt, {}, {}, quiet());
  REQUIRE(c->num_joint_values() == 7);
  REQUIRE(c->num_bodies() == 5);
  const double a = 0.7, b = -0.4, s = 0.12;
  const Eigen::Quaterniond qb(Eigen::AngleAxisd(0.5, Eigen::Vector3d(1, 2, -1).normalized()));
  Pose pose;
  pose.root_position = Eigen::Vector3d(0.3, -0.2, 1.1);
  pose.root_rotation = Eigen::Quaterniond(Eigen::AngleAxisd(0.9, Eigen::Vector3d(0.2, -1, 0.4).normalized()));
  pose.joint_values = {a, b, qb.w(), qb.x(), qb.y(), qb.z(), s};
  // By hand: p_child = p_parent + R_parent * offset; hinge/ball rotations after the body frame.
  const Eigen::Matrix3d R0 = pose.root_rotation.toRotationMatrix();
  const Eigen::Vector3d p0 = pose.root_position;
  const Eigen::Vector3d p1 = p0 + R0 * Eigen::Vector3d(0.5, 0, 0);
  const Eigen::Matrix3d R1 = R0 * Rz(a);
  const Eigen::Vector3d p2 = p1 + R1 * Eigen::Vector3d(0.4, 0, 0);
  const Eigen::Matrix3d R2 = R1 * Ry(b);
  const Eigen::Vector3d p3 = p2 + R2 * Eigen::Vector3d(0.3, 0, 0);
  const Eigen::Matrix3d R3 = R2 * qb.toRotationMatrix();
  const Eigen::Vector3d p4 = p3 + R3 * (Eigen::Vector3d(0, 0, 0.2) + s * Eigen::Vector3d::UnitX());
  const Eigen::Vector3d tip = p4 + R3 * Eigen::Vector3d(0.1, 0, 0);

  BodyFrames fr;
  c->forward_kinematics(pose, fr);
  const Eigen::Vector3d expect_p[5] = {p0, p1, p2, p3, p4};
  const Eigen::Matrix3d expect_R[5] = {R0, R1, R2, R3, R3};
  for (int i = 0; i < 5; ++i) {
    CHECK_MESSAGE((fr.position[i] - expect_p[i]).norm() < 1e-12, "body " << c->body_names()[i]);
    CHECK_MESSAGE((fr.rotation[i].toRotationMatrix() - expect_R[i]).norm() < 1e-12, "body " << c->body_names()[i]);
  }
  MjcfData d(c->model());
  c->pose_to_qpos(pose, d.qpos());
  mjcf_kinematics(c->model(), d);
  CHECK((mjcf_site_position(c->model(), d, c->model().site_id("tip")) - tip).norm() < 1e-12);
  CHECK((mjcf_site_rotation(c->model(), d, c->model().site_id("tip")) - R3).norm() < 1e-12);
}

TEST_CASE("mjcf: qpos <-> Pose round trip is exact (tiny chain, small humanoid, quadruped)") {
  for (const char* which : {"tiny", "small-humanoid", "quadruped-arm"}) {
    const std::string src = std::string(which) == "tiny" ? kData + "tiny_chain.xml" : std::string(which);
    const auto c = load_mjcf_character(src, {}, {}, {}, quiet());
    const int nq = c->model().nq();
    for (uint64_t seed = 1; seed <= 5; ++seed) {
      const Pose p = random_pose(*c, seed);
      std::vector<double> q(nq);
      c->pose_to_qpos(p, q.data());
      const Pose back = c->qpos_to_pose(q.data());
      CHECK(back.root_position == p.root_position);
      CHECK(back.root_rotation.coeffs() == p.root_rotation.coeffs());
      CHECK(back.joint_values == p.joint_values);
      std::vector<double> q2(nq);
      c->pose_to_qpos(back, q2.data());
      CHECK(q2 == q);
    }
    // Wrong sizes are refused with a clear message.
    Pose bad = c->rest_pose();
    bad.joint_values.pop_back();
    std::vector<double> q(nq);
    const std::string e = error_of([&] { c->pose_to_qpos(bad, q.data()); });
    CHECK(e.find("pose_to_qpos: expected " + std::to_string(c->num_joint_values()) + " joint values") != std::string::npos);
  }
}

// Central differences of FK along each dof (qpos moved with mj_integratePos, so quaternions
// stay unit) against mj_jacBody / mj_jacSite. eps 1e-6; tolerance 1e-6 absolute (the
// truncation error is O(eps^2) and rounding O(1e-16/eps)).
static void check_jacobians_by_finite_differences(const MjcfCharacter& c, const Pose& pose, const std::string& what) {
  const MjcfModel& m = c.model();
  const int nv = m.nv(), nq = m.nq();
  const double eps = 1e-6, tol = 1e-6;
  MjcfData d(m), dp(m), dm(m);
  c.pose_to_qpos(pose, d.qpos());
  mjcf_kinematics(m, d);
  std::vector<double> jacp(3 * nv), jacr(3 * nv), dq(nv, 0.0);
  double worst = 0;
  for (int b = 0; b < c.num_bodies(); ++b) {
    c.jacobian(d, b, jacp.data(), jacr.data());
    for (int k = 0; k < nv; ++k) {
      std::copy(d.qpos(), d.qpos() + nq, dp.qpos());
      std::copy(d.qpos(), d.qpos() + nq, dm.qpos());
      dq.assign(nv, 0.0);
      dq[k] = 1.0;
      mjcf_integrate(m, dp.qpos(), dq.data(), eps);
      mjcf_integrate(m, dm.qpos(), dq.data(), -eps);
      mjcf_kinematics(m, dp);
      mjcf_kinematics(m, dm);
      const Eigen::Vector3d dpos = (c.position(dp, b) - c.position(dm, b)) / (2 * eps);
      Eigen::Matrix3d Rp, Rm;
      if (c.mujoco_site(b) < 0) {
        Rp = mjcf_body_rotation(m, dp, c.mujoco_body(b)).toRotationMatrix();
        Rm = mjcf_body_rotation(m, dm, c.mujoco_body(b)).toRotationMatrix();
      } else {
        Rp = mjcf_site_rotation(m, dp, c.mujoco_site(b));
        Rm = mjcf_site_rotation(m, dm, c.mujoco_site(b));
      }
      const Eigen::AngleAxisd aa(Rp * Rm.transpose());  // world-frame rotation over 2 eps
      const Eigen::Vector3d drot = aa.axis() * aa.angle() / (2 * eps);
      for (int r = 0; r < 3; ++r) {
        worst = std::max(worst, std::fabs(jacp[r * nv + k] - dpos[r]));
        worst = std::max(worst, std::fabs(jacr[r * nv + k] - drot[r]));
      }
    }
  }
  CHECK_MESSAGE(worst < tol, what << ": worst |analytic - numeric| = " << worst);
}

TEST_CASE("mjcf: Jacobians (mj_jacBody / mj_jacSite) agree with finite differences of FK") {
  {
    MjcfCharacterOptions opt;
    opt.sites = {"tip"};
    const auto c = load_mjcf_character(kData + "tiny_chain.xml", opt, {}, {}, quiet());
    for (uint64_t seed = 11; seed <= 13; ++seed) check_jacobians_by_finite_differences(*c, random_pose(*c, seed), "tiny chain");
  }
  {
    MjcfCharacterOptions opt;
    opt.sites = {"left_hand_site", "right_foot_site", "head_site"};
    const auto c = load_mjcf_character("small-humanoid", opt, {}, {}, quiet());
    check_jacobians_by_finite_differences(*c, random_pose(*c, 21), "small humanoid");
  }
  {
    MjcfCharacterOptions opt;
    opt.sites = {"gripper_site"};
    const auto c = load_mjcf_character("quadruped-arm", opt, {}, {}, quiet());
    check_jacobians_by_finite_differences(*c, random_pose(*c, 31), "quadruped with arm");
  }
}

TEST_CASE("mjcf: self-contacts: penetration found, world contacts and excluded pairs left out") {
  // Two arms on one base, spheres of radius 0.08 at 0.3 m, 0.2 m apart at zero; a floor that
  // touches the base; an excluded pair (base/arm_b) that always overlaps.
  const std::string xml = R"(<mujoco>
    <compiler autolimits="true"/>
    <worldbody>
      <geom name="floor" type="plane" size="2 2 0.1"/>
      <body name="base" pos="0 0 0.05">
        <freejoint/>
        <geom name="base" type="box" size="0.05 0.05 0.05"/>
        <body name="arm_a" pos="0 0.1 0">
          <joint name="a" type="hinge" axis="0 0 1"/>
          <geom name="ball_a" type="sphere" size="0.08" pos="0.3 0 0"/>
        </body>
        <body name="arm_b" pos="0 -0.1 0">
          <joint name="b" type="hinge" axis="0 0 1"/>
          <geom name="ball_b" type="sphere" size="0.08" pos="0.3 0 0"/>
          <geom name="stub_b" type="box" size="0.03 0.08 0.03" pos="0 0.05 0"/>
        </body>
      </body>
    </worldbody>
    <contact><exclude body1="base" body2="arm_b"/></contact>
  </mujoco>)";
  const MjcfModel m = MjcfModel::load_text(xml, "two_arms.xml", "", quiet());
  MjcfData d(m);
  std::vector<MjcfContact> contacts;
  std::copy(m.qpos0(), m.qpos0() + m.nq(), d.qpos());
  mjcf_kinematics(m, d);
  CHECK(mjcf_self_contacts(m, d, contacts) == 0);  // base touches the floor: not a self-contact
  // Swing arm a toward arm b: centres at (0.3 cos t, 0.1 + 0.3 sin t) and (0.3, -0.1).
  const double t = -0.5;
  d.qpos()[7] = t;
  mjcf_kinematics(m, d);
  REQUIRE(mjcf_self_contacts(m, d, contacts) == 1);
  const Eigen::Vector3d ca(0.3 * std::cos(t), 0.1 + 0.3 * std::sin(t), 0.05), cb(0.3, -0.1, 0.05);
  const double expected = (ca - cb).norm() - 0.16;
  REQUIRE(expected < 0);
  CHECK(contacts[0].distance == doctest::Approx(expected).epsilon(1e-9));
  std::set<std::string> names = {m.geom_name(contacts[0].geom1), m.geom_name(contacts[0].geom2)};
  CHECK(names == std::set<std::string>{"ball_a", "ball_b"});
}

TEST_CASE("mjcf: FK from two threads on one character is bit-identical to serial FK") {
  const auto c = load_mjcf_character("small-humanoid", {}, {}, {}, quiet());
  std::vector<Pose> poses;
  for (uint64_t s = 0; s < 64; ++s) poses.push_back(random_pose(*c, 100 + s));
  std::vector<BodyFrames> serial(poses.size()), threaded(poses.size());
  for (size_t i = 0; i < poses.size(); ++i) c->forward_kinematics(poses[i], serial[i]);
  auto work = [&](size_t begin) {
    for (size_t i = begin; i < poses.size(); i += 2) c->forward_kinematics(poses[i], threaded[i]);
  };
  std::thread t0(work, 0), t1(work, 1);
  t0.join();
  t1.join();
  for (size_t i = 0; i < poses.size(); ++i)
    for (int b = 0; b < c->num_bodies(); ++b) {
      CHECK(serial[i].position[b] == threaded[i].position[b]);
      CHECK(serial[i].rotation[b].coeffs() == threaded[i].rotation[b].coeffs());
    }
}

// ------------------------------------------------------------------------------------------------
// The embedded robots.

TEST_CASE("mjcf: the embedded small humanoid: free + 23 hinges, no rewrite needed, stands on z = 0") {
  const MjcfModel m = load_mjcf_model("small-humanoid", quiet());
  CHECK(m.rewrite_notes().empty());
  CHECK(m.count_joints(MjcfJointType::Free) == 1);
  CHECK(m.count_joints(MjcfJointType::Hinge) == 23);
  CHECK(m.joints().size() == 24);
  // Joint layout: head 2, waist 1, arms 4 per side, legs 6 per side.
  int head = 0, waist = 0, left_arm = 0, right_arm = 0, left_leg = 0, right_leg = 0;
  for (const MjcfJoint& j : m.joints()) {
    const std::string& n = j.name;
    if (j.type == MjcfJointType::Free) continue;
    CHECK_MESSAGE(j.limited, n);
    CHECK_MESSAGE((j.lower <= 0 && 0 <= j.upper), n << ": zero must be inside the range");
    if (n.rfind("head_", 0) == 0) ++head;
    else if (n == "waist_yaw") ++waist;
    else if (n.rfind("left_shoulder", 0) == 0 || n == "left_elbow") ++left_arm;
    else if (n.rfind("right_shoulder", 0) == 0 || n == "right_elbow") ++right_arm;
    else if (n.rfind("left_", 0) == 0) ++left_leg;
    else if (n.rfind("right_", 0) == 0) ++right_leg;
  }
  CHECK(head == 2);
  CHECK(waist == 1);
  CHECK(left_arm == 4);
  CHECK(right_arm == 4);
  CHECK(left_leg == 6);
  CHECK(right_leg == 6);

  const auto c = load_mjcf_character("small-humanoid", {}, {}, {"left_foot", "right_foot"}, quiet());
  MjcfData d(c->model());
  c->pose_to_qpos(c->rest_pose(), d.qpos());
  mjcf_kinematics(c->model(), d);
  CHECK(std::fabs(mjcf_lowest_z(c->model(), d, c->mujoco_body(0))) < 1e-12);  // soles on the ground
  const Eigen::Vector3d head_site = mjcf_site_position(c->model(), d, c->model().site_id("head_site"));
  CHECK(head_site.z() + 0.08 == doctest::Approx(1.2).epsilon(0.03));  // ~1.2 m tall
  std::vector<MjcfContact> contacts;
  CHECK(mjcf_self_contacts(c->model(), d, contacts) == 0);
  const int home = c->model().keyframe_id("home");
  REQUIRE(home >= 0);
  std::copy(c->model().keyframe_qpos(home), c->model().keyframe_qpos(home) + c->model().nq(), d.qpos());
  mjcf_kinematics(c->model(), d);
  CHECK(mjcf_self_contacts(c->model(), d, contacts) == 0);
  CHECK(std::fabs(mjcf_lowest_z(c->model(), d, c->mujoco_body(0))) < 0.005);  // home stands on the ground too
  for (const MjcfJoint& j : c->model().joints())
    if (j.limited && j.type == MjcfJointType::Hinge) {
      const double v = c->model().keyframe_qpos(home)[j.qpos_adr];
      CHECK_MESSAGE((j.lower <= v && v <= j.upper), j.name << " outside its range in 'home'");
    }
}

TEST_CASE("mjcf: the embedded quadruped with arm: free + 12 leg hinges + 7 arm joints") {
  const MjcfModel m = load_mjcf_model("quadruped-arm", quiet());
  CHECK(m.rewrite_notes().empty());
  int leg = 0, arm = 0;
  for (const MjcfJoint& j : m.joints()) {
    if (j.type != MjcfJointType::Hinge) continue;
    CHECK_MESSAGE((j.limited && j.lower <= 0 && 0 <= j.upper), j.name);
    (j.name.rfind("arm_", 0) == 0 ? arm : leg) += 1;
  }
  CHECK(m.count_joints(MjcfJointType::Free) == 1);
  CHECK(leg == 12);
  CHECK(arm == 7);
  const auto c = load_mjcf_character("quadruped-arm", {}, {}, {}, quiet());
  MjcfData d(m);
  std::vector<MjcfContact> contacts;
  for (const char* key : {"", "home"}) {
    if (*key) {
      const int k = m.keyframe_id(key);
      REQUIRE(k >= 0);
      std::copy(m.keyframe_qpos(k), m.keyframe_qpos(k) + m.nq(), d.qpos());
    } else {
      c->pose_to_qpos(c->rest_pose(), d.qpos());
    }
    mjcf_kinematics(m, d);
    CHECK_MESSAGE(mjcf_self_contacts(m, d, contacts) == 0, "pose '" << key << "'");
    CHECK_MESSAGE(std::fabs(mjcf_lowest_z(m, d, 1)) < 0.005, "pose '" << key << "' stands on the ground");
  }
}

TEST_CASE("mjcf: embedded assets match the files in assets/ and unknown names are refused") {
  for (const char* name : {"models/small_humanoid.xml", "models/quadruped_arm.xml", "characters/t1.json",
                           "characters/spot.json", "characters/small-humanoid.json", "characters/quadruped-arm.json"}) {
    const std::string on_disk = std::string(MF_SOURCE_DIR) + "/assets/" + name;
    REQUIRE_MESSAGE(fs::exists(on_disk), on_disk);
    CHECK_MESSAGE(embedded_asset(name) == read_text(on_disk), name);
    CHECK(embedded_asset(std::string("assets/") + name) == embedded_asset(name));
  }
  CHECK(embedded_asset("models/nothing.xml").empty());
  const auto names = embedded_asset_names();
  CHECK(std::is_sorted(names.begin(), names.end()));
  const std::string e = error_of([] { load_mjcf_model("no-such-robot", quiet()); });
  CHECK(e.find("no-such-robot") != std::string::npos);
  CHECK(e.find("small-humanoid") != std::string::npos);
  // The embedded copy loads the same model as the file.
  const MjcfModel a = load_mjcf_model("embedded:models/quadruped_arm.xml", quiet());
  const MjcfModel b = MjcfModel::load_file(std::string(MF_SOURCE_DIR) + "/assets/models/quadruped_arm.xml", quiet());
  CHECK(a.nq() == b.nq());
  CHECK(a.ngeom() == b.ngeom());
  CHECK(a.label() == "quadruped_arm.xml (embedded)");
}

// ------------------------------------------------------------------------------------------------
// qpos CSV.

TEST_CASE("mjcf: qpos CSV round trip is exact and the header names the joints") {
  const auto c = load_mjcf_character("small-humanoid", {}, {}, {}, quiet());
  Motion motion;
  motion.fps = 30;
  for (uint64_t s = 0; s < 12; ++s) motion.frames.push_back(random_pose(*c, 500 + s));
  const std::string path = (fs::temp_directory_path() / "moreflow_test_qpos.csv").string();
  write_motion_qpos_csv(path, *c, motion);
  const std::string text = read_text(path);
  const std::string header = text.substr(0, text.find('\n'));
  CHECK(header.rfind("time,root_x,root_y,root_z,root_qw,root_qx,root_qy,root_qz,waist_yaw,", 0) == 0);
  CHECK(header.find(",left_knee,") != std::string::npos);
  CHECK(count_occurrences(header, ",") == c->model().nq());
  const Motion back = read_motion_qpos_csv(path, *c);
  CHECK(back.fps == doctest::Approx(30.0).epsilon(1e-12));
  REQUIRE(back.frames.size() == motion.frames.size());
  for (size_t f = 0; f < motion.frames.size(); ++f) {
    CHECK(back.frames[f].root_position == motion.frames[f].root_position);
    CHECK(back.frames[f].root_rotation.coeffs() == motion.frames[f].root_rotation.coeffs());
    CHECK(back.frames[f].joint_values == motion.frames[f].joint_values);
  }
  fs::remove(path);
  // Columns may come in any order.
  const auto names = qpos_column_names(c->model());
  std::ostringstream shuffled;
  shuffled << "time";
  for (int i = c->model().nq() - 1; i >= 0; --i) shuffled << "," << names[i];
  shuffled << "\n0";
  for (int i = c->model().nq() - 1; i >= 0; --i) shuffled << "," << i;
  shuffled << "\n";
  std::istringstream in(shuffled.str());
  const QposTrack t = read_qpos_csv(in, "shuffled.csv", c->model());
  REQUIRE(t.frames() == 1);
  for (int i = 0; i < c->model().nq(); ++i) CHECK(t.row(0)[i] == i);
}

TEST_CASE("mjcf: bad qpos CSV gives an error with the file and line") {
  const MjcfModel m = MjcfModel::load_file(kData + "tiny_chain.xml", quiet());
  const auto names = qpos_column_names(m);
  REQUIRE(names.size() == 14);
  CHECK(names[0] == "root_x");
  CHECK(names[6] == "root_qz");
  CHECK(names[7] == "yaw");
  CHECK(names[9] == "wrist_qw");
  CHECK(names[13] == "extend");
  std::string header = "time";
  for (const auto& n : names) header += "," + n;
  const std::string good_row = "0,0,0,1,1,0,0,0,0,0,1,0,0,0,0";
  auto err = [&](const std::string& text) {
    std::istringstream in(text);
    return error_of([&] { read_qpos_csv(in, "bad.csv", m); });
  };
  CHECK(err(header + "\n" + good_row + "\n").empty());
  CHECK(err("").find("bad.csv line 1: empty file") != std::string::npos);
  CHECK(err("frame" + header.substr(4) + "\n").find("bad.csv line 1: the first column must be 'time'") != std::string::npos);
  CHECK(err(header + ",bogus\n").find("line 1: unknown column 'bogus'") != std::string::npos);
  CHECK(err(header.substr(0, header.rfind(',')) + "\n").find("line 1: missing column 'extend'") != std::string::npos);
  CHECK(err(header + ",yaw\n").find("line 1: duplicate column 'yaw'") != std::string::npos);
  CHECK(err(header + "\n" + good_row + "\n0.1,0,0\n").find("bad.csv line 3: expected 15 fields, found 3") != std::string::npos);
  CHECK(err(header + "\n" + good_row + "\n0.1,0,0,1,1,0,0,0,x,0,1,0,0,0,0\n").find("bad.csv line 3: field 9 is not a number: 'x'") !=
        std::string::npos);
  CHECK(err(header + "\n" + good_row + "\n" + good_row + "\n").find("bad.csv line 3: time 0 does not increase") != std::string::npos);
  CHECK(error_of([&] { read_qpos_csv("/nonexistent/dir/q.csv", m); }).find("/nonexistent/dir/q.csv") != std::string::npos);
}

// ------------------------------------------------------------------------------------------------
// Character specs for the MJCF characters.

TEST_CASE("mjcf: the small-humanoid and quadruped-arm specs load (both quadruped mappings)") {
  for (const char* name : {"small-humanoid", "quadruped-arm", "quadruped-arm-front-feet"}) {
    const LoadedCharacter lc = load_character_by_name(name);
    REQUIRE(lc.character);
    const Character& c = *lc.character;
    CHECK(c.name() == name);
    CHECK(!c.end_effectors().empty());
    CHECK(!c.foot_bodies().empty());
    for (const EndEffector& e : c.end_effectors()) {
      CHECK_MESSAGE(e.limb_length > 0, e.name);
      CHECK(e.body >= 0);
      CHECK(e.anchor_body >= 0);
    }
    CHECK(c.leg_length() > 0.3);
    CHECK(c.standing_root_height() > 0.3);
    const auto* mc = dynamic_cast<const MjcfCharacter*>(&c);
    REQUIRE(mc);
    CHECK(mc->model().rewrite_notes().empty());
  }
  // Limb normalisation is measured along the chain: the small humanoid's straight arm.
  const LoadedCharacter h = load_character_by_name("small-humanoid");
  const auto& ees = h.character->end_effectors();
  const auto hand = std::find_if(ees.begin(), ees.end(), [](const EndEffector& e) { return e.name == "left-hand"; });
  REQUIRE(hand != ees.end());
  CHECK(hand->limb_length == doctest::Approx(0.19 + 0.18).epsilon(1e-9));  // upper arm + forearm offsets
}

TEST_CASE("mjcf: the t1 and spot specs find the real models through a models root") {
  if (!present(kT1) || !present(kSpotArm)) return;
  SpecSearchPaths search;
  search.roots.push_back(kModels);
  const std::string chars = std::string(MF_SOURCE_DIR) + "/assets/characters/";
  {
    const LoadedCharacter lc = load_character(fs::path(chars + "t1.json"), search);
    const auto* c = dynamic_cast<const MjcfCharacter*>(lc.character.get());
    REQUIRE(c);
    CHECK(c->joints().size() == 23);
    CHECK(c->end_effectors().size() == 9);
    // The hand tip is a site added to left_hand_link: 0.2 m along its y axis.
    const int tip = c->body_index("left_hand_tip");
    REQUIRE(tip >= 0);
    CHECK(c->mujoco_site(tip) >= 0);
    BodyFrames fr;
    const Pose p = random_pose(*c, 77);
    c->forward_kinematics(p, fr);
    const int link = c->body_index("left_hand_link");
    CHECK(c->body_parent()[tip] == link);
    CHECK((fr.position[tip] - (fr.position[link] + fr.rotation[link] * Eigen::Vector3d(0, 0.2, 0))).norm() < 1e-12);
  }
  for (const char* spec : {"spot.json", "spot-front-feet.json"}) {
    const LoadedCharacter lc = load_character(fs::path(chars + spec), search);
    const auto* c = dynamic_cast<const MjcfCharacter*>(lc.character.get());
    REQUIRE(c);
    CHECK(c->joints().size() == 19);
    CHECK(c->foot_bodies().size() == 4);
    CHECK(c->end_effectors().size() == 10);
  }
  // Without the models root the spec says where it looked.
  const std::string e = error_of([&] { load_character(fs::path(chars + "t1.json")); });
  CHECK(e.find("t1.json") != std::string::npos);
  CHECK(e.find("source.mjcf") != std::string::npos);
}

TEST_CASE("mjcf: a spec that contradicts its model names the file and field") {
  const std::string chars = std::string(MF_SOURCE_DIR) + "/assets/characters/";
  nlohmann::json doc = nlohmann::json::parse(read_text(chars + "small-humanoid.json"));
  auto fails = [&](const nlohmann::json& d) {
    return error_of([&] { load_character(parse_character_spec(d, chars, {}, chars + "edited.json")); });
  };
  nlohmann::json bad_root = doc;
  bad_root["root_body"] = "no_such_body";
  CHECK(fails(bad_root).find("field 'root_body'") != std::string::npos);
  nlohmann::json bad_ee = doc;
  bad_ee["end_effectors"][0]["body"] = "Hand_X";
  CHECK(fails(bad_ee).find("end_effectors[0].body") != std::string::npos);
  nlohmann::json bad_key = doc;
  bad_key["rest_keyframe"] = "crouch";
  CHECK(fails(bad_key).find("field 'rest_keyframe'") != std::string::npos);
  nlohmann::json bad_site = doc;
  bad_site["sites"] = nlohmann::json::array({{{"name", "s"}, {"body", "nowhere"}, {"pos", {0, 0, 0}}}});
  const std::string e = fails(bad_site);
  CHECK(e.find("source.mjcf") != std::string::npos);
  CHECK(e.find("nowhere") != std::string::npos);
  // A model MuJoCo rejects: its text and the original line, under the spec's source field.
  nlohmann::json rejected = doc;
  rejected["source"]["mjcf"] = kData + "rejected_joint_type.xml";
  const std::string er = fails(rejected);
  CHECK(er.find("edited.json: field 'source.mjcf'") != std::string::npos);
  CHECK(er.find("hinj") != std::string::npos);
  CHECK(er.find("line 5 of rejected_joint_type.xml") != std::string::npos);
  // A foot or anchor the model does not have, and a missing model file.
  nlohmann::json bad_foot = doc;
  bad_foot["feet"][0] = "left_paw";
  CHECK(fails(bad_foot).find("field 'feet[0]'") != std::string::npos);
  nlohmann::json bad_anchor = doc;
  bad_anchor["end_effectors"][1]["anchor"] = "left_wing";
  CHECK(fails(bad_anchor).find("end_effectors[1].anchor") != std::string::npos);
  nlohmann::json missing = doc;
  missing["source"]["mjcf"] = "no_such_robot.xml";
  CHECK(error_of([&] { parse_character_spec(missing, chars, {}, chars + "edited.json"); }).find("field 'source.mjcf'") !=
        std::string::npos);
  nlohmann::json rest = doc;
  rest["rest_keyframe"] = "home";
  const LoadedCharacter lc = load_character(parse_character_spec(rest, chars, {}, chars + "edited.json"));
  CHECK(lc.character->rest_pose().joint_values[4] == doctest::Approx(0.15));  // left_shoulder_roll in 'home'
}
