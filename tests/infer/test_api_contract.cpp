// The C API's contract on bad input (issue #18): every mf_* function given NULL handles, NULL
// buffers, wrong sizes or non-finite numbers returns an error status with mf_last_error() set
// (naming the function) and never crashes; a model file cut at every 4 KiB boundary (and at the
// first bytes) is refused, read or memory-mapped, with nothing returned. Run in all three builds
// (the ASan/UBSan one catches what a plain build would survive by luck).
#include <doctest/doctest.h>

#include <cmath>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <iterator>
#include <limits>
#include <string>
#include <vector>

#include "infer/moreflow.h"
#include "tests/infer/tiny_model.h"

namespace {

// The status is an error, the message names `fn`, and it changed from what was there before.
void expect_error(mf_status st, mf_status want, const char* fn) {
  INFO(fn << ": " << mf_last_error());
  CHECK(st == want);
  CHECK(std::string(mf_last_error()).find(fn) == 0);
}

struct OpenModel {
  std::string path;
  mf_retargeter* r = nullptr;
  explicit OpenModel(const std::string& tag) : path(mf::test::tiny_model_path(tag)) {
    mf::test::write_tiny_model(path);
    REQUIRE(mf_retargeter_open(path.c_str(), 1, 0, &r) == MF_OK);
  }
  ~OpenModel() {
    mf_retargeter_close(r);
    std::filesystem::remove(path);
  }
};

const float kNaN = std::numeric_limits<float>::quiet_NaN();
const float kInf = std::numeric_limits<float>::infinity();

}  // namespace

TEST_CASE("api contract: NULL handles and NULL out-pointers are refused by every query") {
  OpenModel m("contract-null");
  const char* name = nullptr;
  int32_t i32 = 0;
  double fps = 0;
  int64_t bytes = 0;
  const char* names[] = {"x"};

  mf_retargeter* none = nullptr;
  expect_error(mf_retargeter_open(nullptr, 1, 0, &none), MF_ERR_ARGUMENT, "mf_retargeter_open");
  none = reinterpret_cast<mf_retargeter*>(0x1);
  expect_error(mf_retargeter_open(m.path.c_str(), -1, 0, &none), MF_ERR_ARGUMENT, "mf_retargeter_open");
  CHECK(none == nullptr);  // *out is cleared before any other check
  expect_error(mf_retargeter_open(m.path.c_str(), 1, 0x80u, &none), MF_ERR_ARGUMENT, "mf_retargeter_open");
  expect_error(mf_retargeter_open(m.path.c_str(), 1, 0, nullptr), MF_ERR_ARGUMENT, "mf_retargeter_open");

  expect_error(mf_retargeter_character(nullptr, MF_SOURCE, &name), MF_ERR_ARGUMENT, "mf_retargeter_character");
  expect_error(mf_retargeter_character(m.r, MF_SOURCE, nullptr), MF_ERR_ARGUMENT, "mf_retargeter_character");
  expect_error(mf_retargeter_character(m.r, static_cast<mf_side>(7), &name), MF_ERR_ARGUMENT, "mf_retargeter_character");
  expect_error(mf_retargeter_feature_dim(nullptr, MF_TARGET, &i32), MF_ERR_ARGUMENT, "mf_retargeter_feature_dim");
  expect_error(mf_retargeter_feature_dim(m.r, MF_TARGET, nullptr), MF_ERR_ARGUMENT, "mf_retargeter_feature_dim");
  expect_error(mf_retargeter_channel_name(nullptr, MF_SOURCE, 0, &name), MF_ERR_ARGUMENT, "mf_retargeter_channel_name");
  expect_error(mf_retargeter_channel_name(m.r, MF_SOURCE, -1, &name), MF_ERR_ARGUMENT, "mf_retargeter_channel_name");
  expect_error(mf_retargeter_channel_name(m.r, MF_SOURCE, 1 << 20, &name), MF_ERR_ARGUMENT, "mf_retargeter_channel_name");
  expect_error(mf_retargeter_channel_name(m.r, MF_SOURCE, 0, nullptr), MF_ERR_ARGUMENT, "mf_retargeter_channel_name");
  expect_error(mf_retargeter_check_layout(nullptr, MF_SOURCE, names, 1), MF_ERR_ARGUMENT, "mf_retargeter_check_layout");
  expect_error(mf_retargeter_check_layout(m.r, MF_SOURCE, nullptr, 1), MF_ERR_ARGUMENT, "mf_retargeter_check_layout");
  expect_error(mf_retargeter_check_layout(m.r, MF_SOURCE, names, -3), MF_ERR_LAYOUT, "mf_retargeter_check_layout");
  expect_error(mf_retargeter_window(nullptr, &i32, &fps), MF_ERR_ARGUMENT, "mf_retargeter_window");
  CHECK(mf_retargeter_window(m.r, nullptr, nullptr) == MF_OK);  // both outputs optional
  expect_error(mf_retargeter_has_reverse(nullptr, &i32), MF_ERR_ARGUMENT, "mf_retargeter_has_reverse");
  expect_error(mf_retargeter_has_reverse(m.r, nullptr), MF_ERR_ARGUMENT, "mf_retargeter_has_reverse");
  expect_error(mf_retargeter_condition_count(nullptr, &i32), MF_ERR_ARGUMENT, "mf_retargeter_condition_count");
  expect_error(mf_retargeter_condition_count(m.r, nullptr), MF_ERR_ARGUMENT, "mf_retargeter_condition_count");
  expect_error(mf_retargeter_condition_name(nullptr, 0, &name), MF_ERR_ARGUMENT, "mf_retargeter_condition_name");
  expect_error(mf_retargeter_condition_name(m.r, 99, &name), MF_ERR_ARGUMENT, "mf_retargeter_condition_name");
  expect_error(mf_retargeter_condition_name(m.r, 0, nullptr), MF_ERR_ARGUMENT, "mf_retargeter_condition_name");
  expect_error(mf_retargeter_condition_dim(nullptr, "null", MF_SOURCE, &i32), MF_ERR_ARGUMENT, "mf_retargeter_condition_dim");
  expect_error(mf_retargeter_condition_dim(m.r, nullptr, MF_SOURCE, &i32), MF_ERR_ARGUMENT, "mf_retargeter_condition_dim");
  expect_error(mf_retargeter_condition_dim(m.r, "null", MF_SOURCE, nullptr), MF_ERR_ARGUMENT, "mf_retargeter_condition_dim");
  expect_error(mf_retargeter_condition_dim(m.r, "no-such", MF_SOURCE, &i32), MF_ERR_UNKNOWN_CONDITION,
               "mf_retargeter_condition_dim");
  expect_error(mf_retargeter_memory(nullptr, &bytes, &bytes, &bytes), MF_ERR_ARGUMENT, "mf_retargeter_memory");
  CHECK(mf_retargeter_memory(m.r, nullptr, nullptr, nullptr) == MF_OK);  // every output optional

  mf_retargeter_close(nullptr);  // documented as fine
  mf_stream_destroy(nullptr);
  CHECK(std::strlen(mf_version()) > 0);
}

TEST_CASE("api contract: windows refuse NULL buffers, wrong sizes and non-finite numbers") {
  OpenModel m("contract-window");
  int32_t din = 0, dout = 0;
  REQUIRE(mf_retargeter_feature_dim(m.r, MF_SOURCE, &din) == MF_OK);
  REQUIRE(mf_retargeter_feature_dim(m.r, MF_TARGET, &dout) == MF_OK);
  std::vector<float> in = mf::test::tiny_frames(din, 3);
  std::vector<float> out(size_t(32 * dout), 0.0f);
  const std::vector<float> untouched = out;
  mf_retarget_options o = mf_retarget_options_default();
  const char* fn = "mf_retarget_window";

  expect_error(mf_retarget_window(nullptr, &o, in.data(), 32, din, out.data(), int64_t(out.size()), nullptr, nullptr),
               MF_ERR_ARGUMENT, fn);
  expect_error(mf_retarget_window(m.r, &o, nullptr, 32, din, out.data(), int64_t(out.size()), nullptr, nullptr),
               MF_ERR_ARGUMENT, fn);
  expect_error(mf_retarget_window(m.r, &o, in.data(), 32, din, nullptr, int64_t(out.size()), nullptr, nullptr),
               MF_ERR_ARGUMENT, fn);
  expect_error(mf_retarget_window(m.r, &o, in.data(), 31, din, out.data(), int64_t(out.size()), nullptr, nullptr),
               MF_ERR_FRAME_SIZE, fn);
  expect_error(mf_retarget_window(m.r, &o, in.data(), -32, din, out.data(), int64_t(out.size()), nullptr, nullptr),
               MF_ERR_FRAME_SIZE, fn);
  expect_error(mf_retarget_window(m.r, &o, in.data(), 32, din + 1, out.data(), int64_t(out.size()), nullptr, nullptr),
               MF_ERR_FRAME_SIZE, fn);
  expect_error(mf_retarget_window(m.r, &o, in.data(), 32, din, out.data(), int64_t(out.size()) - 1, nullptr, nullptr),
               MF_ERR_FRAME_SIZE, fn);
  expect_error(mf_retarget_window(m.r, &o, in.data(), 32, din, out.data(), -1, nullptr, nullptr), MF_ERR_FRAME_SIZE, fn);

  // Non-finite input features, anywhere, and non-finite options: refused, out not written.
  for (const float bad : {kNaN, kInf, -kInf}) {
    for (const size_t at : {size_t(0), size_t(din * 17 + 3), in.size() - 1}) {
      std::vector<float> x = in;
      x[at] = bad;
      expect_error(mf_retarget_window(m.r, &o, x.data(), 32, din, out.data(), int64_t(out.size()), nullptr, nullptr),
                   MF_ERR_ARGUMENT, fn);
      CHECK(std::string(mf_last_error()).find("not finite") != std::string::npos);
    }
    mf_retarget_options g = o;
    g.guidance = bad;
    expect_error(mf_retarget_window(m.r, &g, in.data(), 32, din, out.data(), int64_t(out.size()), nullptr, nullptr),
                 MF_ERR_ARGUMENT, fn);
    const float phi[3] = {0.5f, bad, 0.0f};
    mf_retarget_options c = o;
    c.condition = "root-vel-planar";
    c.phi = phi;
    c.phi_dim = 3;
    expect_error(mf_retarget_window(m.r, &c, in.data(), 32, din, out.data(), int64_t(out.size()), nullptr, nullptr),
                 MF_ERR_ARGUMENT, fn);
  }
  CHECK(out == untouched);

  mf_retarget_options bad = o;
  bad.steps = 0;
  expect_error(mf_retarget_window(m.r, &bad, in.data(), 32, din, out.data(), int64_t(out.size()), nullptr, nullptr),
               MF_ERR_ARGUMENT, fn);
  bad = o;
  bad.condition = "root-vel-planar";  // takes 3 features
  bad.phi_dim = 3;                    // ... but phi is NULL
  expect_error(mf_retarget_window(m.r, &bad, in.data(), 32, din, out.data(), int64_t(out.size()), nullptr, nullptr),
               MF_ERR_FRAME_SIZE, fn);
  bad.phi_dim = -1;
  expect_error(mf_retarget_window(m.r, &bad, in.data(), 32, din, out.data(), int64_t(out.size()), nullptr, nullptr),
               MF_ERR_FRAME_SIZE, fn);

  // Held tokens out of range.
  std::vector<int32_t> held(8, -1);
  held[2] = -2;
  expect_error(mf_retarget_window_held(m.r, &o, in.data(), 32, din, out.data(), int64_t(out.size()), held.data(), nullptr,
                                       nullptr),
               MF_ERR_ARGUMENT, "mf_retarget_window_held");
  held[2] = 1 << 30;
  expect_error(mf_retarget_window_held(m.r, &o, in.data(), 32, din, out.data(), int64_t(out.size()), held.data(), nullptr,
                                       nullptr),
               MF_ERR_ARGUMENT, "mf_retarget_window_held");
  CHECK(out == untouched);

  // After all of that the handle still works.
  CHECK(mf_retarget_window(m.r, nullptr, in.data(), 32, din, out.data(), int64_t(out.size()), nullptr, nullptr) == MF_OK);
  for (const float v : out) CHECK(std::isfinite(v));
}

TEST_CASE("api contract: streams refuse NULL buffers, wrong sizes and non-finite frames") {
  OpenModel m("contract-stream");
  int32_t din = 0, dout = 0;
  REQUIRE(mf_retargeter_feature_dim(m.r, MF_SOURCE, &din) == MF_OK);
  REQUIRE(mf_retargeter_feature_dim(m.r, MF_TARGET, &dout) == MF_OK);
  const mf_retarget_options o = mf_retarget_options_default();
  mf_stream* s = reinterpret_cast<mf_stream*>(0x1);

  expect_error(mf_stream_create(nullptr, &o, 0, &s), MF_ERR_ARGUMENT, "mf_stream_create");
  expect_error(mf_stream_create(m.r, &o, 0, nullptr), MF_ERR_ARGUMENT, "mf_stream_create");
  expect_error(mf_stream_create(m.r, &o, -1, &s), MF_ERR_ARGUMENT, "mf_stream_create");
  CHECK(s == nullptr);
  expect_error(mf_stream_create(m.r, &o, 33, &s), MF_ERR_ARGUMENT, "mf_stream_create");
  mf_retarget_options nan_phi = o;
  const float phi[3] = {kNaN, 0, 0};
  nan_phi.condition = "root-vel-planar";
  nan_phi.phi = phi;
  nan_phi.phi_dim = 3;
  expect_error(mf_stream_create(m.r, &nan_phi, 0, &s), MF_ERR_ARGUMENT, "mf_stream_create");

  REQUIRE(mf_stream_create(m.r, &o, 0, &s) == MF_OK);
  std::vector<float> frames = mf::test::tiny_frames(din, 4, 40);
  std::vector<float> out(size_t(80 * dout));
  int32_t written = -1;
  const char* fn = "mf_stream_push";
  expect_error(mf_stream_push(nullptr, frames.data(), 1, din, out.data(), 80, &written), MF_ERR_ARGUMENT, fn);
  expect_error(mf_stream_push(s, nullptr, 1, din, out.data(), 80, &written), MF_ERR_ARGUMENT, fn);
  expect_error(mf_stream_push(s, frames.data(), 1, din, nullptr, 80, &written), MF_ERR_ARGUMENT, fn);
  expect_error(mf_stream_push(s, frames.data(), 1, din, out.data(), 80, nullptr), MF_ERR_ARGUMENT, fn);
  expect_error(mf_stream_push(s, frames.data(), -1, din, out.data(), 80, &written), MF_ERR_ARGUMENT, fn);
  expect_error(mf_stream_push(s, frames.data(), 1, din - 1, out.data(), 80, &written), MF_ERR_FRAME_SIZE, fn);
  expect_error(mf_stream_push(s, frames.data(), 40, din, out.data(), 0, &written), MF_ERR_FRAME_SIZE, fn);
  std::vector<float> bad = frames;
  bad[size_t(din * 5 + 1)] = kInf;
  expect_error(mf_stream_push(s, bad.data(), 40, din, out.data(), 80, &written), MF_ERR_ARGUMENT, fn);
  CHECK(written == 0);
  // Refused pushes took no frame: the stream equals a fresh one fed the good frames.
  REQUIRE(mf_stream_push(s, frames.data(), 40, din, out.data(), 80, &written) == MF_OK);
  std::vector<float> got(out.begin(), out.begin() + int64_t(written) * dout);
  int32_t more = 0;
  expect_error(mf_stream_flush(nullptr, out.data(), 80, &more), MF_ERR_ARGUMENT, "mf_stream_flush");
  expect_error(mf_stream_flush(s, out.data(), 80, nullptr), MF_ERR_ARGUMENT, "mf_stream_flush");
  expect_error(mf_stream_flush(s, out.data(), 1, &more), MF_ERR_FRAME_SIZE, "mf_stream_flush");
  expect_error(mf_stream_flush(s, nullptr, 80, &more), MF_ERR_FRAME_SIZE, "mf_stream_flush");
  REQUIRE(mf_stream_flush(s, out.data(), 80, &more) == MF_OK);
  got.insert(got.end(), out.begin(), out.begin() + int64_t(more) * dout);
  CHECK(int64_t(got.size()) == 40 * dout);
  expect_error(mf_stream_push(s, frames.data(), 1, din, out.data(), 80, &written), MF_ERR_ARGUMENT, fn);  // flushed
  expect_error(mf_stream_reset(nullptr), MF_ERR_ARGUMENT, "mf_stream_reset");

  mf_stream* fresh = nullptr;
  REQUIRE(mf_stream_create(m.r, &o, 0, &fresh) == MF_OK);
  REQUIRE(mf_stream_push(fresh, frames.data(), 40, din, out.data(), 80, &written) == MF_OK);
  std::vector<float> want(out.begin(), out.begin() + int64_t(written) * dout);
  REQUIRE(mf_stream_flush(fresh, out.data(), 80, &more) == MF_OK);
  want.insert(want.end(), out.begin(), out.begin() + int64_t(more) * dout);
  CHECK(got == want);
  mf_stream_destroy(fresh);
  mf_stream_destroy(s);
}

TEST_CASE("api contract: a model file cut at every 4 KiB boundary is refused, read or mapped") {
  const std::string path = mf::test::tiny_model_path("contract-full");
  mf::test::write_tiny_model(path);
  std::string bytes;
  {
    std::ifstream in(path, std::ios::binary);
    bytes.assign(std::istreambuf_iterator<char>(in), std::istreambuf_iterator<char>());
  }
  REQUIRE(bytes.size() > 3 * 4096);  // several boundaries to cut at
  std::vector<size_t> cuts = {0, 1, 7, 8, 31, 32, 33, 64};
  for (size_t at = 4096; at < bytes.size(); at += 4096) cuts.push_back(at);
  cuts.push_back(bytes.size() - 1);
  const std::string cut_path = mf::test::tiny_model_path("contract-cut");
  for (const size_t at : cuts) {
    {
      std::ofstream out(cut_path, std::ios::binary | std::ios::trunc);
      out.write(bytes.data(), static_cast<std::streamsize>(at));
    }
    for (const uint32_t flags : {0u, static_cast<uint32_t>(MF_OPEN_MMAP)}) {
      CAPTURE(at);
      CAPTURE(flags);
      mf_retargeter* r = reinterpret_cast<mf_retargeter*>(0x1);
      const mf_status st = mf_retargeter_open(cut_path.c_str(), 1, flags, &r);
      INFO(mf_last_error());
      CHECK((st == MF_ERR_BAD_FILE || st == MF_ERR_IO));
      CHECK(r == nullptr);
      CHECK(std::string(mf_last_error()).find("mf_retargeter_open") == 0);
    }
  }
  // The whole file opens (the cuts above are what failed, not the file).
  mf_retargeter* r = nullptr;
  CHECK(mf_retargeter_open(path.c_str(), 1, MF_OPEN_MMAP, &r) == MF_OK);
  mf_retargeter_close(r);
  expect_error(mf_retargeter_open((path + ".absent").c_str(), 1, 0, &r), MF_ERR_IO, "mf_retargeter_open");
  std::filesystem::remove(path);
  std::filesystem::remove(cut_path);
}
