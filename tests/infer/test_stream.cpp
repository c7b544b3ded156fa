// Streaming (mf_stream_*): frames pushed in any chunking give the same output; the output equals
// the offline stitching of `moreflow retarget` (windows every W/2 frames, triangular cross-fade
// min(t + 1, W - t)) rebuilt here from single-window calls, on every frame the end-aligned last
// window does not reach back into; a stream shorter than a window is the padded window cropped.
// Tolerance 1e-5 + 1e-5 |x|: the stream blends normalised frames, the rebuild de-normalised ones.
#include <doctest/doctest.h>

#include <algorithm>
#include <filesystem>
#include <vector>

#include "infer/moreflow.h"
#include "tests/infer/tiny_model.h"
#include "tests/support/check.h"

namespace {

constexpr int W = 32, S = 16, DI = 12, DO = 10;

std::vector<float> stream_all(mf_retargeter* r, const std::vector<float>& in, int T, int chunk) {
  mf_stream* s = nullptr;
  REQUIRE(mf_stream_create(r, nullptr, 0, &s) == MF_OK);
  std::vector<float> out(size_t((T + W) * DO));
  int32_t total = 0;
  for (int f = 0; f < T; f += chunk) {
    const int n = std::min(chunk, T - f);
    int32_t w = 0;
    REQUIRE(mf_stream_push(s, in.data() + f * DI, n, DI, out.data() + total * DO, T + W - total, &w) == MF_OK);
    total += w;
  }
  int32_t w = 0;
  REQUIRE(mf_stream_flush(s, out.data() + total * DO, T + W - total, &w) == MF_OK);
  total += w;
  CHECK(total == T);
  out.resize(size_t(total * DO));
  mf_stream_destroy(s);
  return out;
}

// Offline: windows at 0, S, ... (start + W <= T) and one ending at T, blended.
std::vector<float> offline(mf_retargeter* r, const std::vector<float>& in, int T) {
  std::vector<int> starts;
  for (int s = 0; s + W <= T; s += S) starts.push_back(s);
  if (starts.back() + W < T) starts.push_back(T - W);
  std::vector<double> acc(size_t(T * DO), 0.0), ws(size_t(T), 0.0);
  std::vector<float> y(size_t(W * DO));
  for (int s : starts) {
    REQUIRE(mf_retarget_window(r, nullptr, in.data() + s * DI, W, DI, y.data(), int64_t(y.size()), nullptr, nullptr) == MF_OK);
    for (int t = 0; t < W; ++t) {
      const double w = std::min(t + 1, W - t);
      ws[s + t] += w;
      for (int d = 0; d < DO; ++d) acc[(s + t) * DO + d] += w * y[t * DO + d];
    }
  }
  std::vector<float> out(size_t(T * DO));
  for (int t = 0; t < T; ++t)
    for (int d = 0; d < DO; ++d) out[t * DO + d] = float(acc[t * DO + d] / ws[t]);
  return out;
}

}  // namespace

TEST_CASE("stream: equals the offline stitching and does not depend on how frames are pushed") {
  const std::string path = mf::test::tiny_model_path("stream");
  mf::test::write_tiny_model(path);
  mf_retargeter* r = nullptr;
  REQUIRE(mf_retargeter_open(path.c_str(), 1, 0, &r) == MF_OK);
  for (int T : {80, 90}) {
    CAPTURE(T);
    const std::vector<float> in = mf::test::tiny_frames(DI, 20 + T, T);
    const std::vector<float> one = stream_all(r, in, T, T), seven = stream_all(r, in, T, 7);
    CHECK(one == seven);
    const std::vector<float> ref = offline(r, in, T);
    // T = 80: windows 0..48 tile the clip exactly; T = 90: the end window (58) is blended only
    // into frames not yet written (>= 64), so frames [0, 58) must match
    const int exact = T == 80 ? T : T - W;
    CHECK_ALLCLOSE_ARRAYS(one.data(), ref.data(), exact * DO, 1e-5, 1e-5);
  }
  mf_retargeter_close(r);
  std::filesystem::remove(path);
}

TEST_CASE("stream: a stream shorter than a window is the padded window cropped") {
  const std::string path = mf::test::tiny_model_path("short");
  mf::test::write_tiny_model(path);
  mf_retargeter* r = nullptr;
  REQUIRE(mf_retargeter_open(path.c_str(), 1, 0, &r) == MF_OK);
  const int T = 20;
  const std::vector<float> in = mf::test::tiny_frames(DI, 77, T);
  std::vector<float> padded(size_t(W * DI));
  for (int t = 0; t < W; ++t) std::copy(in.begin() + std::min(t, T - 1) * DI, in.begin() + (std::min(t, T - 1) + 1) * DI, padded.begin() + t * DI);
  std::vector<float> y(size_t(W * DO));
  REQUIRE(mf_retarget_window(r, nullptr, padded.data(), W, DI, y.data(), int64_t(y.size()), nullptr, nullptr) == MF_OK);
  const std::vector<float> s = stream_all(r, in, T, 3);
  CHECK_ALLCLOSE_ARRAYS(s.data(), y.data(), T * DO, 1e-5, 1e-5);
  // too small an output buffer is a frame-size error, not an overrun
  mf_stream* st = nullptr;
  REQUIRE(mf_stream_create(r, nullptr, 0, &st) == MF_OK);
  std::vector<float> out(size_t(64 * DO));
  int32_t n = 0;
  const std::vector<float> many = mf::test::tiny_frames(DI, 5, 64);
  CHECK(mf_stream_push(st, many.data(), 64, DI, out.data(), 10, &n) == MF_ERR_FRAME_SIZE);
  CHECK(mf_stream_push(st, many.data(), 64, DI + 1, out.data(), 64, &n) == MF_ERR_FRAME_SIZE);
  mf_stream_destroy(st);
  mf_retargeter_close(r);
  std::filesystem::remove(path);
}
