// The real data beside the repo (../shared/data: capture clips, robot models) and the repo's own
// character specs, as the kinematics suites reach them. A test that needs a shared file asks
// have_shared() first, which skips with a message when the folder is not checked out.
#pragma once
#include <doctest/doctest.h>

#include <filesystem>
#include <string>

namespace mf::test {

inline const char* const kBandaiWalk = "mocap/bandai_namco/locomotion/dataset-1_walk_normal_001.bvh";
inline const char* const kCmuWalk = "mocap/cmu_mb/locomotion/02_01.bvh";

inline std::string shared_file(const std::string& rel) { return std::string(MF_SHARED_DATA_DIR) + "/" + rel; }

inline bool have_shared(const std::string& rel) {
  if (std::filesystem::exists(shared_file(rel))) return true;
  MESSAGE("skipped: " << shared_file(rel) << " is absent (the shared data folder ../shared/data is not checked out)");
  return false;
}

// assets/characters of this source tree.
inline std::filesystem::path characters_dir() {
  return std::filesystem::path(MF_SOURCE_DIR) / "assets" / "characters";
}

// True when `part` occurs in `s` (error-message checks).
inline bool contains(const std::string& s, const std::string& part) { return s.find(part) != std::string::npos; }

}  // namespace mf::test
