// Motion files for the viewer (view_inputs.h).
#include "viz/view_inputs.h"

#include <algorithm>
#include <cctype>
#include <filesystem>
#include <fstream>
#include <sstream>
#include <stdexcept>
#include <vector>

#include "kinematics/formats/bvh.h"
#include "kinematics/character/mjcf_character.h"
#include "kinematics/character/qpos_csv.h"
#include "kinematics/character/skeleton_character.h"

namespace mf::viz {

namespace fs = std::filesystem;

namespace {

std::string extension_lower(const std::string& path) {
  std::string ext = fs::path(path).extension().string();
  for (char& c : ext) c = static_cast<char>(std::tolower(static_cast<unsigned char>(c)));
  return ext;
}

// The header of a CSV file: its column names, `time` dropped.
std::vector<std::string> csv_header_columns(const std::string& path) {
  std::ifstream f(path);
  if (!f) throw std::runtime_error(path + ": cannot open");
  std::string line;
  if (!std::getline(f, line)) throw std::runtime_error(path + " line 1: empty file, expected a qpos CSV header");
  if (!line.empty() && line.back() == '\r') line.pop_back();
  std::vector<std::string> cols;
  std::stringstream ss(line);
  for (std::string c; std::getline(ss, c, ',');) {
    if (c != "time") cols.push_back(c);
  }
  return cols;
}

}  // namespace

kin::Motion read_view_motion(const kin::LoadedCharacter& lc, const std::string& path) {
  const std::string ext = extension_lower(path);
  if (const auto* sc = dynamic_cast<const kin::SkeletonCharacter*>(lc.character.get())) {
    if (ext != ".bvh")
      throw std::runtime_error(path + ": character '" + lc.character->name() + "' is a BVH skeleton, expected a .bvh motion");
    return sc->motion_from_bvh(kin::read_bvh(path));
  }
  if (const auto* mc = dynamic_cast<const kin::MjcfCharacter*>(lc.character.get())) {
    if (ext != ".csv")
      throw std::runtime_error(path + ": character '" + lc.character->name() + "' is an MJCF model, expected a qpos .csv motion");
    return kin::read_motion_qpos_csv(path, *mc);
  }
  throw std::runtime_error(path + ": cannot read motions for character '" + lc.character->name() + "'");
}

std::string infer_motion_character(const std::string& path, const kin::SpecSearchPaths& search) {
  const std::string ext = extension_lower(path);
  if (ext == ".bvh") return "human";
  if (ext != ".csv")
    throw std::runtime_error(path + ": cannot tell the character of a '" + ext +
                             "' file (expected .bvh or a qpos .csv); give --source-character");
  const std::vector<std::string> header = csv_header_columns(path);
  std::vector<std::string> sorted_header = header;
  std::sort(sorted_header.begin(), sorted_header.end());
  for (const char* name : {"small-humanoid", "quadruped-arm", "t1", "spot"}) {
    try {
      const kin::LoadedCharacter lc = kin::load_character_by_name(name, search);
      const auto* mc = dynamic_cast<const kin::MjcfCharacter*>(lc.character.get());
      if (!mc) continue;
      std::vector<std::string> cols = kin::qpos_column_names(mc->model());
      std::sort(cols.begin(), cols.end());
      if (cols == sorted_header) return name;
    } catch (const std::exception&) {
      // A built-in whose model is not available here (t1 and spot need --models-root): not a match.
    }
  }
  throw std::runtime_error(path + ": its columns match none of the built-in robots (small-humanoid, quadruped-arm, t1, "
                           "spot with --models-root); give --source-character");
}

}  // namespace mf::viz
