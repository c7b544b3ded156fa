// Files exchanged with other tools: robot motions in the GMR and BeyondMimic layouts
// (kinematics/character/robot_layouts.h, the pickle writer kinematics/formats/pickle.h), and BVH
// captures in the common conventions (LAFAN1, CMU, Bandai: units and up axis inferred or
// declared, kinematics/formats/bvh.h infer_bvh_up_axis).
//
// The BVH files are written here from one reference motion (metres, Z up, X forward) in each
// set's shape: names, units, up axis, channel layout, frame rate and, for LAFAN1, joint rest
// frames whose zero-rotation pose is not upright. Each must load to the reference's metric,
// Z-up body positions. The Python check runs /usr/bin/python3 on the written files and is
// skipped (with a message) when it or NumPy is missing.
#include <doctest/doctest.h>

#include <sys/wait.h>

#include <Eigen/Geometry>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <fstream>
#include <functional>
#include <map>
#include <sstream>
#include <string>
#include <vector>

#include "kinematics/character/mjcf_character.h"
#include "kinematics/character/qpos_csv.h"
#include "kinematics/character/robot_layouts.h"
#include "kinematics/character/skeleton_character.h"
#include "kinematics/character/spec.h"
#include "kinematics/formats/bvh.h"
#include "kinematics/formats/pickle.h"
#include "tests/support/check.h"
#include "tests/support/shared_data.h"
#include "tests/support/temp_dir.h"

using namespace mf;
using namespace mf::kin;
using mf::test::contains;

namespace {

std::string file_bytes(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  std::ostringstream s;
  s << in.rdbuf();
  return s.str();
}

std::string hex_of(const std::string& b) {
  static const char* d = "0123456789abcdef";
  std::string h;
  for (unsigned char c : b) h += d[c >> 4], h += d[c & 15];
  return h;
}

// A small-humanoid motion with a turning, tilting root and every joint moving.
Motion robot_motion(const MjcfCharacter& robot, int T) {
  const int nq = robot.model().nq();
  Motion m;
  m.fps = 30;
  std::vector<double> q(nq);
  for (int t = 0; t < T; ++t) {
    const double s = t / 30.0;
    const Eigen::Quaterniond r = Eigen::AngleAxisd(0.8 * s, Eigen::Vector3d::UnitZ()) *
                                 Eigen::AngleAxisd(0.1 * std::sin(3 * s), Eigen::Vector3d::UnitX());
    q[0] = 0.9 * s, q[1] = 0.1 * std::sin(s), q[2] = 0.6 + 0.02 * std::cos(5 * s);
    q[3] = r.w(), q[4] = r.x(), q[5] = r.y(), q[6] = r.z();
    for (int k = 7; k < nq; ++k) q[k] = 0.3 * std::sin(2 * s + k);
    m.frames.push_back(robot.qpos_to_pose(q.data()));
  }
  return m;
}

std::vector<double> qpos_rows(const MjcfCharacter& robot, const Motion& m) {
  const int nq = robot.model().nq();
  std::vector<double> q(m.frames.size() * nq);
  for (size_t t = 0; t < m.frames.size(); ++t) robot.pose_to_qpos(m.frames[t], q.data() + t * nq);
  return q;
}

}  // namespace

// --- the pickle writer ---

TEST_CASE("pickle: the bytes equal CPython's protocol-3 pickle (no memo) of the same dict under numpy 1.x") {
  // Golden bytes: io.BytesIO; p = pickle.Pickler(f, protocol=3); p.fast = True; p.dump(d) with numpy
  // 1.24 for d = {'fps': 30, 'rate': 29.97, 'none': None, 'name': 'T1 é', 'names': ['a', 'bc'],
  // 'one': ['x'], 'big': 2**40, 'neg': -5, 'w': 70000, 'empty': [], 'a0': np.array(1.5),
  // 'a2': np.arange(6.).reshape(2, 3) / 4, 'a4': np.array([-0.0, 1e300]).reshape(1, 1, 1, 2)}.
  const std::string golden =
      "80037d2858030000006670734b1e58040000007261746547403df851eb851eb858040000006e6f6e654e58040000006e616d"
      "655805000000543120c3a958050000006e616d65735d28580100000061580200000062636558030000006f6e655d58010000"
      "00786158030000006269678a0600000000000158030000006e65674afbffffff5801000000774a701101005805000000656d"
      "7074795d58020000006130636e756d70792e636f72652e6d756c746961727261790a5f7265636f6e7374727563740a636e75"
      "6d70790a6e6461727261790a4b00854301628752284b0129636e756d70790a64747970650a5802000000663889888752284b"
      "0358010000003c4e4e4e4affffffff4affffffff4b007462894308000000000000f83f746258020000006132636e756d7079"
      "2e636f72652e6d756c746961727261790a5f7265636f6e7374727563740a636e756d70790a6e6461727261790a4b00854301"
      "628752284b014b024b0386636e756d70790a64747970650a5802000000663889888752284b0358010000003c4e4e4e4affff"
      "ffff4affffffff4b0074628943300000000000000000000000000000d03f000000000000e03f000000000000e83f00000000"
      "0000f03f000000000000f43f746258020000006134636e756d70792e636f72652e6d756c746961727261790a5f7265636f6e"
      "7374727563740a636e756d70790a6e6461727261790a4b00854301628752284b01284b014b014b014b0274636e756d70790a"
      "64747970650a5802000000663889888752284b0358010000003c4e4e4e4affffffff4affffffff4b00746289431000000000"
      "000000809c7500883ce4377e7462752e";
  PickleDict d;
  d.add_int("fps", 30);
  d.add_float("rate", 29.97);
  d.add_none("none");
  d.add_string("name", "T1 \xc3\xa9");
  d.add_strings("names", {"a", "bc"});
  d.add_strings("one", {"x"});
  d.add_int("big", int64_t(1) << 40);
  d.add_int("neg", -5);
  d.add_int("w", 70000);
  d.add_strings("empty", {});
  const double a0 = 1.5, a2[6] = {0, 0.25, 0.5, 0.75, 1.0, 1.25}, a4[2] = {-0.0, 1e300};
  d.add_array("a0", &a0, {});
  d.add_array("a2", a2, {2, 3});
  d.add_array("a4", a4, {1, 1, 1, 2});
  CHECK(hex_of(d.bytes()) == golden);
  // one key: SETITEM, not MARK ... SETITEMS (as CPython); an empty dict
  PickleDict one;
  one.add_none("k");
  CHECK(hex_of(one.bytes()) == "80037d58010000006b4e732e");
  CHECK(hex_of(PickleDict{}.bytes()) == "80037d2e");
  // misuse throws naming what
  CHECK_THROWS_WITH_AS(d.add_none("fps"), doctest::Contains("duplicate key 'fps'"), std::invalid_argument);
  CHECK_THROWS_WITH_AS(d.add_string("bad", "\xff"), doctest::Contains("invalid UTF-8"), std::invalid_argument);
  CHECK_THROWS_WITH_AS(d.add_array("neg", a2, {2, -3}), doctest::Contains("negative dimension"), std::invalid_argument);
}

// --- robot layouts ---

TEST_CASE("robot layouts: names, the default by extension, and extensions a layout has no file for") {
  CHECK(parse_robot_layout("gmr") == RobotLayout::Gmr);
  CHECK(parse_robot_layout("beyondmimic") == RobotLayout::BeyondMimic);
  CHECK(parse_robot_layout("beyond-mimic") == RobotLayout::BeyondMimic);
  CHECK(parse_robot_layout("moreflow") == RobotLayout::Moreflow);
  CHECK_THROWS_WITH_AS(parse_robot_layout("amass"), doctest::Contains("expected moreflow, gmr or beyondmimic"),
                       std::invalid_argument);
  for (RobotLayout l : {RobotLayout::Moreflow, RobotLayout::Gmr, RobotLayout::BeyondMimic})
    CHECK(parse_robot_layout(robot_layout_name(l)) == l);
  CHECK(default_robot_layout("a/b.pkl") == RobotLayout::Gmr);
  CHECK(default_robot_layout("a/b.npz") == RobotLayout::Moreflow);
  CHECK(default_robot_layout("a/b.csv") == RobotLayout::Moreflow);

  const LoadedCharacter lc = load_character_by_name("small-humanoid");
  const auto& robot = dynamic_cast<const MjcfCharacter&>(*lc.character);
  const Motion m = robot_motion(robot, 3);
  test::ScopedTempDir dir("mf_test_interchange", "names");
  CHECK_THROWS_WITH_AS(write_robot_motion(dir.file("x.pkl"), robot, m, RobotLayout::Moreflow),
                       doctest::Contains("x.pkl: the moreflow layout writes .npz or .csv files"), std::invalid_argument);
  CHECK_THROWS_WITH_AS(write_robot_motion(dir.file("x.csv"), robot, m, RobotLayout::Gmr),
                       doctest::Contains("the gmr layout writes .pkl or .npz files"), std::invalid_argument);
  CHECK_THROWS_WITH_AS(write_robot_motion(dir.file("x.pkl"), robot, m, RobotLayout::BeyondMimic),
                       doctest::Contains("the beyondmimic layout writes .csv or .npz files"), std::invalid_argument);
  CHECK_THROWS_WITH_AS(write_robot_motion(dir.file("x.pkl"), robot, Motion{}, RobotLayout::Gmr),
                       doctest::Contains("no frames"), std::invalid_argument);
}

TEST_CASE("robot layouts: the BeyondMimic CSV is x y z, qx qy qz qw, joints per row and reads back exactly") {
  const LoadedCharacter lc = load_character_by_name("small-humanoid");
  const auto& robot = dynamic_cast<const MjcfCharacter&>(*lc.character);
  const int nq = robot.model().nq();
  const Motion m = robot_motion(robot, 12);
  const std::vector<double> q = qpos_rows(robot, m);
  test::ScopedTempDir dir("mf_test_interchange", "bm");
  const std::string path = dir.file("walk.csv");
  write_robot_motion(path, robot, m, RobotLayout::BeyondMimic);
  // the rows, parsed here: no header, nq fields, the quaternion moved to x y z w
  std::istringstream text(file_bytes(path));
  std::string line;
  int t = 0;
  while (std::getline(text, line)) {
    std::vector<double> f;
    std::stringstream ls(line);
    for (std::string cell; std::getline(ls, cell, ',');) f.push_back(std::strtod(cell.c_str(), nullptr));
    REQUIRE(int(f.size()) == nq);
    const double* r = q.data() + size_t(t) * nq;
    CHECK(f[0] == r[0]);
    CHECK(f[2] == r[2]);
    CHECK(f[3] == r[4]);  // qx
    CHECK(f[5] == r[6]);  // qz
    CHECK(f[6] == r[3]);  // qw last
    CHECK(f[nq - 1] == r[nq - 1]);
    ++t;
  }
  CHECK(t == 12);
  const Motion back = read_beyondmimic_csv(path, robot, 30.0);
  CHECK(back.fps == 30.0);
  CHECK(qpos_rows(robot, back) == q);  // exact: shortest round-trip numbers
  // a bad row names the file and line
  {
    std::ofstream(dir.file("short.csv")) << line << "\n1,2,3\n";
    CHECK_THROWS_WITH_AS(read_beyondmimic_csv(dir.file("short.csv"), robot, 30), doctest::Contains("short.csv line 2: 3 fields"),
                         std::invalid_argument);
    std::ofstream(dir.file("nan.csv")) << "1,2,x\n";
    CHECK_THROWS_WITH_AS(read_beyondmimic_csv(dir.file("nan.csv"), robot, 30), doctest::Contains("line 1: field 3 is not a number"),
                         std::invalid_argument);
  }
}

TEST_CASE("robot layouts: GMR .pkl / .npz and BeyondMimic .csv load in Python as the moreflow .npz's arrays") {
  const LoadedCharacter lc = load_character_by_name("small-humanoid");
  const auto& robot = dynamic_cast<const MjcfCharacter&>(*lc.character);
  const Motion m = robot_motion(robot, 20);
  test::ScopedTempDir dir("mf_test_interchange", "py");
  write_robot_motion(dir.file("m.npz"), robot, m, RobotLayout::Moreflow);
  write_robot_motion(dir.file("g.pkl"), robot, m, RobotLayout::Gmr);
  write_robot_motion(dir.file("g.npz"), robot, m, RobotLayout::Gmr);
  write_robot_motion(dir.file("b.csv"), robot, m, RobotLayout::BeyondMimic);
  write_robot_motion(dir.file("b.npz"), robot, m, RobotLayout::BeyondMimic);
  CHECK(file_bytes(dir.file("b.npz")) == file_bytes(dir.file("m.npz")));  // BeyondMimic's arrays are the moreflow schema's
  Motion m2 = m;
  m2.fps = 29.97;  // a rate that is not a whole number stays a float
  write_robot_motion(dir.file("f.pkl"), robot, m2, RobotLayout::Gmr);
  if (std::system("test -x /usr/bin/python3") != 0) {
    MESSAGE("skipped: /usr/bin/python3 is missing");
    return;
  }
  // Exit 77: NumPy is missing. A restricted Unpickler proves which globals the pickle names.
  const char* script = R"PY(
import sys, os, io, pickle
try:
    import numpy as np
except ImportError:
    sys.exit(77)
d = sys.argv[1]
class Only(pickle.Unpickler):
    def find_class(self, module, name):
        if (module, name) in {("numpy.core.multiarray", "_reconstruct"), ("numpy", "ndarray"), ("numpy", "dtype")}:
            return super().find_class(module, name)
        raise pickle.UnpicklingError("global %s.%s" % (module, name))
with open(os.path.join(d, "g.pkl"), "rb") as f:
    raw = f.read()
g = Only(io.BytesIO(raw)).load()
m = np.load(os.path.join(d, "m.npz"))
q = m["qpos"]
assert list(g) == ["fps", "root_pos", "root_rot", "dof_pos", "local_body_pos", "link_body_list"], list(g)
assert type(g["fps"]) is int and g["fps"] == 30, g["fps"]
for k in ["root_pos", "root_rot", "dof_pos", "local_body_pos"]:
    a = g[k]
    assert type(a) is np.ndarray and a.dtype == np.float64 and a.flags.c_contiguous and a.flags.writeable, k
np.testing.assert_array_equal(g["root_pos"], q[:, 0:3])
np.testing.assert_array_equal(g["root_rot"], q[:, [4, 5, 6, 3]])  # x y z w
np.testing.assert_array_equal(g["dof_pos"], q[:, 7:])
np.testing.assert_array_equal(g["dof_pos"], m["joint_pos"])
assert g["link_body_list"] == [str(s) for s in m["body_names"]], g["link_body_list"]
# local_body_pos = R_root^T (p - p_root), R_root from the w x y z root quaternion
w, x, y, z = q[:, 3], q[:, 4], q[:, 5], q[:, 6]
R = np.stack([np.stack([1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)], -1),
              np.stack([2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)], -1),
              np.stack([2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)], -1)], -2)
rel = m["body_pos_w"] - m["body_pos_w"][:, :1]
np.testing.assert_allclose(g["local_body_pos"], np.einsum("tji,tbj->tbi", R, rel), atol=1e-12)
np.testing.assert_array_equal(g["local_body_pos"][:, 0], 0)
g["root_pos"][:, 2] += 0.1  # writeable, as GMR-to-BeyondMimic converters expect
if int(np.__version__.split(".")[0]) < 2:  # numpy 1.x pickles arrays the same way: the same bytes
    f = io.BytesIO(); p = pickle.Pickler(f, protocol=3); p.fast = True; p.dump(Only(io.BytesIO(raw)).load())
    assert f.getvalue() == raw, "the pickle differs from CPython's"
with open(os.path.join(d, "f.pkl"), "rb") as f:
    assert pickle.load(f)["fps"] == 29.97
n = np.load(os.path.join(d, "g.npz"))
assert float(n["fps"]) == 30.0 and n["fps"].shape == ()
for k in ["root_pos", "root_rot", "dof_pos", "local_body_pos"]:
    np.testing.assert_array_equal(n[k], Only(io.BytesIO(raw)).load()[k])
assert list(n["link_body_list"]) == g["link_body_list"]
c = np.loadtxt(os.path.join(d, "b.csv"), delimiter=",")  # as BeyondMimic's csv_to_npz reads it
np.testing.assert_array_equal(c[:, 0:3], q[:, 0:3])
np.testing.assert_array_equal(c[:, 3:7][:, [3, 0, 1, 2]], q[:, 3:7])  # its own xyzw -> wxyz
np.testing.assert_array_equal(c[:, 7:], m["joint_pos"])
print("ok")
)PY";
  {
    std::ofstream(dir.file("check.py")) << script;
  }
  const std::string cmd = "/usr/bin/python3 " + dir.file("check.py") + " " + dir.path.string() + " > " +
                          dir.file("out.txt") + " 2>&1";
  const int rc = std::system(cmd.c_str());
  const int code = WIFEXITED(rc) ? WEXITSTATUS(rc) : -1;
  if (code == 77) {
    MESSAGE("skipped: NumPy is missing from /usr/bin/python3");
    return;
  }
  INFO(file_bytes(dir.file("out.txt")));
  CHECK(code == 0);
}

// --- BVH conventions ---

namespace {

// The reference human: joints, parent, offset (metres, Z up, X forward, Y left) at an upright
// rest pose, and the end site of leaves.
struct RefJoint {
  const char* name;
  int parent;
  Eigen::Vector3d offset;
  Eigen::Vector3d end_site = Eigen::Vector3d::Zero();
};

std::vector<RefJoint> reference_skeleton() {
  using V = Eigen::Vector3d;
  return {
      {"hips", -1, V(0, 0, 0)},                                        // 0
      {"spine", 0, V(0, 0, 0.10)},                                     // 1
      {"chest", 1, V(0, 0, 0.15)},                                     // 2
      {"neck", 2, V(0, 0, 0.25)},                                      // 3
      {"head", 3, V(0, 0, 0.10), V(0, 0, 0.15)},                       // 4
      {"shoulder_l", 2, V(0, 0.04, 0.20)},                             // 5
      {"arm_l", 5, V(0, 0.14, 0)},                                     // 6
      {"forearm_l", 6, V(0, 0, -0.28)},                                // 7
      {"hand_l", 7, V(0, 0, -0.25), V(0, 0, -0.08)},                   // 8
      {"shoulder_r", 2, V(0, -0.04, 0.20)},                            // 9
      {"arm_r", 9, V(0, -0.14, 0)},                                    // 10
      {"forearm_r", 10, V(0, 0, -0.28)},                               // 11
      {"hand_r", 11, V(0, 0, -0.25), V(0, 0, -0.08)},                  // 12
      {"upleg_l", 0, V(0, 0.09, -0.05)},                               // 13
      {"leg_l", 13, V(0, 0, -0.42)},                                   // 14
      {"foot_l", 14, V(0, 0, -0.42)},                                  // 15
      {"toe_l", 15, V(0.14, 0, -0.05), V(0.05, 0, 0)},                 // 16
      {"upleg_r", 0, V(0, -0.09, -0.05)},                              // 17
      {"leg_r", 17, V(0, 0, -0.42)},                                   // 18
      {"foot_r", 18, V(0, 0, -0.42)},                                  // 19
      {"toe_r", 19, V(0.14, 0, -0.05), V(0.05, 0, 0)},                 // 20
  };
}

// The reference motion at time s: local rotations [joints] and the root position (world).
void reference_pose(double s, std::vector<Eigen::Quaterniond>& local, Eigen::Vector3d& root) {
  const int n = int(reference_skeleton().size());
  local.assign(n, Eigen::Quaterniond::Identity());
  auto about = [](double a, const Eigen::Vector3d& axis) { return Eigen::Quaterniond(Eigen::AngleAxisd(a, axis)); };
  const double w = 2 * 3.14159265358979 * 1.1;  // stride frequency
  local[0] = about(0.3 * std::sin(0.7 * s), Eigen::Vector3d::UnitZ()) * about(0.05 * std::sin(w * s), Eigen::Vector3d::UnitX());
  local[1] = about(0.1 * std::sin(w * s), Eigen::Vector3d::UnitZ());
  local[6] = about(0.5 * std::sin(w * s), Eigen::Vector3d::UnitY());
  local[7] = about(-0.4 - 0.2 * std::sin(w * s), Eigen::Vector3d::UnitY());
  local[10] = about(-0.5 * std::sin(w * s), Eigen::Vector3d::UnitY());
  local[13] = about(-0.5 * std::sin(w * s), Eigen::Vector3d::UnitY());
  local[14] = about(0.6 * (1 + std::sin(w * s)), Eigen::Vector3d::UnitY());
  local[17] = about(0.5 * std::sin(w * s), Eigen::Vector3d::UnitY());
  local[18] = about(0.6 * (1 - std::sin(w * s)), Eigen::Vector3d::UnitY());
  root = Eigen::Vector3d(1.2 * s, 0.03 * std::sin(0.5 * s), 0.94 + 0.02 * std::sin(2 * w * s));
}

// World positions and rotations of the reference joints.
void reference_fk(const std::vector<Eigen::Quaterniond>& local, const Eigen::Vector3d& root,
                  std::vector<Eigen::Vector3d>& pos, std::vector<Eigen::Quaterniond>& rot) {
  const std::vector<RefJoint> sk = reference_skeleton();
  pos.resize(sk.size());
  rot.resize(sk.size());
  for (size_t j = 0; j < sk.size(); ++j) {
    const int p = sk[j].parent;
    pos[j] = p < 0 ? root : pos[p] + rot[p] * sk[j].offset;
    rot[j] = p < 0 ? local[j] : rot[p] * local[j];
  }
}

// How one capture set writes the reference: per file joint (in file order) its name, its file
// parent and the reference joint it is (-1: an extra joint with no offset, CMU's LHipJoint).
struct FileJoint {
  std::string name;
  int parent;  // index into the file joints
  int ref;     // reference joint or -1
};
struct Convention {
  std::vector<FileJoint> joints;
  double metres_per_unit;
  char up;                        // 'y': file = (world y, world z, world x); 'z': file = world
  double fps;
  bool all_joints_have_positions;  // LAFAN1 and Bandai: 6 channels on every joint
  std::string rotation_order;      // "ZYX": Zrotation Yrotation Xrotation
  Eigen::Quaterniond rest_frame;   // A: every joint's file frame = reference frame * A (LAFAN1: legs along +X)
};

std::vector<FileJoint> file_joints(const std::vector<std::pair<std::string, std::string>>& name_parent,
                             const std::map<std::string, int>& ref) {
  std::vector<FileJoint> out;
  for (const auto& [n, p] : name_parent) {
    int pi = -1;
    for (size_t k = 0; k < out.size(); ++k)
      if (out[k].name == p) pi = int(k);
    const auto it = ref.find(n);
    out.push_back({n, pi, it == ref.end() ? -1 : it->second});
  }
  return out;
}

Convention bandai_convention() {
  Convention c;
  c.joints = file_joints({{"Hips", ""}, {"Spine", "Hips"}, {"Chest", "Spine"}, {"Neck", "Chest"}, {"Head", "Neck"},
                    {"Shoulder_L", "Chest"}, {"UpperArm_L", "Shoulder_L"}, {"LowerArm_L", "UpperArm_L"}, {"Hand_L", "LowerArm_L"},
                    {"Shoulder_R", "Chest"}, {"UpperArm_R", "Shoulder_R"}, {"LowerArm_R", "UpperArm_R"}, {"Hand_R", "LowerArm_R"},
                    {"UpperLeg_L", "Hips"}, {"LowerLeg_L", "UpperLeg_L"}, {"Foot_L", "LowerLeg_L"}, {"Toes_L", "Foot_L"},
                    {"UpperLeg_R", "Hips"}, {"LowerLeg_R", "UpperLeg_R"}, {"Foot_R", "LowerLeg_R"}, {"Toes_R", "Foot_R"}},
                   {{"Hips", 0}, {"Spine", 1}, {"Chest", 2}, {"Neck", 3}, {"Head", 4}, {"Shoulder_L", 5}, {"UpperArm_L", 6},
                    {"LowerArm_L", 7}, {"Hand_L", 8}, {"Shoulder_R", 9}, {"UpperArm_R", 10}, {"LowerArm_R", 11}, {"Hand_R", 12},
                    {"UpperLeg_L", 13}, {"LowerLeg_L", 14}, {"Foot_L", 15}, {"Toes_L", 16}, {"UpperLeg_R", 17},
                    {"LowerLeg_R", 18}, {"Foot_R", 19}, {"Toes_R", 20}});
  c.metres_per_unit = 0.01, c.up = 'y', c.fps = 30, c.all_joints_have_positions = true, c.rotation_order = "ZYX";
  c.rest_frame = Eigen::Quaterniond::Identity();
  return c;
}

// LAFAN1 (ubisoft-laforge-animation-dataset): 22 joints, legs first, Spine/Spine1/Spine2, every
// joint with 6 channels (Zrotation Yrotation Xrotation), centimetres, Y up, 30 fps, and bones
// along the joints' local X, so that the zero-rotation pose lies on its side.
Convention lafan1_convention() {
  Convention c;
  c.joints = file_joints({{"Hips", ""}, {"LeftUpLeg", "Hips"}, {"LeftLeg", "LeftUpLeg"}, {"LeftFoot", "LeftLeg"}, {"LeftToe", "LeftFoot"},
                    {"RightUpLeg", "Hips"}, {"RightLeg", "RightUpLeg"}, {"RightFoot", "RightLeg"}, {"RightToe", "RightFoot"},
                    {"Spine", "Hips"}, {"Spine1", "Spine"}, {"Spine2", "Spine1"}, {"Neck", "Spine2"}, {"Head", "Neck"},
                    {"LeftShoulder", "Spine2"}, {"LeftArm", "LeftShoulder"}, {"LeftForeArm", "LeftArm"}, {"LeftHand", "LeftForeArm"},
                    {"RightShoulder", "Spine2"}, {"RightArm", "RightShoulder"}, {"RightForeArm", "RightArm"},
                    {"RightHand", "RightForeArm"}},
                   {{"Hips", 0}, {"Spine", 1}, {"Spine1", 2}, {"Neck", 3}, {"Head", 4}, {"LeftShoulder", 5}, {"LeftArm", 6},
                    {"LeftForeArm", 7}, {"LeftHand", 8}, {"RightShoulder", 9}, {"RightArm", 10}, {"RightForeArm", 11},
                    {"RightHand", 12}, {"LeftUpLeg", 13}, {"LeftLeg", 14}, {"LeftFoot", 15}, {"LeftToe", 16},
                    {"RightUpLeg", 17}, {"RightLeg", 18}, {"RightFoot", 19}, {"RightToe", 20}});
  c.metres_per_unit = 0.01, c.up = 'y', c.fps = 30, c.all_joints_have_positions = true, c.rotation_order = "ZYX";
  // local +X -> world down: a leg bone (0, 0, -l) is (l, 0, 0) in its parent's file frame
  c.rest_frame = Eigen::Quaterniond(Eigen::AngleAxisd(3.14159265358979 / 2, Eigen::Vector3d::UnitY()));
  return c;
}

// The CMU conversions (cgspeed): LHipJoint/RHipJoint, LowerBack, Neck1 between the joints that
// move, CMU ASF units (0.05644 m), Y up, 120 fps, rotations on every joint but positions on the
// root only.
Convention cmu_convention() {
  Convention c;
  c.joints = file_joints({{"Hips", ""}, {"LHipJoint", "Hips"}, {"LeftUpLeg", "LHipJoint"}, {"LeftLeg", "LeftUpLeg"},
                    {"LeftFoot", "LeftLeg"}, {"LeftToeBase", "LeftFoot"}, {"RHipJoint", "Hips"}, {"RightUpLeg", "RHipJoint"},
                    {"RightLeg", "RightUpLeg"}, {"RightFoot", "RightLeg"}, {"RightToeBase", "RightFoot"}, {"LowerBack", "Hips"},
                    {"Spine", "LowerBack"}, {"Spine1", "Spine"}, {"Neck", "Spine1"}, {"Neck1", "Neck"}, {"Head", "Neck1"},
                    {"LeftShoulder", "Spine1"}, {"LeftArm", "LeftShoulder"}, {"LeftForeArm", "LeftArm"},
                    {"LeftHand", "LeftForeArm"}, {"RightShoulder", "Spine1"}, {"RightArm", "RightShoulder"},
                    {"RightForeArm", "RightArm"}, {"RightHand", "RightForeArm"}},
                   {{"Hips", 0}, {"Spine", 1}, {"Spine1", 2}, {"Neck", 3}, {"Head", 4}, {"LeftShoulder", 5}, {"LeftArm", 6},
                    {"LeftForeArm", 7}, {"LeftHand", 8}, {"RightShoulder", 9}, {"RightArm", 10}, {"RightForeArm", 11},
                    {"RightHand", 12}, {"LeftUpLeg", 13}, {"LeftLeg", 14}, {"LeftFoot", 15}, {"LeftToeBase", 16},
                    {"RightUpLeg", 17}, {"RightLeg", 18}, {"RightFoot", 19}, {"RightToeBase", 20}});
  c.metres_per_unit = kCmuMetresPerUnit, c.up = 'y', c.fps = 120, c.all_joints_have_positions = false, c.rotation_order = "ZYX";
  c.rest_frame = Eigen::Quaterniond::Identity();
  return c;
}

// A Z-up file in metres (Blender-style exports), Bandai's names, ZXY rotations.
Convention z_up_convention() {
  Convention c = bandai_convention();
  c.metres_per_unit = 1.0, c.up = 'z', c.all_joints_have_positions = false, c.rotation_order = "ZXY";
  return c;
}

// Euler angles (degrees) of R = R_a0 R_a1 R_a2 for the order string ("ZYX").
Eigen::Vector3d euler_degrees(const Eigen::Quaterniond& q, const std::string& order) {
  auto axis = [](char c) { return c == 'X' ? 0 : c == 'Y' ? 1 : 2; };
  const Eigen::Vector3d e = q.normalized().toRotationMatrix().eulerAngles(axis(order[0]), axis(order[1]), axis(order[2]));
  return e * (180.0 / 3.14159265358979323846);
}

// The reference motion (`frames` frames at c.fps) as a BVH text in convention c.
std::string write_convention(const Convention& c, int frames) {
  const std::vector<RefJoint> sk = reference_skeleton();
  const int n = int(c.joints.size());
  // file axes from world: Q
  Eigen::Matrix3d Q;
  if (c.up == 'y')
    Q << 0, 1, 0, 0, 0, 1, 1, 0, 0;  // file = (world y, world z, world x)
  else
    Q.setIdentity();
  const Eigen::Quaterniond Qq(Q);
  // file-world rotation of file joint k: G^f = Q G_ref A (extra joints: their parent's); positions Q p / units
  auto file_frames = [&](const std::vector<Eigen::Vector3d>& pos, const std::vector<Eigen::Quaterniond>& rot,
                         std::vector<Eigen::Vector3d>& fp, std::vector<Eigen::Quaterniond>& fr) {
    fp.resize(n), fr.resize(n);
    for (int k = 0; k < n; ++k) {
      const FileJoint& j = c.joints[k];
      if (j.ref >= 0) {
        fr[k] = Qq * rot[j.ref] * c.rest_frame;
        fp[k] = Q * pos[j.ref] / c.metres_per_unit;
      } else {
        fr[k] = fr[j.parent], fp[k] = fp[j.parent];
      }
    }
  };
  std::vector<Eigen::Quaterniond> local;
  Eigen::Vector3d root;
  std::vector<Eigen::Vector3d> pos, fp;
  std::vector<Eigen::Quaterniond> rot, fr;
  // offsets from the rest pose (all reference rotations identity)
  local.assign(sk.size(), Eigen::Quaterniond::Identity());
  reference_fk(local, Eigen::Vector3d(0, 0, 0.94), pos, rot);
  file_frames(pos, rot, fp, fr);
  std::vector<Eigen::Vector3d> offset(n), end_site(n, Eigen::Vector3d::Zero());
  for (int k = 0; k < n; ++k) {
    const FileJoint& j = c.joints[k];
    offset[k] = j.parent < 0 ? Eigen::Vector3d::Zero() : Eigen::Vector3d(fr[j.parent].conjugate() * (fp[k] - fp[j.parent]));
    if (j.ref >= 0) end_site[k] = c.rest_frame.conjugate() * sk[j.ref].end_site / c.metres_per_unit;
  }
  std::ostringstream t;
  t.precision(17);
  auto rot_channels = [&] {
    std::string s;
    for (char a : c.rotation_order) s += std::string(" ") + a + "rotation";
    return s;
  };
  t << "HIERARCHY\n";
  std::function<void(int, int)> emit = [&](int k, int depth) {
    const std::string ind(depth, '\t');
    t << ind << (k == 0 ? "ROOT " : "JOINT ") << c.joints[k].name << "\n" << ind << "{\n";
    t << ind << "\tOFFSET " << offset[k].x() << " " << offset[k].y() << " " << offset[k].z() << "\n";
    const bool positions = k == 0 || c.all_joints_have_positions;
    t << ind << "\tCHANNELS " << (positions ? 6 : 3) << (positions ? " Xposition Yposition Zposition" : "") << rot_channels() << "\n";
    bool leaf = true;
    for (int ch = 0; ch < n; ++ch)
      if (c.joints[ch].parent == k) emit(ch, depth + 1), leaf = false;
    if (leaf)
      t << ind << "\tEnd Site\n" << ind << "\t{\n" << ind << "\t\tOFFSET " << end_site[k].x() << " " << end_site[k].y() << " "
        << end_site[k].z() << "\n" << ind << "\t}\n";
    t << ind << "}\n";
  };
  emit(0, 0);
  t << "MOTION\nFrames: " << frames << "\nFrame Time: " << 1.0 / c.fps << "\n";
  for (int f = 0; f < frames; ++f) {
    reference_pose(f / c.fps, local, root);
    reference_fk(local, root, pos, rot);
    file_frames(pos, rot, fp, fr);
    std::string row;
    auto put = [&](double v) {
      std::ostringstream s;
      s.precision(17);
      s << v;
      row += (row.empty() ? "" : " ") + s.str();
    };
    // channels in file (depth-first) order: the emit order above is index order here
    std::vector<int> order;
    std::function<void(int)> dfs = [&](int k) {
      order.push_back(k);
      for (int ch = 0; ch < n; ++ch)
        if (c.joints[ch].parent == k) dfs(ch);
    };
    dfs(0);
    for (int k : order) {
      const FileJoint& j = c.joints[k];
      if (k == 0 || c.all_joints_have_positions) {
        const Eigen::Vector3d p = k == 0 ? fp[0] : offset[k];
        put(p.x()), put(p.y()), put(p.z());
      }
      const Eigen::Quaterniond L = j.parent < 0 ? fr[k] : fr[j.parent].conjugate() * fr[k];
      const Eigen::Vector3d e = euler_degrees(L, c.rotation_order);
      put(e[0]), put(e[1]), put(e[2]);
    }
    t << row << "\n";
  }
  return t.str();
}

// The loaded file's body positions (world, metres) at frame f for the reference joints.
std::map<int, Eigen::Vector3d> loaded_positions(const SkeletonCharacter& c, const Motion& m, const Convention& conv, int f) {
  BodyFrames fr;
  c.forward_kinematics(m.frames[f], fr);
  std::map<int, Eigen::Vector3d> out;
  for (const FileJoint& j : conv.joints)
    if (j.ref >= 0) {
      int b = -1;
      for (int k = 0; k < c.num_bodies(); ++k)
        if (c.body_names()[k] == j.name) b = k;
      REQUIRE(b >= 0);
      out[j.ref] = fr.position[b];
    }
  return out;
}

}  // namespace

TEST_CASE("bvh conventions: LAFAN1-, CMU-, Bandai-shaped and Z-up files load to the same metric Z-up motion") {
  struct Case {
    const char* name;
    Convention conv;
    double metres_per_unit;
    char up;
    const char* units_word;
  };
  const Case cases[] = {{"bandai", bandai_convention(), 0.01, 'y', "centimetres"},
                        {"lafan1", lafan1_convention(), 0.01, 'y', "centimetres"},
                        {"cmu", cmu_convention(), kCmuMetresPerUnit, 'y', "CMU units"},
                        {"zup", z_up_convention(), 1.0, 'z', "metres"}};
  const double seconds = 1.0;
  std::vector<Eigen::Quaterniond> local;
  Eigen::Vector3d root;
  std::vector<Eigen::Vector3d> ref_pos;
  std::vector<Eigen::Quaterniond> ref_rot;
  double bandai_bones = 0;
  for (const Case& k : cases) {
    INFO(k.name);
    const int frames = int(std::lround(seconds * k.conv.fps)) + 1;
    const Bvh b = parse_bvh(write_convention(k.conv, frames), std::string(k.name) + ".bvh");
    CHECK(b.fps() == doctest::Approx(k.conv.fps));
    SkeletonOptions opt;
    opt.name = k.name;
    opt.up_axis = "auto";  // units: 0 = inferred
    const SkeletonCharacter c(b, opt);
    CHECK(c.metres_per_unit() == k.metres_per_unit);
    CHECK(c.up_axis() == k.up);
    INFO(c.inference_note());
    CHECK(contains(c.inference_note(), std::string("units ") + k.units_word));
    CHECK(contains(c.inference_note(), std::string("up axis ") + k.up + " (posed extent"));
    const BvhUpAxisGuess g = infer_bvh_up_axis(b);
    CHECK(g.rule == 1);
    CHECK(g.frames == std::min(frames, 64));
    // the same bones in metres (CMU's extra joints have none)
    double bones = 0;
    for (const Eigen::Vector3d& o : c.body_offsets()) bones += o.norm();
    if (bandai_bones == 0) bandai_bones = bones;
    CHECK(bones == doctest::Approx(bandai_bones).epsilon(1e-12));
    // every reference joint where the reference puts it, at every 10th frame (1e-9 m: the text)
    const Motion m = c.motion_from_bvh(b);
    REQUIRE(int(m.frames.size()) == frames);
    CHECK(m.fps == doctest::Approx(k.conv.fps));
    double worst = 0;
    for (int f = 0; f < frames; f += 10) {
      reference_pose(f / k.conv.fps, local, root);
      reference_fk(local, root, ref_pos, ref_rot);
      for (const auto& [j, p] : loaded_positions(c, m, k.conv, f)) worst = std::max(worst, (p - ref_pos[j]).norm());
    }
    CHECK(worst < 1e-9);
    // heights and velocity in metres, Z up: head above the toes, root speed 1.2 m/s forward (+X)
    const auto first = loaded_positions(c, m, k.conv, 0), last = loaded_positions(c, m, k.conv, frames - 1);
    CHECK(first.at(4).z() - std::min(first.at(16).z(), first.at(20).z()) > 1.3);
    Eigen::Vector3d root0, root1;
    reference_pose(0.0, local, root0);
    reference_pose(seconds, local, root1);
    const Eigen::Vector3d v = (last.at(0) - first.at(0)) / seconds;
    CHECK(v.x() == doctest::Approx(1.2).epsilon(1e-9));
    CHECK((v - (root1 - root0) / seconds).norm() < 1e-9);
  }
}

TEST_CASE("bvh conventions: declared units and up axis override inference (options and spec fields)") {
  const Convention conv = lafan1_convention();
  const Bvh b = parse_bvh(write_convention(conv, 31), "lafan1.bvh");
  SkeletonOptions opt;
  opt.up_axis = "auto";
  const SkeletonCharacter inferred(b, opt);
  opt.metres_per_unit = 1.0;  // declared metres: everything 100 times larger
  opt.up_axis = "y";
  const SkeletonCharacter metres(b, opt);
  CHECK(metres.metres_per_unit() == 1.0);
  CHECK(metres.inference_note().empty());
  const Motion mi = inferred.motion_from_bvh(b), mm = metres.motion_from_bvh(b);
  CHECK(mm.frames[0].root_position.z() == doctest::Approx(100 * mi.frames[0].root_position.z()).epsilon(1e-12));
  opt.metres_per_unit = 0;
  opt.up_axis = "z";  // declared Z up on a Y-up file: the file's Z becomes up
  const SkeletonCharacter zup(b, opt);
  CHECK(zup.up_axis() == 'z');
  CHECK(contains(zup.inference_note(), "units centimetres"));
  CHECK(!contains(zup.inference_note(), "up axis"));
  CHECK(zup.motion_from_bvh(b).frames[0].root_position.z() == doctest::Approx(0.01 * b.frame(0)[2]).epsilon(1e-12));
  opt.up_axis = "x";
  CHECK_THROWS_WITH_AS(SkeletonCharacter(b, opt), doctest::Contains("up_axis must be \"y\", \"z\" or \"auto\""),
                       std::invalid_argument);

  // the same through a spec: fields absent -> inferred; "units" / "up_axis" declared -> used
  test::ScopedTempDir dir("mf_test_interchange", "spec");
  {
    std::ofstream(dir.file("lafan1.bvh")) << write_convention(conv, 31);
  }
  nlohmann::json doc = {{"name", "lafan1-test"}, {"source", {{"bvh", "lafan1.bvh"}}}, {"root_body", "Hips"},
                        {"feet", {"LeftFoot", "LeftToe", "RightFoot", "RightToe"}}};
  {
    const LoadedCharacter lc = load_character(parse_character_spec(doc, dir.path));
    const auto& sc = dynamic_cast<const SkeletonCharacter&>(*lc.character);
    CHECK(sc.metres_per_unit() == 0.01);
    CHECK(sc.up_axis() == 'y');
    CHECK(contains(sc.inference_note(), "units centimetres"));
    CHECK(contains(sc.inference_note(), "up axis y"));
  }
  doc["source"]["units"] = "m";
  doc["source"]["up_axis"] = "z";
  {
    const LoadedCharacter lc = load_character(parse_character_spec(doc, dir.path));
    const auto& sc = dynamic_cast<const SkeletonCharacter&>(*lc.character);
    CHECK(sc.metres_per_unit() == 1.0);
    CHECK(sc.up_axis() == 'z');
    CHECK(sc.inference_note().empty());
  }
  doc["source"]["up_axis"] = "x";
  CHECK_THROWS_WITH_AS(parse_character_spec(doc, dir.path), doctest::Contains("expected \"y\", \"z\" or \"auto\""), SpecError);
}

TEST_CASE("bvh conventions: the up-axis rules on the rest pose, the root trajectory and an ambiguous file, and inches") {
  // a Z-up chain with no frames: the rest pose decides (rule 1)
  const std::string z_chain =
      "HIERARCHY\nROOT A\n{\n OFFSET 0 0 0\n CHANNELS 6 Xposition Yposition Zposition Zrotation Xrotation Yrotation\n"
      " JOINT B\n {\n  OFFSET 0 0.1 0.8\n  CHANNELS 3 Zrotation Xrotation Yrotation\n  End Site\n  {\n   OFFSET 0 0 0.8\n  }\n }\n}\n"
      "MOTION\nFrames: 0\nFrame Time: 0.0333333\n";
  BvhUpAxisGuess g = infer_bvh_up_axis(parse_bvh(z_chain, "z.bvh"));
  CHECK(g.axis == 'z');
  CHECK(g.rule == 1);
  CHECK(g.frames == 0);
  CHECK(contains(g.describe(), "rest pose"));
  // a flat square body (as tall as deep) sliding along Z: the root trajectory decides (rule 2)
  auto square = [](const std::string& motion) {
    return "HIERARCHY\nROOT A\n{\n OFFSET 0 0 0\n CHANNELS 6 Xposition Yposition Zposition Zrotation Xrotation Yrotation\n"
           " JOINT B\n {\n  OFFSET 0 1 1\n  CHANNELS 3 Zrotation Xrotation Yrotation\n  End Site\n  {\n   OFFSET 0 0 0\n  }\n }\n}\n"
           "MOTION\n" +
           motion;
  };
  g = infer_bvh_up_axis(parse_bvh(square("Frames: 3\nFrame Time: 0.1\n0 1 0 0 0 0 0 0 0\n0 1 2 0 0 0 0 0 0\n0 1 4 0 0 0 0 0 0\n"), "s.bvh"));
  CHECK(g.axis == 'y');
  CHECK(g.rule == 2);
  CHECK(g.travel_z == doctest::Approx(4));
  // standing still: nothing tells, the BVH convention Y (rule 3), said so
  g = infer_bvh_up_axis(parse_bvh(square("Frames: 1\nFrame Time: 0.1\n0 1 0 0 0 0 0 0 0\n"), "s.bvh"));
  CHECK(g.axis == 'y');
  CHECK(g.rule == 3);
  CHECK(contains(g.describe(), "ambiguous"));
  // a human in inches (extent about 83) is no longer read as CMU units
  const Convention in = [] {
    Convention c = bandai_convention();
    c.metres_per_unit = kInchMetres;
    return c;
  }();
  const Bvh b = parse_bvh(write_convention(in, 2), "inches.bvh");
  CHECK(bvh_skeleton_extent(b) > 55);
  CHECK(bvh_skeleton_extent(b) < 100);
  CHECK(infer_bvh_metres_per_unit(b) == kInchMetres);
  CHECK(contains(describe_bvh_units_inference(b), "inches (skeleton extent"));
}
