// Frame-by-frame retargeting with token-space stitching (see retarget_stream.h).
#include "flow/retarget_stream.h"

#include <algorithm>
#include <stdexcept>

#include "core/autograd.h"
#include "core/kernels/crossfade.h"
#include "kinematics/character/motion_features.h"

namespace mf::flow {

StreamRetargeter::StreamRetargeter(FlowRun& run, const RetargetOptions& o)
    : run_(&run), o_(o), chain_(run, o), W_(run.pair.window) {
  if (o.stitching == Stitching::crossfade)
    throw std::invalid_argument("StreamRetargeter: token stitching only (tokens or tokens-one-pass)");
  out_dim_ = (o.reverse ? run.pair.source_tok : run.pair.target_tok).model->arch.input_dim;
}

kin::Motion StreamRetargeter::push(const kin::Pose& frame) {
  if (finished_) throw std::logic_error("StreamRetargeter::push after finish()");
  if (frames_in_ == 0) {
    kin::Motion first;
    first.fps = run_->pair.fps;
    first.frames.push_back(frame);
    state_ = kin::trajectory_start(*input_character(*run_, o_.reverse).character, first);
  }
  buffer_.push_back(frame);
  ++frames_in_;
  kin::Motion out;
  out.fps = run_->pair.fps;
  // window n is ready once frames [n S, n S + W] (one past its end) are in
  while (frames_in_ >= chain_.windows() * chain_.stride() + W_ + 1) {
    run_window(false);
    // tokens: frames before the next window's start; one pass: up to W - S_f before the tokens' end
    const int64_t ready = o_.stitching == Stitching::tokens
                              ? chain_.windows() * chain_.stride()
                              : chain_.end() * chain_.frames_per_token() - (W_ - chain_.stride());
    kin::Motion m = emit(ready);
    out.frames.insert(out.frames.end(), m.frames.begin(), m.frames.end());
  }
  return out;
}

kin::Motion StreamRetargeter::finish() {
  kin::Motion out;
  out.fps = run_->pair.fps;
  finished_ = true;
  if (frames_in_ == 0) return out;
  // the windows retarget_motion cuts from a clip of frames_in_ frames
  const int64_t S = chain_.stride();
  const int64_t windows = 1 + (std::max<int64_t>(frames_in_ - W_, 0) + S - 1) / S;
  while (chain_.windows() < windows) run_window(true);
  return emit(frames_in_);
}

void StreamRetargeter::run_window(bool at_end) {
  NoGradGuard ng;
  const kin::LoadedCharacter& in_lc = input_character(*run_, o_.reverse);
  const kin::FeatureStats& in_stats = o_.reverse ? run_->pair.target_stats : run_->pair.source_stats;
  const int64_t s = chain_.windows() * chain_.stride();
  // frames [e0, e1): one before the window (when there is one: a one-frame tail then has the
  // whole clip's backward difference) to one past it, or to the end of the input
  const int64_t e0 = std::max<int64_t>(buffer_first_, s - 1), e1 = std::min(frames_in_, s + W_ + 1);
  if (s >= frames_in_ && !at_end) throw std::logic_error("StreamRetargeter: window past the input");
  kin::Motion m;
  m.fps = run_->pair.fps;
  m.frames.assign(buffer_.begin() + (e0 - buffer_first_), buffer_.begin() + (e1 - buffer_first_));
  const Tensor f = kin::normalize_features(kin::encode_motion(*in_lc.character, m, in_lc.contact), in_stats);  // [e1 - e0, D]
  const int64_t D = f.size(1), rows = f.size(0);
  Tensor window = Tensor::empty({1, D, W_});
  for (int64_t t = 0; t < W_; ++t) {
    const int64_t row = std::min(s + t - e0, rows - 1);  // past the input's end: its last row
    for (int64_t d = 0; d < D; ++d) window.data()[d * W_ + t] = f.data()[row * D + d];
  }
  const EncodedWindows e = encode_windows(*run_, window, o_);
  chain_.push(e.codes, e.phi);
  if (o_.stitching == Stitching::tokens) {  // decode the window alone and add it to the cross-fade sums
    const vq::LoadedTokenizer& out_tok = o_.reverse ? run_->pair.source_tok : run_->pair.target_tok;
    const Tensor dec = out_tok.model->decode(chain_.tokens(chain_.end() - chain_.tokens_per_window(), chain_.end()))
                           .contiguous();  // [1, Do, W]
    const int64_t need = (s + W_ - frames_out_) * out_dim_;
    if (static_cast<int64_t>(blend_.size()) < need) blend_.resize(size_t(need), 0.0), weight_.resize(size_t(need / out_dim_), 0.0);
    // the sums hold frames [frames_out_, ...); dec is channel-first: frame step 1, channel step W
    crossfade_accumulate(blend_.data(), weight_.data(), dec.data(), W_, out_dim_, 1, W_, s, frames_out_, s + W_);
  }
  // keep the frame before the next window onwards
  const int64_t keep = std::min(frames_in_, std::max<int64_t>(0, chain_.windows() * chain_.stride() - 1));
  while (buffer_first_ < keep && !buffer_.empty()) {
    buffer_.pop_front();
    ++buffer_first_;
  }
}

kin::Motion StreamRetargeter::emit(int64_t upto) {
  NoGradGuard ng;
  kin::Motion out;
  out.fps = run_->pair.fps;
  const int64_t f = chain_.frames_per_token();
  upto = std::min({upto, frames_in_, chain_.end() * f});
  if (upto <= frames_out_) return out;
  const kin::LoadedCharacter& out_lc = output_character(*run_, o_.reverse);
  const kin::FeatureStats& out_stats = o_.reverse ? run_->pair.source_stats : run_->pair.target_stats;
  const int64_t n = upto - frames_out_, Do = out_dim_;
  Tensor piece = Tensor::empty({n, Do});
  if (o_.stitching == Stitching::tokens) {
    crossfade_resolve(piece.data(), blend_.data(), weight_.data(), n, Do);
    blend_.erase(blend_.begin(), blend_.begin() + n * Do);
    weight_.erase(weight_.begin(), weight_.begin() + n);
  } else {
    const vq::LoadedTokenizer& out_tok = o_.reverse ? run_->pair.source_tok : run_->pair.target_tok;
    const int64_t a = std::max(chain_.begin(), frames_out_ / f - context), b = chain_.end();
    const Tensor decoded = out_tok.model->decode(chain_.tokens(a, b));  // [1, Do, (b - a) f]
    const Tensor rows = decoded.transpose_last2().contiguous();        // [1, (b - a) f, Do]
    std::copy(rows.data() + (frames_out_ - a * f) * Do, rows.data() + (upto - a * f) * Do, piece.data());
  }
  const Tensor feats = kin::denormalize_features(piece, out_stats);
  out = kin::decode_motion(*out_lc.character, feats, run_->pair.fps, state_);
  state_ = kin::trajectory_after(*out_lc.character, feats, run_->pair.fps, state_);
  frames_out_ = upto;
  chain_.discard_before(frames_out_ / f - context);
  return out;
}

}  // namespace mf::flow
