// The .mfm model file (infer/model_file.h) through the C API: a written file loads (read and
// mapped), and each kind of damage gives its own status and a message naming the file and the
// problem: missing file (MF_ERR_IO), not a model file, another format version, truncation and a
// flipped payload byte (MF_ERR_BAD_FILE: magic / version / size / checksum); hostile headers and
// meta (issue #18: offsets that wrap around, shapes whose element count overflows, a window that
// would size a terabyte arena) are MF_ERR_BAD_FILE too, before anything is read or allocated.
#include <doctest/doctest.h>
#include <xxhash.h>

#include <cstdio>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <string>
#include <vector>

#include "infer/model_file.h"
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

mf_status open_status(const std::string& path, uint32_t flags = 0) {
  mf_retargeter* r = nullptr;
  const mf_status st = mf_retargeter_open(path.c_str(), 1, flags, &r);
  mf_retargeter_close(r);
  return st;
}

uint64_t get_u64(const std::vector<char>& b, size_t at) {
  uint64_t v;
  std::memcpy(&v, b.data() + at, 8);
  return v;
}
void put_u64(std::vector<char>& b, size_t at, uint64_t v) { std::memcpy(b.data() + at, &v, 8); }

// The file with its meta JSON replaced by `meta` (at most the old meta's length: padded with
// spaces so that every offset stays) and the payload checksum recomputed.
std::vector<char> with_meta(const std::vector<char>& file, const nlohmann::json& meta) {
  std::vector<char> b = file;
  const uint64_t mo = get_u64(b, 24), mb = get_u64(b, 32);
  const std::string text = meta.dump();
  REQUIRE(text.size() <= mb);
  std::memset(b.data() + mo, ' ', mb);
  std::memcpy(b.data() + mo, text.data(), text.size());
  put_u64(b, 48, XXH64(b.data() + 64, b.size() - 64, 0));
  return b;
}
nlohmann::json meta_of(const std::vector<char>& file) {
  const uint64_t mo = get_u64(file, 24), mb = get_u64(file, 32);
  return nlohmann::json::parse(file.data() + mo, file.data() + mo + mb);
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

TEST_CASE("model file: a meta offset and length that wrap around 2^64 are refused, read and mapped") {
  const std::string p = mf::test::tiny_model_path("wrap");
  mf::test::write_tiny_model(p);
  std::vector<char> b = slurp(p);
  // offset 2^64 - 8 and length 16: their sum wraps to 8, which the old check took as inside the
  // file, and the meta parser then read 8 bytes before the buffer. The header is outside the
  // checksum, so nothing else changes.
  put_u64(b, 24, ~uint64_t{0} - 7);
  put_u64(b, 32, 16);
  spit(p, b);
  for (uint32_t flags : {0u, unsigned(MF_OPEN_MMAP)}) {
    CHECK(open_status(p, flags) == MF_ERR_BAD_FILE);
    CHECK(contains(mf_last_error(), "meta / data offsets outside the file"));
    CHECK(contains(mf_last_error(), p.c_str()));
  }
  std::filesystem::remove(p);
}

TEST_CASE("model file: a tensor shape whose element count overflows is refused naming the tensor") {
  const std::string p = mf::test::tiny_model_path("shape");
  mf::test::write_tiny_model(p);
  const std::vector<char> good = slurp(p);
  nlohmann::json meta = meta_of(good);
  meta.erase("sides");  // room for the longer shape (ModelFile reads the tensor table first)
  nlohmann::json& t = meta["tensors"][0];
  const std::string name = t["name"].get<std::string>();
  // 2^62 x 4 x 4 bytes = 2^66 wraps to 0: the old product overflowed (undefined behaviour) and
  // could match a "bytes" of 0.
  t["shape"] = {int64_t{1} << 62, 4};
  t["bytes"] = 0;
  spit(p, with_meta(good, meta));
  CHECK(open_status(p) == MF_ERR_BAD_FILE);
  CHECK(contains(mf_last_error(), ("tensor " + name + ": shape").c_str()));
  CHECK(contains(mf_last_error(), "more elements than the file has bytes"));
  std::filesystem::remove(p);
}

TEST_CASE("model file: a window above 65536 frames is refused before the arena is sized from it") {
  // 14 halvings: a consistent model (every conv and activation checks out) whose window is
  // 8 x 2^14 = 131072 frames; the arena grows with the window, and a file of a few KB could
  // declare 2^40 frames the same way.
  mf::test::TinyModelOptions o;
  o.d_src = 2, o.d_tgt = 2, o.width = 2, o.code_dim = 2, o.nb_code = 4, o.depth = 0;
  o.down_t = 13;
  const std::string p = mf::test::tiny_model_path("window");
  mf::test::write_tiny_model(p, o);
  CHECK(open_status(p) == MF_OK);  // 65536 frames: the largest window a file may declare
  o.down_t = 14;
  mf::test::write_tiny_model(p, o);
  CHECK(open_status(p) == MF_ERR_BAD_FILE);
  CHECK(contains(mf_last_error(), "meta field 'window' is 131072 frames, expected 1 to 65536"));
  std::filesystem::remove(p);
}
