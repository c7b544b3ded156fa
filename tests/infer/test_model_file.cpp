// The .mfm model file (infer/model_file.h) through the C API: a written file loads (read and
// mapped), and each kind of damage gives its own status and a message naming the file and the
// problem: missing file (MF_ERR_IO), not a model file, another format version, truncation and a
// flipped payload byte (MF_ERR_BAD_FILE: magic / version / size / checksum).
#include <doctest/doctest.h>

#include <cstdio>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <string>
#include <vector>

#include "infer/moreflow.h"
#include "tests/infer/tiny_model.h"

namespace {

std::vector<char> slurp(const std::string& p) {
  std::ifstream in(p, std::ios::binary);
  return std::vector<char>((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
}
void spit(const std::string& p, const std::vector<char>& b) {
  std::ofstream out(p, std::ios::binary | std::ios::trunc);
  out.write(b.data(), std::streamsize(b.size()));
}
bool contains(const char* msg, const char* what) { return std::strstr(msg, what) != nullptr; }

mf_status open_status(const std::string& path) {
  mf_retargeter* r = nullptr;
  const mf_status st = mf_retargeter_open(path.c_str(), 1, 0, &r);
  mf_retargeter_close(r);
  return st;
}

}  // namespace

TEST_CASE("model file: a written file loads read and mapped and leaves no temp file") {
  const std::string p = mf::test::tiny_model_path("ok");
  mf::test::write_tiny_model(p);
  // Nothing but the file itself is left in its folder (the writer's "<path>.tmp.<pid>" is gone).
  for (const auto& e : std::filesystem::directory_iterator(std::filesystem::path(p).parent_path()))
    CHECK(e.path().string().rfind(p + ".tmp", 0) != 0);
  for (uint32_t flags : {0u, unsigned(MF_OPEN_MMAP)}) {
    mf_retargeter* r = nullptr;
    REQUIRE(mf_retargeter_open(p.c_str(), 1, flags, &r) == MF_OK);
    int64_t wb = -1, ab = -1, fb = -1;
    CHECK(mf_retargeter_memory(r, &wb, &ab, &fb) == MF_OK);
    CHECK(fb == int64_t(std::filesystem::file_size(p)));
    CHECK(ab > 0);
    if (flags & MF_OPEN_MMAP) CHECK(wb < fb);  // the mapped weights are not counted as held
    else CHECK(wb >= fb);
    mf_retargeter_close(r);
  }
  std::filesystem::remove(p);
}

TEST_CASE("model file: a missing file is MF_ERR_IO naming the path") {
  const std::string p = mf::test::tiny_model_path("missing");
  CHECK(open_status(p) == MF_ERR_IO);
  CHECK(contains(mf_last_error(), p.c_str()));
}

TEST_CASE("model file: bad magic / version / truncation / checksum are MF_ERR_BAD_FILE with their reason") {
  const std::string p = mf::test::tiny_model_path("bad");
  mf::test::write_tiny_model(p);
  const std::vector<char> good = slurp(p);
  REQUIRE(good.size() > 200);

  std::vector<char> b = good;
  b[0] = 'X';
  spit(p, b);
  CHECK(open_status(p) == MF_ERR_BAD_FILE);
  CHECK(contains(mf_last_error(), "magic"));

  b = good;
  b[8] = 9;  // version field
  spit(p, b);
  CHECK(open_status(p) == MF_ERR_BAD_FILE);
  CHECK(contains(mf_last_error(), "version 9"));

  b = good;
  b.resize(b.size() - 100);
  spit(p, b);
  CHECK(open_status(p) == MF_ERR_BAD_FILE);
  CHECK(contains(mf_last_error(), "truncated"));

  b = good;
  b[b.size() - 5] ^= 0x40;  // a weight byte
  spit(p, b);
  CHECK(open_status(p) == MF_ERR_BAD_FILE);
  CHECK(contains(mf_last_error(), "checksum"));

  b.assign(good.begin(), good.begin() + 10);  // shorter than the header
  spit(p, b);
  CHECK(open_status(p) == MF_ERR_BAD_FILE);

  spit(p, good);  // and the intact bytes load again (the checks above are not always-fail)
  CHECK(open_status(p) == MF_OK);
  std::filesystem::remove(p);
}
