// The shared incremental window cross-fade (core/kernels/crossfade.h) against the loop flow's
// offline stitching ran before it was shared (the reference below, copied from
// flow::crossfade_windows): identical bytes for channel-first windows added all at once, and for
// frame-major windows added one at a time into a window-sized accumulator that is emitted and
// shifted as the streams do (infer/api.cpp, flow::StreamRetargeter).
#include <doctest/doctest.h>

#include <algorithm>
#include <cstring>
#include <vector>

#include "core/kernels/crossfade.h"
#include "core/rng.h"

using namespace mf;

namespace {

// The pre-sharing flow::crossfade_windows body: windows [N, D, W] channel-first -> [T, D].
std::vector<float> crossfade_reference(const std::vector<float>& windows, const std::vector<int64_t>& starts, int64_t D,
                                       int64_t W, int64_t T) {
  const int64_t N = static_cast<int64_t>(starts.size());
  std::vector<double> acc(static_cast<size_t>(T * D), 0.0), wsum(static_cast<size_t>(T), 0.0);
  for (int64_t n = 0; n < N; ++n)
    for (int64_t t = 0; t < W && starts[n] + t < T; ++t) {
      const double w = double(std::min(t + 1, W - t));
      const int64_t frame = starts[n] + t;
      wsum[frame] += w;
      for (int64_t d = 0; d < D; ++d) acc[frame * D + d] += w * windows[(n * D + d) * W + t];
    }
  std::vector<float> out(static_cast<size_t>(T * D));
  for (int64_t t = 0; t < T; ++t)
    for (int64_t d = 0; d < D; ++d) out[t * D + d] = static_cast<float>(acc[t * D + d] / wsum[t]);
  return out;
}

struct Case {
  int64_t W, stride, T, D;
};

}  // namespace

TEST_CASE("crossfade: the shared kernel gives the pre-sharing offline blend's bytes, all at once and streamed") {
  Rng rng(5, 1);
  for (const Case k : {Case{32, 16, 97, 7}, Case{32, 8, 32, 3}, Case{16, 4, 53, 17}, Case{8, 8, 41, 1}, Case{32, 12, 70, 5}}) {
    INFO("W " << k.W << ", stride " << k.stride << ", T " << k.T << ", D " << k.D);
    // window starts as retarget_motion cuts them: 0, stride, ... and one ending at the last frame
    std::vector<int64_t> starts;
    for (int64_t s = 0; s + k.W <= k.T; s += k.stride) starts.push_back(s);
    if (starts.back() + k.W < k.T) starts.push_back(k.T - k.W);
    const int64_t N = static_cast<int64_t>(starts.size());
    std::vector<float> windows(static_cast<size_t>(N * k.D * k.W));  // [N, D, W]
    for (float& v : windows) v = static_cast<float>(rng.normal());
    const std::vector<float> ref = crossfade_reference(windows, starts, k.D, k.W, k.T);

    // offline: channel-first windows (frame step 1, channel step W) into clip-sized sums
    std::vector<double> acc(static_cast<size_t>(k.T * k.D), 0.0), wsum(static_cast<size_t>(k.T), 0.0);
    for (int64_t n = 0; n < N; ++n)
      crossfade_accumulate(acc.data(), wsum.data(), windows.data() + n * k.D * k.W, k.W, k.D, 1, k.W, starts[n], 0, k.T);
    std::vector<float> out(static_cast<size_t>(k.T * k.D), -1.0f);
    crossfade_resolve(out.data(), acc.data(), wsum.data(), k.T, k.D);
    CHECK(std::memcmp(out.data(), ref.data(), out.size() * sizeof(float)) == 0);

    // streamed as infer/api.cpp does (frame-major windows, frame step D, channel step 1, into a
    // W-frame accumulator holding frames [emitted, emitted + W)): windows on the stride grid, each
    // followed by emitting the frames before the next start, then one window ending at the last
    // frame whose frames already emitted are skipped; against the pre-sharing stream loop
    auto stream = [&](bool shared) {
      std::vector<double> sacc(static_cast<size_t>(k.W * k.D), 0.0), swsum(static_cast<size_t>(k.W), 0.0);
      std::vector<float> frame_major(static_cast<size_t>(k.W * k.D)), result(static_cast<size_t>(k.T * k.D), -1.0f);
      int64_t emitted = 0;
      auto add = [&](int64_t n, int64_t start) {
        for (int64_t t = 0; t < k.W; ++t)
          for (int64_t d = 0; d < k.D; ++d) frame_major[t * k.D + d] = windows[(n * k.D + d) * k.W + t];
        if (shared) {
          crossfade_accumulate(sacc.data(), swsum.data(), frame_major.data(), k.W, k.D, k.D, 1, start, emitted,
                               emitted + k.W);
          return;
        }
        for (int64_t t = 0; t < k.W; ++t) {  // the pre-sharing infer blend_window
          const int64_t f = start + t;
          if (f < emitted) continue;
          const double w = double(std::min(t + 1, k.W - t));
          const int64_t slot = f - emitted;
          swsum[slot] += w;
          for (int64_t d = 0; d < k.D; ++d) sacc[slot * k.D + d] += w * frame_major[t * k.D + d];
        }
      };
      auto emit = [&](int64_t upto) {
        const int64_t m = upto - emitted;
        if (shared) {
          crossfade_resolve(result.data() + emitted * k.D, sacc.data(), swsum.data(), m, k.D);
        } else {
          for (int64_t i = 0; i < m; ++i)
            for (int64_t d = 0; d < k.D; ++d)
              result[(emitted + i) * k.D + d] = static_cast<float>(sacc[i * k.D + d] / swsum[i]);
        }
        std::copy(sacc.begin() + m * k.D, sacc.end(), sacc.begin());
        std::fill(sacc.end() - m * k.D, sacc.end(), 0.0);
        std::copy(swsum.begin() + m, swsum.end(), swsum.begin());
        std::fill(swsum.end() - m, swsum.end(), 0.0);
        emitted = upto;
      };
      int64_t n = 0;
      for (; n < N && starts[n] % k.stride == 0 && starts[n] + k.W <= k.T; ++n) {
        add(n, starts[n]);
        emit(std::min(k.T, starts[n] + k.stride));
      }
      if (n < N) add(n, starts[n]);  // the window ending at the last frame
      emit(k.T);
      return result;
    };
    const std::vector<float> streamed = stream(true), streamed_before = stream(false);
    CHECK(std::memcmp(streamed.data(), streamed_before.data(), streamed.size() * sizeof(float)) == 0);
    if (N == 1 || starts.back() % k.stride == 0)  // all windows on the grid: the stream is the offline blend
    CHECK(std::memcmp(streamed.data(), ref.data(), streamed.size() * sizeof(float)) == 0);
  }
}

TEST_CASE("crossfade: frames outside the sums' range are skipped and the weights are triangular") {
  // one window of W = 4 frames of ones starting at frame 2, sums holding frames [3, 5): window
  // frames 1 and 2 land (weights min(t + 1, W - t) = 2, 2); frame 0 is before, frame 3 past the end
  const float ones[4] = {1, 1, 1, 1};
  double acc[2] = {0, 0}, wsum[2] = {0, 0};
  crossfade_accumulate(acc, wsum, ones, 4, 1, 1, 1, 2, 3, 5);
  CHECK(wsum[0] == 2.0);
  CHECK(wsum[1] == 2.0);
  CHECK(acc[0] == 2.0);
  CHECK(acc[1] == 2.0);
  double acc2[4] = {0, 0, 0, 0}, wsum2[4] = {0, 0, 0, 0};
  crossfade_accumulate(acc2, wsum2, ones, 4, 1, 1, 1, 0, 0, 4);
  CHECK(wsum2[0] == 1.0);
  CHECK(wsum2[1] == 2.0);
  CHECK(wsum2[2] == 2.0);
  CHECK(wsum2[3] == 1.0);
}
