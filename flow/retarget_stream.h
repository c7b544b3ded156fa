// Frame-by-frame retargeting with token stitching (flow/retarget.h's TokenChain): the stream's
// output tokens are the ones retarget_motion chooses for the whole clip.
//
// Window n (frames [n S_f, n S_f + W), S_f the stride) is sampled as soon as its last frame and
// one more have arrived (the extra frame gives its last feature row the same forward-difference
// velocity as a whole-clip encode). Then
//   tokens: the window's tokens are decoded alone and cross-faded into the frames so far; the
//     frames before the next window's start are final and emitted. The frames equal
//     retarget_motion's (same decodes, same weights, same order of sums).
//   tokens-one-pass: the output is decoded from the tokens with `context` tokens before the
//     first frame still to emit, and the frames up to W - S_f before the tokens' end are emitted
//     (the last ones wait for the tokens that follow, which the decoder's right edge would
//     otherwise see as padding). They match the one-pass decode up to the decoder's edge effects.
// Latency: at most W + 1 input frames either way. finish() pads the input like retarget_motion
// (windows until the last frame is covered, rows past the end repeating the last) and emits the
// rest, so the stream gives as many frames as it was fed. The root trajectory continues from
// piece to piece (kin::trajectory_after). Memory stays bounded: input frames, tokens and blend
// sums no longer needed are dropped. Frames are taken at the run's frame rate (run.pair.fps, as
// the CLI reads them); push() after finish() throws std::logic_error. In tokens-one-pass mode with
// stride = W nothing is held back: the decoder's right edge sees padding at every window end.
#pragma once
#include <cstdint>
#include <deque>
#include <vector>

#include "flow/retarget.h"

namespace mf::flow {

class StreamRetargeter {
 public:
  // Discrete runs with o.stitching tokens or tokens-one-pass (throws std::invalid_argument otherwise).
  StreamRetargeter(FlowRun& run, const RetargetOptions& o);
  // One input frame (the input character's pose) -> the output frames that became final.
  kin::Motion push(const kin::Pose& frame);
  // End of input: every output frame not yet returned (none for an empty stream).
  kin::Motion finish();
  int64_t frames_in() const { return frames_in_; }
  int64_t frames_out() const { return frames_out_; }
  static constexpr int64_t context = 16;  // tokens of left context for each decode

 private:
  void run_window(bool at_end);  // samples the next window from the buffered input
  kin::Motion emit(int64_t upto);  // output frames [frames_out_, upto)

  FlowRun* run_;
  RetargetOptions o_;
  TokenChain chain_;
  int64_t W_, frames_in_ = 0, frames_out_ = 0, buffer_first_ = 0;
  bool finished_ = false;
  std::deque<kin::Pose> buffer_;  // input frames [buffer_first_, frames_in_)
  int64_t out_dim_;
  std::vector<double> blend_, weight_;  // tokens: cross-fade sums of frames [frames_out_, ...), out_dim_ per frame
  kin::TrajectoryStart state_;    // the root state at output frame frames_out_
};

}  // namespace mf::flow
