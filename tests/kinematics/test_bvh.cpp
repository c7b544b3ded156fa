// BVH reader/writer (hand-written files in tests/kinematics/data, real Bandai and CMU clips),
// file-frame forward kinematics, SkeletonCharacter (axes, units, half scale, BVH round trip)
// and resampling.
#include <doctest/doctest.h>

#include <cmath>
#include <cstdio>
#include <filesystem>
#include <string>

#include "core/rng.h"
#include "kinematics/formats/bvh.h"
#include "kinematics/dataset/resample.h"
#include "kinematics/character/rotation.h"
#include "kinematics/character/skeleton_character.h"
#include "tests/support/shared_data.h"

using namespace mf::kin;
namespace fs = std::filesystem;

using mf::test::kBandaiWalk;
using mf::test::kCmuWalk;
using mf::test::shared_file;
using mf::test::have_shared;

namespace {
constexpr double kDeg = 3.14159265358979323846 / 180.0;

std::string data_file(const std::string& name) { return std::string(MF_SOURCE_DIR) + "/tests/kinematics/data/" + name; }

Eigen::Matrix3d R(int axis, double deg) { return Eigen::AngleAxisd(deg * kDeg, Eigen::Vector3d::Unit(axis)).toRotationMatrix(); }

// Every number and name of two parsed files is identical.
void check_same_bvh(const Bvh& a, const Bvh& b) {
  REQUIRE(a.joints.size() == b.joints.size());
  for (size_t j = 0; j < a.joints.size(); ++j) {
    CHECK(a.joints[j].name == b.joints[j].name);
    CHECK(a.joints[j].parent == b.joints[j].parent);
    CHECK(a.joints[j].offset == b.joints[j].offset);
    CHECK(a.joints[j].channels == b.joints[j].channels);
    CHECK(a.joints[j].end_sites == b.joints[j].end_sites);
  }
  CHECK(a.num_channels == b.num_channels);
  CHECK(a.num_frames == b.num_frames);
  CHECK(a.frame_time == b.frame_time);
  REQUIRE(a.values.size() == b.values.size());
  size_t differ = 0;
  for (size_t i = 0; i < a.values.size(); ++i) differ += a.values[i] != b.values[i];
  CHECK(differ == 0);
}
}  // namespace

TEST_CASE("bvh: parses a hand-written file with mixed channel orders, End Sites and 0/3/6 channels") {
  const Bvh b = read_bvh(data_file("tiny.bvh"));
  REQUIRE(b.joints.size() == 5);
  CHECK(b.joints[0].name == "Pelvis");
  CHECK(b.joints[1].parent == 0);
  CHECK(b.joints[2].parent == 1);
  CHECK(b.joints[3].parent == 0);
  CHECK(b.joints[4].name == "Marker");
  CHECK(b.joints[4].channels.empty());
  CHECK(b.joints[2].end_sites.size() == 1);
  CHECK(b.joints[2].end_sites[0] == Eigen::Vector3d(0, -40, 5));
  CHECK(b.num_channels == 18);
  CHECK(b.joints[3].channel_offset == 12);
  CHECK(b.joints[3].channels[1] == BvhChannel::Xposition);
  CHECK(b.num_frames == 3);
  CHECK(b.frame_time == 0.0333333);
  CHECK(b.frame(1)[3] == 10.0);
  CHECK(b.frame(2)[2] == 0.125);
  CHECK(b.joints[4].offset == Eigen::Vector3d(1.5, 2.5, -3.5));
}

TEST_CASE("bvh: forward kinematics matches the hand-written matrix products") {
  const Bvh b = read_bvh(data_file("tiny.bvh"));
  std::vector<Eigen::Vector3d> p;
  std::vector<Eigen::Quaterniond> q;
  // Frame 1: Pelvis at (2.5, 91, -1.25), R = Rz(10) Rx(-20) Ry(30); Thigh Rx(90) Ry(0) Rz(0);
  // Shin Ry(45) Rz(0) Rx(0); Torso Rz(15) Ry(20) Rx(0) at (0, -10, 0.5) (position channels
  // replace the offset).
  bvh_forward_kinematics(b, b.frame(1), p, q);
  const Eigen::Vector3d p0(2.5, 91, -1.25);
  const Eigen::Matrix3d R0 = R(2, 10) * R(0, -20) * R(1, 30);
  const Eigen::Matrix3d R1 = R0 * R(0, 90);
  const Eigen::Matrix3d R2 = R1 * R(1, 45);
  const Eigen::Matrix3d R3 = R0 * R(2, 15) * R(1, 20);
  CHECK((p[0] - p0).norm() < 1e-12);
  CHECK((p[1] - (p0 + R0 * Eigen::Vector3d(10, -5, 0))).norm() < 1e-12);
  CHECK((p[2] - (p[1] + R1 * Eigen::Vector3d(0, -40, 0))).norm() < 1e-12);
  CHECK((q[2].toRotationMatrix() - R2).norm() < 1e-12);
  CHECK((p[3] - (p0 + R0 * Eigen::Vector3d(0, -10, 0.5))).norm() < 1e-12);
  CHECK((q[3].toRotationMatrix() - R3).norm() < 1e-12);
  CHECK((p[4] - (p0 + R0 * Eigen::Vector3d(1.5, 2.5, -3.5))).norm() < 1e-12);
  // Frame 2: the Torso's channels interleave rotations and positions: Zrot=0, Xpos=1, Yrot=21,
  // Ypos=5, Xrot=-2, Zpos=-0.25, so R = Rz(0) Ry(21) Rx(-2) and t = (1, 5, -0.25).
  bvh_forward_kinematics(b, b.frame(2), p, q);
  const Eigen::Matrix3d S0 = R(2, -30) * R(0, 15) * R(1, -45);
  CHECK((q[3].toRotationMatrix() - S0 * R(2, 0) * R(1, 21) * R(0, -2)).norm() < 1e-12);
  CHECK((p[3] - (Eigen::Vector3d(4, 92, 0.125) + S0 * Eigen::Vector3d(1, 5, -0.25))).norm() < 1e-12);
}

TEST_CASE("bvh: write then read gives the same numbers (hand-written, CRLF, real data)") {
  for (const char* name : {"tiny.bvh", "crlf_metres.bvh", "valid_small.bvh"}) {
    INFO(std::string(name));
    const Bvh a = read_bvh(data_file(name));
    const Bvh b = parse_bvh(format_bvh(a), "formatted");
    check_same_bvh(a, b);
    CHECK(format_bvh(b) == format_bvh(a));
  }
  // Through a file on disk.
  const fs::path tmp = fs::temp_directory_path() / "mf_test_bvh_roundtrip.bvh";
  const Bvh a = read_bvh(data_file("tiny.bvh"));
  write_bvh(a, tmp.string());
  check_same_bvh(a, read_bvh(tmp.string()));
  fs::remove(tmp);
  if (!have_shared(kBandaiWalk) || !have_shared(kCmuWalk)) return;
  for (const char* rel : {kBandaiWalk, kCmuWalk}) {
    INFO(std::string(rel));
    const Bvh r = read_bvh(shared_file(rel));
    check_same_bvh(r, parse_bvh(format_bvh(r), "formatted"));
  }
}

TEST_CASE("bvh: CRLF line ends, '.5', '+5' and exponents parse and metres inferred for a small skeleton") {
  const Bvh b = read_bvh(data_file("crlf_metres.bvh"));
  CHECK(b.joints.size() == 2);
  CHECK(b.joints[1].name == "Head");
  CHECK(b.frame_time == 0.0083333);
  CHECK(b.fps() == doctest::Approx(120.0).epsilon(1e-4));
  CHECK(b.frame(1)[0] == 0.5);
  CHECK(b.frame(1)[2] == -0.25);
  CHECK(b.frame(1)[3] == 5.0);
  CHECK(b.frame(1)[7] == -0.75);
  CHECK(bvh_skeleton_extent(b) == doctest::Approx(0.7));
  CHECK(infer_bvh_metres_per_unit(b) == 1.0);
}

TEST_CASE("bvh: units are inferred from the skeleton extent (metres, centimetres, CMU units, inches, millimetres)") {
  // One chain of bones along Y: its extent is the sum of the offsets (plus the End Site).
  auto chain = [](double bone) {
    std::string t = "HIERARCHY\nROOT A\n{\n OFFSET 0 0 0\n CHANNELS 3 Xposition Yposition Zposition\n";
    t += " JOINT B\n {\n  OFFSET 0 " + std::to_string(bone) + " 0\n  CHANNELS 3 Zrotation Xrotation Yrotation\n";
    t += "  End Site\n  {\n   OFFSET 0 " + std::to_string(bone) + " 0\n  }\n }\n}\nMOTION\nFrames: 1\nFrame Time: 0.1\n0 0 0 0 0 0\n";
    return parse_bvh(t, "chain");
  };
  struct Case {
    double bone, metres_per_unit;
    const char* name;
  };
  for (const Case c : {Case{0.9, 1.0, "metres"}, Case{5.0, 0.01, "centimetres"}, Case{19.0, kCmuMetresPerUnit, "CMU units (0.05644 m)"},
                       Case{40.0, kInchMetres, "inches"},
                       Case{60.0, 0.01, "centimetres"}, Case{900.0, 0.001, "millimetres"}}) {
    INFO(c.bone);
    const Bvh b = chain(c.bone);
    CHECK(bvh_skeleton_extent(b) == doctest::Approx(2 * c.bone));
    CHECK(infer_bvh_metres_per_unit(b) == c.metres_per_unit);
    CHECK(bvh_units_name(infer_bvh_metres_per_unit(b)) == c.name);
  }
  CHECK(bvh_units_name(0.0254) == "inches");
  CHECK(bvh_units_name(0.3048) == "0.3048 m per unit");
  // Our own files: tiny.bvh is a small skeleton in centimetres (extent 111.5).
  CHECK(infer_bvh_metres_per_unit(read_bvh(data_file("tiny.bvh"))) == 0.01);
  CHECK(infer_bvh_metres_per_unit(read_bvh(std::string(MF_SOURCE_DIR) + "/assets/skeletons/human.bvh")) == 0.01);
  // The real files: Bandai in centimetres, both CMU conversions in CMU units (a human is about 38 of them).
  for (const char* rel : {kCmuWalk, "mocap/cmu_max/locomotion/131_01.bvh"}) {
    if (!have_shared(rel)) continue;
    INFO(std::string(rel));
    const Bvh c = read_bvh(shared_file(rel));
    CHECK(bvh_skeleton_extent(c) > 30.0);
    CHECK(bvh_skeleton_extent(c) < 50.0);
    CHECK(infer_bvh_metres_per_unit(c) == kCmuMetresPerUnit);
  }
}

TEST_CASE("bvh: malformed and truncated files throw BvhError with the file and line") {
  struct Case {
    const char* file;
    int line;
    const char* says;
  };
  const Case cases[] = {
      {"empty.bvh", 1, "'HIERARCHY'"},
      {"bad_header.bvh", 1, "expected 'HIERARCHY', found 'HIERARCH'"},
      {"truncated_hierarchy.bvh", 8, "truncated"},
      {"missing_motion.bvh", 15, "'MOTION'"},
      {"missing_brace.bvh", 15, "MOTION before the hierarchy was closed"},
      {"bad_offset.bvh", 8, "expected a number for OFFSET, found 'twenty'"},
      {"bad_channel.bvh", 9, "unknown channel 'Wrotation'"},
      {"bad_channel_count.bvh", 9, "CHANNELS count must be 0..6, found 7"},
      {"channel_count_mismatch.bvh", 10, "unknown channel 'End'"},
      {"duplicate_channel.bvh", 9, "listed twice"},
      {"duplicate_joint.bvh", 6, "duplicate joint name 'Pelvis'"},
      {"bad_frame_count.bvh", 17, "expected an integer for the frame count, found 'two'"},
      {"zero_frame_time.bvh", 18, "frame time must be positive"},
      {"short_frame.bvh", 19, "frame 0 has 8 values, expected 9"},
      {"long_frame.bvh", 19, "more than the 9 values"},
      {"bad_number.bvh", 19, "expected a number, found '0x1'"},
      {"nan_value.bvh", 20, "frame 1: expected a number, found 'nan'"},
      {"truncated_motion.bvh", 20, "file ends after 2 of 4 frames"},
      {"extra_data.bvh", 21, "unexpected data after the 2 declared frames"},
      {"huge_frame_count.bvh", 10, "file ends after 1 of 2000000000 frames"},
  };
  for (const Case& c : cases) {
    INFO(std::string(c.file));
    const std::string path = data_file(c.file);
    std::string message;
    try {
      read_bvh(path);
    } catch (const BvhError& e) {
      message = e.what();
    }
    INFO(message);
    CHECK(message.find(path + ":" + std::to_string(c.line) + ": ") == 0);
    CHECK(message.find(c.says) != std::string::npos);
  }
  CHECK_THROWS_AS(read_bvh(data_file("no_such_file.bvh")), BvhError);
  // Every prefix of a valid file is either a valid file or a BvhError, never a crash.
  const Bvh full = read_bvh(data_file("tiny.bvh"));
  const std::string text = format_bvh(full);
  int errors = 0;
  for (size_t n = 0; n < text.size(); n += 7) {
    try {
      parse_bvh(std::string_view(text).substr(0, n), "prefix");
    } catch (const BvhError& e) {
      ++errors;
      CHECK(std::string(e.what()).rfind("prefix:", 0) == 0);
    }
  }
  CHECK(errors > 0);
  // Random single-byte corruptions: parsed or refused with a BvhError, nothing else.
  mf::Rng rng(17);
  const char alphabet[] = "{} \n\t-.e0123456789XYZrotainpsJOINTEndSite";
  int refused = 0, other = 0;
  for (int k = 0; k < 300; ++k) {
    std::string t = text;
    for (int m = 0; m < 3; ++m) t[rng.below(t.size())] = alphabet[rng.below(sizeof(alphabet) - 1)];
    try {
      parse_bvh(t, "mutated");
    } catch (const BvhError&) {
      ++refused;
    } catch (...) {
      ++other;
    }
  }
  CHECK(refused > 0);
  CHECK(other == 0);
}

TEST_CASE("bvh: real data — Bandai (22 joints, 30 fps, cm) and CMU (31 joints, 120 fps)") {
  if (!have_shared(kBandaiWalk) || !have_shared(kCmuWalk)) return;
  const Bvh b = read_bvh(shared_file(kBandaiWalk));
  CHECK(b.joints.size() == 22);
  CHECK(b.num_channels == 132);
  CHECK(b.fps() == doctest::Approx(30.0).epsilon(1e-5));
  CHECK(b.joints[0].name == "joint_Root");
  CHECK(b.find_joint("Toes_R") >= 0);
  CHECK(infer_bvh_metres_per_unit(b) == 0.01);
  const Bvh c = read_bvh(shared_file(kCmuWalk));
  CHECK(c.joints.size() == 31);
  CHECK(c.fps() == doctest::Approx(120.0).epsilon(1e-4));
  CHECK(c.joints[0].name == "Hips");
}

TEST_CASE("skeleton character: Y-up file units map to Z-up metres and FK agrees with the file's FK") {
  const Bvh b = read_bvh(data_file("tiny.bvh"));
  SkeletonOptions opt;
  opt.metres_per_unit = 0.01;
  SkeletonCharacter c(b, opt);
  CHECK(c.num_bodies() == 5);
  CHECK(c.joints().size() == 4);
  CHECK(c.num_joint_values() == 16);
  const Motion m = c.motion_from_bvh(b);
  REQUIRE(m.frames.size() == 3);
  CHECK(m.fps == doctest::Approx(30.0).epsilon(1e-5));
  Eigen::Matrix3d P;
  P << 0, 0, 1, 1, 0, 0, 0, 1, 0;
  std::vector<Eigen::Vector3d> fp;
  std::vector<Eigen::Quaterniond> fq;
  BodyFrames fr;
  for (int t = 0; t < 3; ++t) {
    bvh_forward_kinematics(b, b.frame(t), fp, fq);
    c.forward_kinematics(m.frames[t], fr);
    for (int j = 0; j < 5; ++j) {
      // Torso (3) has position channels that move it off its offset: the character keeps the
      // offset (non-root translations are not represented), so only its rotation is compared.
      if (j != 3) CHECK((fr.position[j] - 0.01 * P * fp[j]).norm() < 1e-12);
      CHECK((fr.rotation[j].toRotationMatrix() - P * fq[j].toRotationMatrix() * P.transpose()).norm() < 1e-12);
    }
  }
  // Frame 0 Pelvis at (1, 90, -2) cm in the file: world (-0.02, 0.01, 0.90) m.
  CHECK((m.frames[0].root_position - Eigen::Vector3d(-0.02, 0.01, 0.90)).norm() < 1e-12);
  // Errors name the skeleton file.
  SkeletonOptions bad = opt;
  bad.root_joint = "Nope";
  CHECK_THROWS_WITH_AS(SkeletonCharacter(b, bad), doctest::Contains("tiny.bvh"), std::invalid_argument);
  bad = opt;
  bad.root_up = bad.root_forward;
  CHECK_THROWS_AS(SkeletonCharacter(b, bad), std::invalid_argument);
  const Bvh other = read_bvh(data_file("valid_small.bvh"));
  CHECK_THROWS_WITH_AS(c.motion_from_bvh(other), doctest::Contains("valid_small.bvh"), std::invalid_argument);
}

TEST_CASE("skeleton character: poses -> BVH -> poses, and a root below joint_Root (Bandai)") {
  const Bvh b = read_bvh(data_file("tiny.bvh"));
  SkeletonCharacter c(b, SkeletonOptions{});
  const Motion m = c.motion_from_bvh(b);
  const Bvh back = c.motion_to_bvh(m);
  std::vector<Eigen::Vector3d> p1, p2;
  std::vector<Eigen::Quaterniond> q1, q2;
  for (int t = 0; t < b.num_frames; ++t) {
    bvh_forward_kinematics(b, b.frame(t), p1, q1);
    bvh_forward_kinematics(back, back.frame(t), p2, q2);
    // Torso's position channels are written as its offset (translations of non-root joints are
    // not represented), so compare the joints whose translation comes from the offset.
    for (int j : {0, 1, 2, 4}) CHECK((p1[j] - p2[j]).norm() < 1e-9);
    for (int j = 0; j < 5; ++j) CHECK((q1[j].toRotationMatrix() - q2[j].toRotationMatrix()).norm() < 1e-9);
  }
  if (!have_shared(kBandaiWalk)) return;
  const Bvh bw = read_bvh(shared_file(kBandaiWalk));
  SkeletonOptions opt;
  opt.root_joint = "Hips";
  opt.root_forward = Eigen::Vector3d(0, 0, 1);
  opt.root_up = Eigen::Vector3d(1, 0, 0);
  SkeletonCharacter h(bw, opt);
  CHECK(h.num_bodies() == 21);
  CHECK(h.metres_per_unit() == 0.01);
  const Motion mw = h.motion_from_bvh(bw);
  const Bvh bw2 = h.motion_to_bvh(mw);
  double worst = 0;
  for (int t = 0; t < bw.num_frames; t += 7) {
    bvh_forward_kinematics(bw, bw.frame(t), p1, q1);
    bvh_forward_kinematics(bw2, bw2.frame(t), p2, q2);
    for (size_t j = 0; j < p1.size(); ++j) worst = std::max(worst, (p1[j] - p2[j]).norm());
  }
  CHECK(worst < 1e-3);  // cm: Bandai's non-root position channels differ from the offsets by < 1e-5
  // The reference frame faces the walking direction (+X) with Z up.
  const Eigen::Matrix3d ref = (mw.frames[100].root_rotation * h.root_reference()).toRotationMatrix();
  CHECK(ref(0, 0) > 0.95);
  CHECK(ref(2, 2) > 0.95);
  CHECK(mw.frames.back().root_position.x() - mw.frames.front().root_position.x() > 5.0);
  // Our human.bvh has Bandai's joint names but other rest frames (a T-pose with bones along the
  // limbs, not along X): a Bandai clip is refused rather than read into nonsense.
  const Bvh human = read_bvh(std::string(MF_SOURCE_DIR) + "/assets/skeletons/human.bvh");
  SkeletonOptions hopt;
  hopt.root_joint = "Hips";
  SkeletonCharacter hc(human, hopt);
  CHECK_THROWS_WITH_AS(hc.motion_from_bvh(bw), doctest::Contains("other joint rest frames"), std::invalid_argument);
}

TEST_CASE("skeleton character: scale 0.5 halves every body position and the root path") {
  const Bvh b = read_bvh(data_file("tiny.bvh"));
  SkeletonOptions full, half;
  full.metres_per_unit = half.metres_per_unit = 0.01;
  half.scale = 0.5;
  SkeletonCharacter cf(b, full), ch(b, half);
  const Motion mf = cf.motion_from_bvh(b), mh = ch.motion_from_bvh(b);
  BodyFrames ff, fh;
  for (int t = 0; t < 3; ++t) {
    cf.forward_kinematics(mf.frames[t], ff);
    ch.forward_kinematics(mh.frames[t], fh);
    for (int j = 0; j < cf.num_bodies(); ++j) CHECK((fh.position[j] - 0.5 * ff.position[j]).norm() < 1e-12);
  }
  CHECK(ch.standing_root_height() == doctest::Approx(0.5 * cf.standing_root_height()));
  // Writing the half-size motion and reading it back with the half character is the identity.
  const Bvh written = ch.motion_to_bvh(mh);
  const Motion again = ch.motion_from_bvh(written);
  for (int t = 0; t < 3; ++t) CHECK((again.frames[t].root_position - mh.frames[t].root_position).norm() < 1e-12);
  // The file is at the character's true size: any BVH reader (plain BVH forward kinematics in
  // the file's centimetres) sees the half-size body positions the character's FK gives. This is
  // what a user plays and what an outside jerk or foot-contact check measures; it used to be the
  // full-size skeleton, twice every position.
  std::vector<Eigen::Vector3d> pf;
  std::vector<Eigen::Quaterniond> qf;
  for (int t = 0; t < 3; ++t) {
    bvh_forward_kinematics(written, written.frame(t), pf, qf);
    ch.forward_kinematics(mh.frames[t], fh);
    for (int body = 0; body < ch.num_bodies(); ++body) {
      const Eigen::Vector3d file_world = 0.01 * (ch.axis_map() * pf[ch.body_bvh_joint(body)]);
      CHECK((file_world - fh.position[body]).norm() < 1e-12);
    }
  }
  for (size_t j = 0; j < b.joints.size(); ++j) CHECK((written.joints[j].offset - 0.5 * b.joints[j].offset).norm() < 1e-15);
  // A full-size clip (the source of a rotation copy) still reads with its translation halved, and
  // the raw-track encoding of datasets (skeleton-size channels) reads back with skeleton().
  Bvh raw = ch.skeleton();
  raw.num_frames = static_cast<int>(mh.frames.size());
  raw.frame_time = b.frame_time;
  raw.values = ch.motion_to_skeleton_channels(mh);
  const Motion from_raw = ch.motion_from_bvh(raw);
  for (int t = 0; t < 3; ++t) CHECK((from_raw.frames[t].root_position - mh.frames[t].root_position).norm() < 1e-12);
}

TEST_CASE("resample: 30 -> 60 fps keeps the input frames and slerps between and 120 -> 30 picks every 4th") {
  const Bvh b = read_bvh(data_file("tiny.bvh"));
  SkeletonCharacter c(b, SkeletonOptions{});
  const Motion m = c.motion_from_bvh(b);
  const Motion up = resample_motion(c, m, 2 * m.fps);
  REQUIRE(up.frames.size() == 5);
  CHECK(up.fps == doctest::Approx(2 * m.fps));
  for (int t = 0; t < 3; ++t) {
    CHECK((up.frames[2 * t].root_position - m.frames[t].root_position).norm() < 1e-12);
    CHECK(up.frames[2 * t].joint_values == m.frames[t].joint_values);
  }
  // The midpoint rotation is halfway along the arc between its neighbours.
  const Eigen::Quaterniond a = m.frames[0].root_rotation, bq = m.frames[1].root_rotation, mid = up.frames[1].root_rotation;
  CHECK(a.angularDistance(mid) == doctest::Approx(0.5 * a.angularDistance(bq)).epsilon(1e-9));
  CHECK(mid.angularDistance(bq) == doctest::Approx(0.5 * a.angularDistance(bq)).epsilon(1e-9));
  CHECK((up.frames[1].root_position - 0.5 * (m.frames[0].root_position + m.frames[1].root_position)).norm() < 1e-12);
  CHECK_THROWS_AS(resample_motion(c, m, 0.0), std::invalid_argument);
  if (!have_shared(kCmuWalk)) return;
  const Bvh cmu = read_bvh(shared_file(kCmuWalk));
  SkeletonOptions opt;
  opt.metres_per_unit = 0.0254 / 0.45;
  SkeletonCharacter cc(cmu, opt);
  const Motion mc = cc.motion_from_bvh(cmu);
  const Motion down = resample_motion(cc, mc);
  CHECK(down.fps == 30.0);
  // 120 / 30 = 4 up to the file's rounded frame time (0.0083333 s), so frame k sits near 4k.
  CHECK(static_cast<double>(down.frames.size()) == doctest::Approx(mc.duration() * 30.0 + 1).epsilon(0.01));
  CHECK(std::fabs(down.duration() - mc.duration()) < 1.0 / 30.0);
  for (size_t k = 0; k < down.frames.size(); k += 25) {
    const double src = k * mc.fps / 30.0;
    const size_t i = static_cast<size_t>(std::round(src));
    CHECK((down.frames[k].root_position - mc.frames[i].root_position).norm() < 0.02);
  }
}
