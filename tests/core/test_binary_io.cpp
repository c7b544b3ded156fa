// core/binary_io: the framed file every binary format of the engine uses (datasets, checkpoints,
// the .npz writer): its byte layout, the atomic write and its stages, and the reader's checks.
#include <doctest/doctest.h>

#include <unistd.h>
#include <xxhash.h>

#include <cstring>
#include <filesystem>
#include <fstream>
#include <iterator>
#include <stdexcept>
#include <string>
#include <vector>

#include "core/binary_io.h"
#include "tests/support/temp_dir.h"

namespace fs = std::filesystem;
using namespace mf::io;

namespace {

std::string slurp(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  return std::string(std::istreambuf_iterator<char>(in), std::istreambuf_iterator<char>());
}

void two_sections(ByteSink& out) {
  write_section(out, section_tag("ONE_"), [](ByteSink& o) {
    o.u32(7);
    o.str("seven");
  });
  write_section(out, section_tag("TWO_"), [](ByteSink& o) { o.f64(2.5); });
}

uint64_t u64_at(const std::string& b, size_t at) {
  uint64_t v;
  std::memcpy(&v, b.data() + at, 8);
  return v;
}

}  // namespace

TEST_CASE("binary_io: a framed file has the documented layout, byte for byte") {
  mf::test::ScopedTempDir dir("mf_core_binary_io", "t");
  const std::string path = dir.file("a.bin");
  write_framed_file(path, "MFTEST01", 3, two_sections);
  const std::string b = slurp(path);
  // header 32 + section ONE_ (4 + 8 + 4 + 4 + 5) + section TWO_ (4 + 8 + 8) + trailer 8
  REQUIRE(b.size() == 32 + 25 + 20 + 8);
  CHECK(b.compare(0, 8, "MFTEST01") == 0);
  uint32_t version, flags;
  std::memcpy(&version, b.data() + 8, 4);
  std::memcpy(&flags, b.data() + 12, 4);
  CHECK(version == 3);
  CHECK(flags == 0);
  CHECK(u64_at(b, 16) == b.size());
  CHECK(u64_at(b, 24) == XXH3_64bits(b.data(), 24));
  CHECK(u64_at(b, b.size() - 8) == XXH3_64bits(b.data(), b.size() - 8));
  CHECK(b.compare(32, 4, "ONE_") == 0);
  CHECK(u64_at(b, 36) == 13);

  // The pieces (header, sections, trailer) give the same bytes as write_framed_file.
  const std::string path2 = dir.file("b.bin");
  CountingSink count;
  two_sections(count);
  std::vector<std::string> stages;
  {
    AtomicFileWriter out(path2);
    write_frame_header(out, "MFTEST01", 3, count.count);
    two_sections(out);
    finish_framed_file(out, [&](const char* s) {
      stages.push_back(s);
      // "synced": not yet at its path; "renamed": there, complete.
      CHECK(fs::exists(path2) == (stages.back() == "renamed"));
    });
  }
  CHECK(slurp(path2) == b);
  CHECK(stages == std::vector<std::string>{"synced", "renamed"});
  CHECK(!fs::exists(path2 + ".tmp." + std::to_string(::getpid())));

  // Read back: sections in order, payloads bounded.
  const FramedFile f = read_framed_file(path, "MFTEST01", 1, 3);
  CHECK(f.version == 3);
  ByteReader body(f.bytes.data(), f.body_begin(), f.body_end(), "test");
  Section one = next_section(body);
  CHECK(section_tag_name(one.tag) == "ONE_");
  CHECK(one.payload.u32("n") == 7);
  CHECK(one.payload.str("s") == "seven");
  CHECK(one.payload.at_end());
  Section two = next_section(body);
  CHECK(two.payload.f64("x") == 2.5);
  CHECK(body.at_end());
}

TEST_CASE("binary_io: a failed write leaves the previous file and no temporary behind") {
  mf::test::ScopedTempDir dir("mf_core_binary_io", "t");
  const std::string path = dir.file("keep.bin");
  write_framed_file(path, "MFTEST01", 1, two_sections);
  const std::string before = slurp(path);
  CHECK_THROWS_AS(write_framed_file(path, "MFTEST01", 1,
                                    [](ByteSink& o) {
                                      o.u32(1);
                                      if (dynamic_cast<AtomicFileWriter*>(&o)) throw std::runtime_error("disk gone");
                                    }),
                  std::runtime_error);
  CHECK(slurp(path) == before);
  // A stage hook that throws before the rename (a simulated crash there) changes nothing either.
  {
    AtomicFileWriter out(path);
    write_frame_header(out, "MFTEST01", 1, 0);
    CHECK_THROWS(finish_framed_file(out, [](const char* s) {
      if (std::string(s) == "synced") throw std::runtime_error("killed");
    }));
  }
  CHECK(slurp(path) == before);
  for (const auto& e : fs::directory_iterator(dir.path)) CHECK(e.path().filename() == "keep.bin");
  // A body whose two passes disagree is a programming error, refused before anything lands.
  int calls = 0;
  CHECK_THROWS_AS(write_framed_file(path, "MFTEST01", 1, [&](ByteSink& o) { o.u32(++calls); if (calls == 2) o.u32(0); }),
                  std::logic_error);
  CHECK(slurp(path) == before);
}

TEST_CASE("binary_io: the reader names the file and the check that failed") {
  mf::test::ScopedTempDir dir("mf_core_binary_io", "t");
  const std::string path = dir.file("r.bin");
  write_framed_file(path, "MFTEST01", 2, two_sections);
  const std::string good = slurp(path);
  auto expect = [&](const std::string& bytes, FramedFileError::Kind kind, const std::string& text) {
    {
      std::ofstream out(path, std::ios::binary | std::ios::trunc);
      out << bytes;
    }
    try {
      read_framed_file(path, "MFTEST01", 1, 2, "test file 'r.bin'");
      FAIL("no error for: " << text);
    } catch (const FramedFileError& e) {
      INFO(e.what());
      CHECK(e.kind() == kind);
      CHECK(std::string(e.what()).find("test file 'r.bin'") == 0);
      CHECK(std::string(e.what()).find(text) != std::string::npos);
    }
  };
  expect("MFOTHER1" + good.substr(8), FramedFileError::Kind::BadMagic, "bad magic");
  expect(good.substr(0, 20), FramedFileError::Kind::Truncated, "file ends at byte 20");
  expect(good.substr(0, good.size() - 1), FramedFileError::Kind::Truncated, "truncated");
  expect(good + "x", FramedFileError::Kind::Corrupt, "trailing bytes");
  std::string flipped = good;
  flipped[40] ^= 1;
  expect(flipped, FramedFileError::Kind::Corrupt, "checksum mismatch");
  flipped = good;
  flipped[17] ^= 1;
  expect(flipped, FramedFileError::Kind::Corrupt, "header checksum mismatch");
  {
    std::ofstream out(path, std::ios::binary | std::ios::trunc);
    out << good;
  }
  CHECK_THROWS_AS(read_framed_file(path, "MFTEST01", 3, 4), FramedFileError);

  // Bounds-checked reads: an overrun names what was being read.
  const char bytes[4] = {1, 0, 0, 0};
  ByteReader r(bytes, 0, 4, "buf");
  CHECK(r.u32("count") == 1);
  try {
    r.u64("length");
    FAIL("no overrun");
  } catch (const FramedFileError& e) {
    CHECK(e.kind() == FramedFileError::Kind::Corrupt);
    CHECK(std::string(e.what()).find("length") != std::string::npos);
  }
}
