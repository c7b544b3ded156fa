// The C ABI of moreflow.h over the C++ engine: every entry point catches everything, maps the
// error kind onto a status code and keeps the message in a per-thread buffer (no allocation on
// the error path of a retarget call: the message is formatted into a fixed char array).
// Streaming (mf_stream_*) lives here too: a window-sized input history and a window-sized
// blend accumulator, both allocated at mf_stream_create.
#include <algorithm>
#include <cstdio>
#include <cmath>
#include <cstring>
#include <new>
#include <string>
#include <vector>

#include "core/kernels/crossfade.h"
#include "infer/engine.h"
#include "infer/moreflow.h"

#ifndef MF_VERSION
#define MF_VERSION "0"
#endif

struct mf_retargeter {
  mf::infer::Engine engine;
  mf_retargeter(const char* path, int threads, bool map) : engine(path, threads, map) {}
};

struct mf_stream {
  mf_retargeter* r = nullptr;
  mf::infer::RetargetRequest req;
  std::vector<float> phi;       // [phi_dim] copy
  int64_t W = 0, stride = 0, Din = 0, Dout = 0;
  std::vector<float> history;   // [W, Din] the last W input frames (oldest first)
  int64_t pushed = 0;           // frames pushed so far
  int64_t next_start = 0;       // start frame of the next window
  int64_t emitted = 0;          // frames written so far
  std::vector<double> acc;      // [W, Dout] blended normalised frames from `emitted` on
  std::vector<double> wsum;     // [W]
  std::vector<float> window_out;  // [W, Dout] normalised decoded window
  std::vector<float> window_in;   // [W, Din] (padded copy for short streams)
  bool flushed = false;
  // token stitching (stride a whole number of tokens): window n holds window n-1's last L - S tokens
  bool chain = false;
  int64_t L = 0, new_tokens = 0, windows_run = 0;
  std::vector<int32_t> codes;     // [L] the last window's output tokens
  std::vector<int32_t> held;      // [L] the next window's held tokens (-1: free)
};

namespace {

thread_local char g_error[1024] = "";

mf_status fail(mf_status st, const char* fn, const char* what) {
  std::snprintf(g_error, sizeof g_error, "%s: %s", fn, what);
  return st;
}

template <class F>
mf_status guard(const char* fn, F&& body) {
  try {
    return body();
  } catch (const mf::infer::ModelFileError& e) {
    return fail(e.kind == mf::infer::ModelFileError::Io ? MF_ERR_IO : MF_ERR_BAD_FILE, fn, e.what());
  } catch (const mf::infer::EngineError& e) {
    using K = mf::infer::EngineError;
    const mf_status st = e.kind == K::Layout ? MF_ERR_LAYOUT
                         : e.kind == K::UnknownCondition ? MF_ERR_UNKNOWN_CONDITION
                         : e.kind == K::FrameSize ? MF_ERR_FRAME_SIZE
                         : e.kind == K::Unsupported ? MF_ERR_UNSUPPORTED
                                                    : MF_ERR_ARGUMENT;
    return fail(st, fn, e.what());
  } catch (const std::bad_alloc&) {
    return fail(MF_ERR_NO_MEMORY, fn, "out of memory");
  } catch (const std::exception& e) {
    return fail(MF_ERR_INTERNAL, fn, e.what());
  } catch (...) {
    return fail(MF_ERR_INTERNAL, fn, "unknown exception");
  }
}

bool valid_side(mf_side s) { return s == MF_SOURCE || s == MF_TARGET; }

// Refuses a NaN or infinite number among x[0, n) (caller's features, Phi): MF_ERR_ARGUMENT
// naming `what` and the first bad entry as (row, column) of rows `width` wide. No allocation.
mf_status check_finite(const char* fn, const char* what, const float* x, int64_t n, int64_t width) {
  for (int64_t i = 0; i < n; ++i)
    if (!std::isfinite(x[i])) {
      std::snprintf(g_error, sizeof g_error, "%s: %s [%lld, %lld] is not finite (%g)", fn, what,
                    static_cast<long long>(i / width), static_cast<long long>(i % width), static_cast<double>(x[i]));
      return MF_ERR_ARGUMENT;
    }
  return MF_OK;
}

// Checks options against the model and fills a request; no allocation on success.
mf_status make_request(const char* fn, const mf_retargeter* r, const mf_retarget_options* o, mf::infer::RetargetRequest* req) {
  const mf_retarget_options def = mf_retarget_options_default();
  if (!o) o = &def;
  if (o->steps < 1) return fail(MF_ERR_ARGUMENT, fn, "options.steps must be >= 1");
  if (!std::isfinite(o->guidance)) return fail(MF_ERR_ARGUMENT, fn, "options.guidance is not finite");
  if (o->reverse && !r->engine.has_reverse())
    return fail(MF_ERR_UNSUPPORTED, fn, "reverse asked, but the model file holds the forward halves only "
                                        "(export it from a run trained with reverse)");
  const char* name = o->condition ? o->condition : "null";
  int64_t c = -1;
  const auto& conds = r->engine.conditions();
  for (size_t i = 0; i < conds.size(); ++i)
    if (conds[i].name == name) c = static_cast<int64_t>(i);
  if (c < 0) {
    char list[512] = "";
    for (size_t i = 0; i < conds.size(); ++i) {
      std::strncat(list, i ? ", " : "", sizeof list - std::strlen(list) - 1);
      std::strncat(list, conds[i].name.c_str(), sizeof list - std::strlen(list) - 1);
    }
    std::snprintf(g_error, sizeof g_error, "%s: unknown condition '%s' (the model has: %s)", fn, name, list);
    return MF_ERR_UNKNOWN_CONDITION;
  }
  const int64_t want = conds[static_cast<size_t>(c)].dim[o->reverse ? 1 : 0];
  if (o->phi_dim != want || (want > 0 && !o->phi)) {
    std::snprintf(g_error, sizeof g_error, "%s: condition '%s' takes %lld features (phi_dim), got %d%s", fn, name,
                  static_cast<long long>(want), o->phi_dim, (want > 0 && !o->phi) ? " and phi is NULL" : "");
    return MF_ERR_FRAME_SIZE;
  }
  if (want > 0)
    if (const mf_status st = check_finite(fn, "options.phi", o->phi, want, want)) return st;
  req->condition = c;
  req->phi = want > 0 ? o->phi : nullptr;
  req->phi_dim = want;
  req->guidance = o->guidance;
  req->steps = o->steps;
  req->reverse = o->reverse != 0;
  return MF_OK;
}

}  // namespace

extern "C" {

mf_retarget_options mf_retarget_options_default(void) {
  mf_retarget_options o;
  o.condition = "null";
  o.phi = nullptr;
  o.phi_dim = 0;
  o.guidance = 1.0f;
  o.steps = 16;
  o.reverse = 0;
  return o;
}

const char* mf_last_error(void) { return g_error; }
const char* mf_version(void) { return "moreflow-infer " MF_VERSION; }

mf_status mf_retargeter_open(const char* path, int32_t threads, uint32_t flags, mf_retargeter** out) {
  if (!path || !out) return fail(MF_ERR_ARGUMENT, "mf_retargeter_open", "path and out must not be NULL");
  *out = nullptr;
  if (threads < 0) return fail(MF_ERR_ARGUMENT, "mf_retargeter_open", "threads must be >= 0");
  if (flags & ~MF_OPEN_MMAP) return fail(MF_ERR_ARGUMENT, "mf_retargeter_open", "unknown flag bits");
  return guard("mf_retargeter_open", [&] {
    auto* r = new mf_retargeter(path, threads == 0 ? 1 : threads, (flags & MF_OPEN_MMAP) != 0);
    // one warm-up window: the OpenMP team (threads > 1) and lazily touched pages exist before
    // the first caller's retarget, which then allocates nothing
    const mf::infer::Engine& e = r->engine;
    std::vector<float> in(static_cast<size_t>(e.window() * e.side(0).D), 0.0f);
    for (int64_t t = 0; t < e.window(); ++t)
      for (int64_t c = 0; c < e.side(0).D; ++c) in[t * e.side(0).D + c] = static_cast<float>(e.side(0).mean[c]);
    std::vector<float> o(static_cast<size_t>(e.window() * e.side(1).D));
    mf::infer::RetargetRequest req;
    req.guidance = 2.0;  // both copies: the widest case
    if (e.conditions().size() > 1) {
      req.condition = 1;
      std::vector<float> phi(static_cast<size_t>(e.conditions()[1].dim[0]), 0.0f);
      req.phi = phi.data();
      req.phi_dim = static_cast<int64_t>(phi.size());
      r->engine.retarget(req, in.data(), o.data(), nullptr, nullptr);
    } else {
      r->engine.retarget(req, in.data(), o.data(), nullptr, nullptr);
    }
    *out = r;
    return MF_OK;
  });
}

void mf_retargeter_close(mf_retargeter* r) { delete r; }

mf_status mf_retargeter_character(const mf_retargeter* r, mf_side side, const char** name) {
  if (!r || !name || !valid_side(side)) return fail(MF_ERR_ARGUMENT, "mf_retargeter_character", "NULL argument or bad side");
  *name = r->engine.side(side).name.c_str();
  return MF_OK;
}

mf_status mf_retargeter_feature_dim(const mf_retargeter* r, mf_side side, int32_t* dim) {
  if (!r || !dim || !valid_side(side)) return fail(MF_ERR_ARGUMENT, "mf_retargeter_feature_dim", "NULL argument or bad side");
  *dim = static_cast<int32_t>(r->engine.side(side).D);
  return MF_OK;
}

mf_status mf_retargeter_channel_name(const mf_retargeter* r, mf_side side, int32_t channel, const char** name) {
  if (!r || !name || !valid_side(side)) return fail(MF_ERR_ARGUMENT, "mf_retargeter_channel_name", "NULL argument or bad side");
  const auto& ch = r->engine.side(side).channels;
  if (channel < 0 || channel >= static_cast<int32_t>(ch.size()))
    return fail(MF_ERR_ARGUMENT, "mf_retargeter_channel_name", "channel index out of range");
  *name = ch[static_cast<size_t>(channel)].c_str();
  return MF_OK;
}

mf_status mf_retargeter_check_layout(const mf_retargeter* r, mf_side side, const char* const* names, int32_t count) {
  const char* fn = "mf_retargeter_check_layout";
  if (!r || !names || !valid_side(side)) return fail(MF_ERR_ARGUMENT, fn, "NULL argument or bad side");
  const auto& s = r->engine.side(side);
  if (count != static_cast<int32_t>(s.D)) {
    std::snprintf(g_error, sizeof g_error, "%s: %d channels given, the %s layout of %s has %lld", fn, count,
                  side == MF_SOURCE ? "source" : "target", s.name.c_str(), static_cast<long long>(s.D));
    return MF_ERR_LAYOUT;
  }
  for (int32_t i = 0; i < count; ++i)
    if (!names[i] || s.channels[static_cast<size_t>(i)] != names[i]) {
      std::snprintf(g_error, sizeof g_error, "%s: channel %d is '%s', the %s layout has '%s' there", fn, i,
                    names[i] ? names[i] : "(null)", s.name.c_str(), s.channels[static_cast<size_t>(i)].c_str());
      return MF_ERR_LAYOUT;
    }
  return MF_OK;
}

mf_status mf_retargeter_window(const mf_retargeter* r, int32_t* frames, double* fps) {
  if (!r) return fail(MF_ERR_ARGUMENT, "mf_retargeter_window", "NULL retargeter");
  if (frames) *frames = static_cast<int32_t>(r->engine.window());
  if (fps) *fps = r->engine.fps();
  return MF_OK;
}

mf_status mf_retargeter_has_reverse(const mf_retargeter* r, int32_t* has_reverse) {
  if (!r || !has_reverse) return fail(MF_ERR_ARGUMENT, "mf_retargeter_has_reverse", "NULL argument");
  *has_reverse = r->engine.has_reverse() ? 1 : 0;
  return MF_OK;
}

mf_status mf_retargeter_condition_count(const mf_retargeter* r, int32_t* count) {
  if (!r || !count) return fail(MF_ERR_ARGUMENT, "mf_retargeter_condition_count", "NULL argument");
  *count = static_cast<int32_t>(r->engine.conditions().size());
  return MF_OK;
}

mf_status mf_retargeter_condition_name(const mf_retargeter* r, int32_t index, const char** name) {
  if (!r || !name) return fail(MF_ERR_ARGUMENT, "mf_retargeter_condition_name", "NULL argument");
  if (index < 0 || index >= static_cast<int32_t>(r->engine.conditions().size()))
    return fail(MF_ERR_ARGUMENT, "mf_retargeter_condition_name", "condition index out of range");
  *name = r->engine.conditions()[static_cast<size_t>(index)].name.c_str();
  return MF_OK;
}

mf_status mf_retargeter_condition_dim(const mf_retargeter* r, const char* condition, mf_side input, int32_t* dim) {
  if (!r || !condition || !dim || !valid_side(input))
    return fail(MF_ERR_ARGUMENT, "mf_retargeter_condition_dim", "NULL argument or bad side");
  return guard("mf_retargeter_condition_dim", [&] {
    *dim = static_cast<int32_t>(r->engine.conditions()[static_cast<size_t>(r->engine.condition_index(condition))].dim[input]);
    return MF_OK;
  });
}

mf_status mf_retargeter_memory(const mf_retargeter* r, int64_t* weight_bytes, int64_t* arena_bytes, int64_t* file_bytes) {
  if (!r) return fail(MF_ERR_ARGUMENT, "mf_retargeter_memory", "NULL retargeter");
  if (weight_bytes) *weight_bytes = r->engine.weight_bytes();
  if (arena_bytes) *arena_bytes = r->engine.arena_bytes();
  if (file_bytes) *file_bytes = static_cast<int64_t>(r->engine.file().file_bytes());
  return MF_OK;
}

namespace {

mf_status retarget_one_window(const char* fn, mf_retargeter* r, const mf_retarget_options* options, const float* input,
                              int32_t frames, int32_t frame_floats, float* out, int64_t out_floats, const int32_t* held,
                              int32_t* codes_in, int32_t* codes_out) {
  if (!r || !input || !out) return fail(MF_ERR_ARGUMENT, fn, "retargeter, input and out must not be NULL");
  mf::infer::RetargetRequest req;
  if (const mf_status st = make_request(fn, r, options, &req)) return st;
  const auto& e = r->engine;
  const int64_t Din = e.side(req.reverse ? 1 : 0).D, Dout = e.side(req.reverse ? 0 : 1).D;
  if (frames != e.window() || frame_floats != Din) {
    std::snprintf(g_error, sizeof g_error, "%s: input is %d frames of %d floats, the model takes %lld frames of %lld (%s features)",
                  fn, frames, frame_floats, static_cast<long long>(e.window()), static_cast<long long>(Din),
                  e.side(req.reverse ? 1 : 0).name.c_str());
    return MF_ERR_FRAME_SIZE;
  }
  if (out_floats < e.window() * Dout) {
    std::snprintf(g_error, sizeof g_error, "%s: out holds %lld floats, the window needs %lld (%lld frames of %lld)", fn,
                  static_cast<long long>(out_floats), static_cast<long long>(e.window() * Dout),
                  static_cast<long long>(e.window()), static_cast<long long>(Dout));
    return MF_ERR_FRAME_SIZE;
  }
  if (const mf_status st = check_finite(fn, "input frame", input, e.window() * Din, Din)) return st;
  if (held) {  // checked before anything is written; the message without allocating
    const int64_t L = r->engine.tokens_per_window(), V = r->engine.output_vocab(req.reverse);
    for (int64_t l = 0; l < L; ++l)
      if (held[l] < -1 || held[l] >= V) {
        std::snprintf(g_error, sizeof g_error, "%s: held token %d at position %lld is outside [-1, %lld)", fn, held[l],
                      static_cast<long long>(l), static_cast<long long>(V));
        return MF_ERR_ARGUMENT;
      }
  }
  req.held = held;
  return guard(fn, [&] {
    r->engine.retarget(req, input, out, codes_in, codes_out);
    return MF_OK;
  });
}

}  // namespace

mf_status mf_retarget_window(mf_retargeter* r, const mf_retarget_options* options, const float* input, int32_t frames,
                             int32_t frame_floats, float* out, int64_t out_floats, int32_t* codes_in, int32_t* codes_out) {
  return retarget_one_window("mf_retarget_window", r, options, input, frames, frame_floats, out, out_floats, nullptr,
                             codes_in, codes_out);
}

mf_status mf_retarget_window_held(mf_retargeter* r, const mf_retarget_options* options, const float* input,
                                  int32_t frames, int32_t frame_floats, float* out, int64_t out_floats,
                                  const int32_t* held_codes, int32_t* codes_in, int32_t* codes_out) {
  return retarget_one_window("mf_retarget_window_held", r, options, input, frames, frame_floats, out, out_floats,
                             held_codes, codes_in, codes_out);
}

mf_status mf_stream_create(mf_retargeter* r, const mf_retarget_options* options, int32_t stride, mf_stream** out) {
  const char* fn = "mf_stream_create";
  if (!r || !out) return fail(MF_ERR_ARGUMENT, fn, "retargeter and out must not be NULL");
  *out = nullptr;
  mf::infer::RetargetRequest req;
  if (const mf_status st = make_request(fn, r, options, &req)) return st;
  const int64_t W = r->engine.window();
  if (stride < 0 || stride > W) return fail(MF_ERR_ARGUMENT, fn, "stride must be in [0, window] (0: window / 2)");
  return guard(fn, [&] {
    auto* s = new mf_stream;
    s->r = r;
    s->req = req;
    s->phi.assign(req.phi, req.phi + req.phi_dim);
    s->req.phi = s->phi.empty() ? nullptr : s->phi.data();
    s->W = W;
    s->stride = stride > 0 ? stride : std::max<int64_t>(1, W / 2);
    s->Din = r->engine.side(req.reverse ? 1 : 0).D;
    s->Dout = r->engine.side(req.reverse ? 0 : 1).D;
    s->history.assign(static_cast<size_t>(W * s->Din), 0.0f);
    s->window_in.assign(static_cast<size_t>(W * s->Din), 0.0f);
    s->window_out.assign(static_cast<size_t>(W * s->Dout), 0.0f);
    s->acc.assign(static_cast<size_t>(W * s->Dout), 0.0);
    s->wsum.assign(static_cast<size_t>(W), 0.0);
    s->L = r->engine.tokens_per_window();
    const int64_t f = W / s->L;  // frames per token
    s->chain = s->stride % f == 0;
    s->new_tokens = s->stride / f;
    s->codes.assign(static_cast<size_t>(s->L), 0);
    s->held.assign(static_cast<size_t>(s->L), -1);
    *out = s;
    return MF_OK;
  });
}

void mf_stream_destroy(mf_stream* s) { delete s; }

mf_status mf_stream_reset(mf_stream* s) {
  if (!s) return fail(MF_ERR_ARGUMENT, "mf_stream_reset", "NULL stream");
  s->pushed = s->next_start = s->emitted = s->windows_run = 0;
  s->flushed = false;
  std::fill(s->acc.begin(), s->acc.end(), 0.0);
  std::fill(s->wsum.begin(), s->wsum.end(), 0.0);
  return MF_OK;
}

namespace {

// Retargets one window (frame-major [W, Din]) into s->window_out; with token stitching the
// window holds the last one's overlapping tokens.
void run_window(mf_stream* s, const float* window) {
  const mf::infer::RetargetRequest* req = &s->req;
  mf::infer::RetargetRequest held_req;
  if (s->chain && s->windows_run > 0) {
    for (int64_t j = 0; j < s->L; ++j) s->held[j] = j < s->L - s->new_tokens ? s->codes[j + s->new_tokens] : -1;
    held_req = s->req;
    held_req.held = s->held.data();
    req = &held_req;
  }
  s->r->engine.retarget(*req, window, nullptr, nullptr, s->chain ? s->codes.data() : nullptr, s->window_out.data());
  ++s->windows_run;
}

// Blends the decoded window starting at frame `start` into the accumulator (frames >= emitted;
// the triangular cross-fade of retarget_motion, core/kernels/crossfade.h).
void blend_window(mf_stream* s, int64_t start) {
  // window_out is frame-major [W, Dout]: frame step Dout, channel step 1; acc holds [emitted, emitted + W)
  mf::crossfade_accumulate(s->acc.data(), s->wsum.data(), s->window_out.data(), s->W, s->Dout, s->Dout, 1, start,
                           s->emitted, s->emitted + s->W);
}

// Writes frames [emitted, upto) de-normalised to out and shifts the accumulator.
int64_t emit(mf_stream* s, int64_t upto, float* out) {
  const int64_t n = upto - s->emitted, Do = s->Dout;
  const auto& os = s->r->engine.side(s->req.reverse ? 0 : 1);
  mf::crossfade_resolve(out, s->acc.data(), s->wsum.data(), n, Do);  // the blended normalised frames
  for (int64_t i = 0; i < n; ++i)
    for (int64_t d = 0; d < Do; ++d) out[i * Do + d] = static_cast<float>(double(out[i * Do + d]) * os.std[d] + os.mean[d]);
  std::copy(s->acc.begin() + n * Do, s->acc.end(), s->acc.begin());
  std::fill(s->acc.end() - n * Do, s->acc.end(), 0.0);
  std::copy(s->wsum.begin() + n, s->wsum.end(), s->wsum.begin());
  std::fill(s->wsum.end() - n, s->wsum.end(), 0.0);
  s->emitted = upto;
  return n;
}

}  // namespace

mf_status mf_stream_push(mf_stream* s, const float* frames, int32_t count, int32_t frame_floats, float* out,
                         int32_t out_capacity, int32_t* written) {
  const char* fn = "mf_stream_push";
  if (!s || !written || (count > 0 && (!frames || !out))) return fail(MF_ERR_ARGUMENT, fn, "NULL argument");
  *written = 0;
  if (s->flushed) return fail(MF_ERR_ARGUMENT, fn, "the stream was flushed (mf_stream_reset starts a new one)");
  if (count < 0) return fail(MF_ERR_ARGUMENT, fn, "count must be >= 0");
  if (frame_floats != s->Din) {
    std::snprintf(g_error, sizeof g_error, "%s: frames of %d floats, the input character takes %lld", fn, frame_floats,
                  static_cast<long long>(s->Din));
    return MF_ERR_FRAME_SIZE;
  }
  if (count > 0)
    if (const mf_status st = check_finite(fn, "frame", frames, int64_t(count) * s->Din, s->Din)) return st;
  // the most this call can emit: every complete window frees `stride` frames
  const int64_t can = ((s->pushed + count - s->W) >= s->next_start)
                          ? ((s->pushed + count - s->W - s->next_start) / s->stride + 1) * s->stride
                          : 0;
  if (can > out_capacity) {
    std::snprintf(g_error, sizeof g_error, "%s: out holds %d frames, this push may emit %lld", fn, out_capacity,
                  static_cast<long long>(can));
    return MF_ERR_FRAME_SIZE;
  }
  return guard(fn, [&] {
    const int64_t W = s->W, D = s->Din;
    int64_t n_out = 0;
    for (int32_t i = 0; i < count; ++i) {
      // history keeps the last W frames, oldest first
      std::copy(s->history.begin() + D, s->history.end(), s->history.begin());
      std::copy(frames + int64_t(i) * D, frames + int64_t(i + 1) * D, s->history.end() - D);
      ++s->pushed;
      if (s->pushed == s->next_start + W) {
        run_window(s, s->history.data());
        blend_window(s, s->next_start);
        s->next_start += s->stride;
        n_out += emit(s, s->next_start, out + n_out * s->Dout);
      }
    }
    *written = static_cast<int32_t>(n_out);
    return MF_OK;
  });
}

mf_status mf_stream_flush(mf_stream* s, float* out, int32_t out_capacity, int32_t* written) {
  const char* fn = "mf_stream_flush";
  if (!s || !written) return fail(MF_ERR_ARGUMENT, fn, "NULL argument");
  *written = 0;
  if (s->flushed || s->pushed == 0) {
    s->flushed = true;
    return MF_OK;
  }
  const int64_t pending = s->pushed - s->emitted;
  if (pending > out_capacity || !out) {
    std::snprintf(g_error, sizeof g_error, "%s: out holds %d frames, %lld are pending", fn, out_capacity,
                  static_cast<long long>(pending));
    return MF_ERR_FRAME_SIZE;
  }
  return guard(fn, [&] {
    const int64_t W = s->W, D = s->Din, T = s->pushed;
    const int64_t last_end = s->next_start - s->stride + W;  // end of the last window run (if any)
    if (s->chain) {
      // windows stay on the stride grid (as flow::TokenChain): until one covers the last frame,
      // frames past the end repeating the last (history holds the last min(T, W) frames at its end)
      while (s->windows_run == 0 || s->next_start - s->stride + W < T) {
        for (int64_t t = 0; t < W; ++t) {
          const int64_t f = std::min(s->next_start + t, T - 1);
          const int64_t src = W - (T - f);
          std::copy(s->history.begin() + src * D, s->history.begin() + (src + 1) * D, s->window_in.begin() + t * D);
        }
        run_window(s, s->window_in.data());
        blend_window(s, s->next_start);
        s->next_start += s->stride;
      }
    } else if (T < W) {  // a short stream: its frames, then the last one repeated (retarget_motion's padding)
      for (int64_t t = 0; t < W; ++t) {
        const int64_t src = std::min(t, T - 1) + (W - T);  // history holds the T frames at its end
        std::copy(s->history.begin() + src * D, s->history.begin() + (src + 1) * D, s->window_in.begin() + t * D);
      }
      run_window(s, s->window_in.data());
      blend_window(s, 0);
    } else if (s->next_start == 0 || last_end < T) {  // a window aligned to the end
      run_window(s, s->history.data());
      blend_window(s, T - W);
    }
    *written = static_cast<int32_t>(emit(s, T, out));
    s->flushed = true;
    return MF_OK;
  });
}

}  // extern "C"
