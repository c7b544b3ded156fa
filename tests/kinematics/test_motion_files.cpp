// Character's motion files and frame rows (character.h: motion_file_format, read/write_motion_file,
// motion_row_columns, motion_to_rows / motion_from_rows) on every built-in character: rows round
// trip through the rows themselves and through the native file (BVH for the skeletons, qpos CSV
// for the robots), the file holds exactly the File rows, the raw track is the dataset's layout,
// and a malformed file throws naming the file and the line.
#include <doctest/doctest.h>

#include <unistd.h>

#include <algorithm>
#include <cmath>
#include <filesystem>
#include <functional>
#include <fstream>
#include <string>
#include <vector>

#include "kinematics/formats/bvh.h"
#include "kinematics/dataset/dataset.h"
#include "kinematics/character/mjcf_character.h"
#include "kinematics/character/qpos_csv.h"
#include "kinematics/character/spec.h"
#include "tests/kinematics/kin_test_motions.h"
#include "tests/support/check.h"
#include "tests/support/shared_data.h"

using namespace mf;
using namespace mf::kin;
namespace fs = std::filesystem;

using mf::test::contains;

namespace {

// A fresh folder under the temp dir, removed at scope exit.
struct TempFolder {
  fs::path path;
  explicit TempFolder(const std::string& name)
      : path(fs::temp_directory_path() / ("mf_motion_files_" + name + "_" + std::to_string(::getpid()))) {
    fs::remove_all(path);
    fs::create_directories(path);
  }
  ~TempFolder() { fs::remove_all(path); }
  std::string file(const std::string& name) const { return (path / name).string(); }
};

// World positions of every body of every frame: [frames * bodies].
std::vector<Eigen::Vector3d> world_positions(const Character& c, const Motion& m) {
  std::vector<Eigen::Vector3d> out;
  BodyFrames f;
  for (const Pose& p : m.frames) {
    c.forward_kinematics(p, f);
    out.insert(out.end(), f.position.begin(), f.position.end());
  }
  return out;
}

double max_distance(const std::vector<Eigen::Vector3d>& a, const std::vector<Eigen::Vector3d>& b) {
  REQUIRE(a.size() == b.size());
  double d = 0;
  for (size_t i = 0; i < a.size(); ++i) d = std::max(d, (a[i] - b[i]).norm());
  return d;
}

std::string message_of(const std::function<void()>& f) {
  try {
    f();
  } catch (const std::exception& e) {
    return e.what();
  }
  return "";
}


const char* const kCharacters[] = {"human", "half-human", "small-humanoid", "quadruped-arm"};
bool is_skeleton(const std::string& name) { return name == "human" || name == "half-human"; }

}  // namespace

TEST_CASE("motion files: format, extension and row columns of every built-in character") {
  for (const char* name : kCharacters) {
    INFO(name);
    const LoadedCharacter lc = load_character_by_name(name);
    const Character& c = *lc.character;
    const bool bvh = is_skeleton(name);
    CHECK(c.motion_file_format() == (bvh ? MotionFileFormat::Bvh : MotionFileFormat::QposCsv));
    CHECK(std::string(motion_file_extension(c.motion_file_format())) == (bvh ? ".bvh" : ".csv"));
    CHECK(std::string(motion_file_format_name(c.motion_file_format())) == (bvh ? "BVH" : "qpos CSV"));
    const std::vector<std::string> columns = c.motion_row_columns();
    REQUIRE(!columns.empty());
    if (bvh) {
      CHECK(contains(columns.front(), "."));  // "<joint>.<channel>"
    } else {
      CHECK(columns.front() == "root_x");
    }
    // The dataset's raw track is the character's rows.
    const RawTrackLayout raw = raw_track_layout_of(c);
    CHECK(raw.kind == (bvh ? RawTrackKind::BvhChannels : RawTrackKind::Qpos));
    CHECK(raw.columns == columns);
  }
}

TEST_CASE("motion files: rows round trip through motion_from_rows and the native file, every built-in character") {
  // Tolerances: rows -> poses -> rows passes BVH rows through Euler angles <-> quaternions
  // (about 1e-12 degrees) and qpos through the pose map (exact up to quaternion normalisation);
  // 1e-9 in row units and 1e-9 m in world positions hold with a wide margin.
  TempFolder dir("round_trip");
  for (const char* name : kCharacters) {
    INFO(name);
    const LoadedCharacter lc = load_character_by_name(name);
    const Character& c = *lc.character;
    const Motion m = test_motions::robot_walk(c, 24, 30.0);
    const size_t width = c.motion_row_columns().size();
    for (const MotionRows enc : {MotionRows::File, MotionRows::RawTrack}) {
      INFO((enc == MotionRows::File ? "File rows" : "RawTrack rows"));
      const std::vector<double> rows = c.motion_to_rows(m, enc);
      REQUIRE(rows.size() == width * m.frames.size());
      const Motion back = c.motion_from_rows(rows.data(), static_cast<int>(m.frames.size()), m.fps, enc, "rows");
      CHECK(back.fps == m.fps);
      REQUIRE(back.frames.size() == m.frames.size());
      CHECK(max_distance(world_positions(c, back), world_positions(c, m)) < 1e-9);
      const std::vector<double> again = c.motion_to_rows(back, enc);
      CHECK_ALLCLOSE_ARRAYS(again.data(), rows.data(), static_cast<int64_t>(rows.size()), 1e-9, 0.0);
    }
    // The native file holds exactly the File rows, and reads back to the motion.
    const std::string path = dir.file(std::string(name) + motion_file_extension(c.motion_file_format()));
    c.write_motion_file(m, path);
    const std::vector<double> rows = c.motion_to_rows(m, MotionRows::File);
    if (c.motion_file_format() == MotionFileFormat::Bvh) {
      CHECK(read_bvh(path).values == rows);
    } else {
      const std::vector<std::string> columns = c.motion_row_columns();
      CHECK(qpos_column_names(load_mjcf_model(name)) == columns);
      CHECK(read_qpos_csv(path, load_mjcf_model(name)).qpos == rows);
    }
    const Motion read = c.read_motion_file(path);
    CHECK(read.fps == doctest::Approx(m.fps).epsilon(1e-6));
    REQUIRE(read.frames.size() == m.frames.size());
    CHECK(max_distance(world_positions(c, read), world_positions(c, m)) < 1e-9);
  }
}

TEST_CASE("motion files: a half-human's File rows are at its true size, its RawTrack rows at the skeleton file's") {
  // half-human = human.bvh with every length times 0.5: the root translation channels of the
  // raw track (skeleton file units) are twice the File rows' (what a BVH reader sees).
  const LoadedCharacter lc = load_character_by_name("half-human");
  const Character& c = *lc.character;
  const Motion m = test_motions::robot_walk(c, 5, 30.0);
  const std::vector<std::string> columns = c.motion_row_columns();
  const std::vector<double> file = c.motion_to_rows(m, MotionRows::File), raw = c.motion_to_rows(m, MotionRows::RawTrack);
  int positions = 0;
  for (size_t k = 0; k < columns.size(); ++k)
    if (contains(columns[k], "position") && std::abs(file[k]) > 1e-6) {
      CHECK(raw[k] == doctest::Approx(2.0 * file[k]).epsilon(1e-9));
      ++positions;
    }
  CHECK(positions > 0);
}

TEST_CASE("motion files: a malformed file throws naming the file and the line") {
  TempFolder dir("malformed");
  {  // BVH: the human skeleton with a MOTION block whose second frame has a word for a number.
    const LoadedCharacter lc = load_character_by_name("human");
    const Character& c = *lc.character;
    const std::string good = dir.file("good.bvh"), bad = dir.file("bad.bvh");
    c.write_motion_file(test_motions::robot_walk(c, 2, 30.0), good);
    std::ifstream in(good);
    std::vector<std::string> lines;
    for (std::string l; std::getline(in, l);) lines.push_back(l);
    REQUIRE(lines.size() > 3);
    lines.back() = "0 walk" + lines.back().substr(lines.back().find(' '));  // the last frame row
    std::ofstream out(bad);
    for (const std::string& l : lines) out << l << "\n";
    out.close();
    const std::string msg = message_of([&] { c.read_motion_file(bad); });
    INFO(msg);
    CHECK(contains(msg, bad + ":" + std::to_string(lines.size()) + ":"));
  }
  {  // qpos CSV: a row with one field too few.
    const LoadedCharacter lc = load_character_by_name("small-humanoid");
    const Character& c = *lc.character;
    const std::string good = dir.file("good.csv"), bad = dir.file("bad.csv");
    c.write_motion_file(test_motions::robot_walk(c, 3, 30.0), good);
    std::ifstream in(good);
    std::vector<std::string> lines;
    for (std::string l; std::getline(in, l);) lines.push_back(l);
    REQUIRE(lines.size() == 4);  // header + 3 frames
    lines[2] = lines[2].substr(0, lines[2].rfind(','));
    std::ofstream out(bad);
    for (const std::string& l : lines) out << l << "\n";
    out.close();
    const std::string msg = message_of([&] { c.read_motion_file(bad); });
    INFO(msg);
    CHECK(contains(msg, bad + " line 3: expected"));
  }
  {  // Either format: a missing file names it.
    const LoadedCharacter lc = load_character_by_name("quadruped-arm");
    CHECK(contains(message_of([&] { lc.character->read_motion_file(dir.file("absent.csv")); }), dir.file("absent.csv")));
  }
}
