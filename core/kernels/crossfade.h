// The triangular cross-fade of overlapping decoded windows, incremental: the one implementation
// that flow's offline stitching (flow::crossfade_windows), flow's stream (StreamRetargeter) and
// infer's stream (infer/api.cpp) share. It lives in core because infer links core alone (no
// flow, no kinematics, no training code); it is a plain loop over caller-owned buffers, so the
// runtime stays allocation-free.
//
// Frame t of a window of W frames weighs w(t) = min(t + 1, W - t); a clip frame is
// sum_n w_n x_n / sum_n w_n over the windows n that hold it. The sums are double; windows are
// added in the order the caller adds them (a frame's sum is the same for any window layout).
#pragma once
#include <cstdint>

namespace mf {

// For t in [0, W) with first <= start + t < end, i = start + t - first:
//   acc[i * D + d] += w(t) * window[t * frame_step + d * channel_step]  (d in [0, D)),
//   wsum[i] += w(t).
// acc [end - first, D] and wsum [end - first] hold clip frames [first, end); `window` is
// frame-major with (frame_step, channel_step) = (D, 1), or channel-first with (1, W).
void crossfade_accumulate(double* acc, double* wsum, const float* window, int64_t W, int64_t D, int64_t frame_step,
                          int64_t channel_step, int64_t start, int64_t first, int64_t end);

// out[i * D + d] = float(acc[i * D + d] / wsum[i]) for i in [0, n): the blended frames.
void crossfade_resolve(float* out, const double* acc, const double* wsum, int64_t n, int64_t D);

}  // namespace mf
