// Streaming (mf_stream_*): frames pushed in any chunking give the same output. With the default
// stride (16 frames = 4 tokens) windows are chained in token space: the output equals the
// chained stitching of `moreflow retarget` (windows every 16 frames on the grid, each holding the
// last window's 4 overlapping output tokens, triangular cross-fade min(t + 1, W - t), frames past
// the end repeating the last) rebuilt here from mf_retarget_window_held calls, on every frame.
// With a stride that is not whole tokens (10) windows are independent: the output equals the
// cross-fade of mf_retarget_window calls with a last window aligned to the end, on every frame
// that end window does not reach back into. A stream shorter than a window is the padded window
// cropped. Tolerance 1e-5 + 1e-5 |x|: the stream blends normalised frames, the rebuild
// de-normalised ones.
#include <doctest/doctest.h>

#include <algorithm>
#include <filesystem>
#include <string>
#include <vector>

#include "infer/moreflow.h"
#include "tests/infer/tiny_model.h"
#include "tests/support/check.h"

namespace {

constexpr int W = 32, S = 16, DI = 12, DO = 10;

std::vector<float> stream_all(mf_retargeter* r, const std::vector<float>& in, int T, int chunk, int stride = 0) {
  mf_stream* s = nullptr;
  REQUIRE(mf_stream_create(r, nullptr, stride, &s) == MF_OK);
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

// Blends windows y_n [W, DO] starting at starts[n] into T frames.
struct Blend {
  std::vector<double> acc, ws;
  explicit Blend(int T) : acc(size_t(T * DO), 0.0), ws(size_t(T), 0.0) {}
  void add(const std::vector<float>& y, int start) {
    const int T = int(ws.size());
    for (int t = 0; t < W && start + t < T; ++t) {
      const double w = std::min(t + 1, W - t);
      ws[start + t] += w;
      for (int d = 0; d < DO; ++d) acc[(start + t) * DO + d] += w * y[t * DO + d];
    }
  }
  std::vector<float> frames() const {
    std::vector<float> out(acc.size());
    for (size_t t = 0; t < ws.size(); ++t)
      for (int d = 0; d < DO; ++d) out[t * DO + d] = float(acc[t * DO + d] / ws[t]);
    return out;
  }
};

// Independent windows at 0, stride, ... (start + W <= T) and one ending at T, blended.
std::vector<float> offline(mf_retargeter* r, const std::vector<float>& in, int T, int stride) {
  std::vector<int> starts;
  for (int s = 0; s + W <= T; s += stride) starts.push_back(s);
  if (starts.back() + W < T) starts.push_back(T - W);
  Blend b(T);
  std::vector<float> y(size_t(W * DO));
  for (int s : starts) {
    REQUIRE(mf_retarget_window(r, nullptr, in.data() + s * DI, W, DI, y.data(), int64_t(y.size()), nullptr, nullptr) == MF_OK);
    b.add(y, s);
  }
  return b.frames();
}

// Chained windows on the grid 0, S, ... until the last frame is covered (frames past the end
// repeat the last), each holding the previous window's last 4 output tokens.
std::vector<float> offline_chained(mf_retargeter* r, const std::vector<float>& in, int T) {
  Blend b(T);
  std::vector<float> y(size_t(W * DO)), window(size_t(W * DI));
  std::vector<int32_t> codes(8), held(8, -1);
  for (int s = 0, n = 0; n == 0 || s - S + W < T; s += S, ++n) {
    for (int t = 0; t < W; ++t) {
      const int f = std::min(s + t, T - 1);
      std::copy(in.begin() + f * DI, in.begin() + (f + 1) * DI, window.begin() + t * DI);
    }
    for (int j = 0; j < 8; ++j) held[j] = j < 4 ? codes[j + 4] : -1;
    REQUIRE(mf_retarget_window_held(r, nullptr, window.data(), W, DI, y.data(), int64_t(y.size()), n ? held.data() : nullptr,
                                    nullptr, codes.data()) == MF_OK);
    if (n > 0)
      for (int j = 0; j < 4; ++j) CHECK(codes[j] == held[j]);  // held tokens kept
    b.add(y, s);
  }
  return b.frames();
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
    // token stitching (the default stride): every frame
    const std::vector<float> one = stream_all(r, in, T, T), seven = stream_all(r, in, T, 7);
    CHECK(one == seven);
    const std::vector<float> ref = offline_chained(r, in, T);
    CHECK_ALLCLOSE_ARRAYS(one.data(), ref.data(), T * DO, 1e-5, 1e-5);
    // independent windows (stride 10, not whole tokens): the frames the end-aligned window does not reach back into
    const std::vector<float> ind = stream_all(r, in, T, 5, 10), ind_ref = offline(r, in, T, 10);
    CHECK(ind == stream_all(r, in, T, T, 10));
    CHECK_ALLCLOSE_ARRAYS(ind.data(), ind_ref.data(), (T - W) * DO, 1e-5, 1e-5);  // before the end window's start
  }
  // held tokens outside the vocabulary are an argument error
  std::vector<float> y(size_t(W * DO));
  const std::vector<float> in = mf::test::tiny_frames(DI, 3, W);
  std::vector<int32_t> bad(8, -1);
  bad[2] = 1 << 20;
  CHECK(mf_retarget_window_held(r, nullptr, in.data(), W, DI, y.data(), int64_t(y.size()), bad.data(), nullptr, nullptr) ==
        MF_ERR_ARGUMENT);
  CHECK(std::string(mf_last_error()).find("held token") != std::string::npos);
  std::vector<int32_t> ci(8, -7);
  bad[2] = -2;
  CHECK(mf_retarget_window_held(r, nullptr, in.data(), W, DI, y.data(), int64_t(y.size()), bad.data(), ci.data(), nullptr) ==
        MF_ERR_ARGUMENT);
  CHECK(ci[0] == -7);  // refused before anything is written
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
