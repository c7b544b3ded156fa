// A scratch directory for one test: "<system temp>/<prefix>_<tag>_<pid>", emptied when made and
// removed when the object goes out of scope (the test suites share it so that each file does not
// carry its own copy).
#pragma once
#include <unistd.h>

#include <filesystem>
#include <string>
#include <system_error>

namespace mf::test {

struct ScopedTempDir {
  std::filesystem::path path;
  // create = false leaves the (emptied) path absent, for code that must create it itself.
  ScopedTempDir(const std::string& prefix, const std::string& tag, bool create = true) {
    path = std::filesystem::temp_directory_path() / (prefix + "_" + tag + "_" + std::to_string(::getpid()));
    std::filesystem::remove_all(path);
    if (create) std::filesystem::create_directories(path);
  }
  ~ScopedTempDir() {
    std::error_code ec;
    std::filesystem::remove_all(path, ec);
  }
  ScopedTempDir(const ScopedTempDir&) = delete;
  ScopedTempDir& operator=(const ScopedTempDir&) = delete;
  std::string file(const std::string& name) const { return (path / name).string(); }
};

}  // namespace mf::test
