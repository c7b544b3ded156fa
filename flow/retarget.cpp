// Retargeting with a trained codebook flow (see retarget.h).
#include "flow/retarget.h"

#include <algorithm>
#include <cmath>
#include <stdexcept>

#include "core/autograd.h"
#include "core/kernels/crossfade.h"
#include "core/ops/nn.h"
#include "flow/continuous_sampler.h"
#include "kinematics/character/motion_features.h"
#include "nn/run_checkpoint.h"

namespace mf::flow {

FlowRun load_flow_run(const std::string& path, const kin::SpecSearchPaths& search) {
  const auto [ck, file] = load_run_checkpoint(path, "flow", "flow", "train-flow");
  FlowRun r;
  r.path = file;
  r.config = ck.config;
  const nlohmann::json& id = ck.config.at("identity");
  r.pair = load_flow_pair(id.at("source_tokenizer").get<std::string>(), id.at("target_tokenizer").get<std::string>(),
                          id.at("conditions").get<std::vector<std::string>>(), search);
  {
    const nlohmann::json& t = ck.config.at("train");
    r.pair.condition_segments = t.value("segment_condition", false) ? t.value("coupling_segments", int64_t{1}) : 1;
  }
  const FlowArch arch = flow_arch_from_json(ck.config.at("arch"), file);
  // train.latent alone decides (a discrete checkpoint may carry a stray arch.code_dim)
  const bool continuous = ck.config.at("train").value("latent", std::string("discrete")) == "continuous";
  if (continuous) {
    const int64_t C = continuous_code_dim(r.pair);
    if (C != arch.code_dim)
      throw std::runtime_error(file + ": the continuous flow was trained on code_dim " + std::to_string(arch.code_dim) +
                               ", the tokenizers now have " + std::to_string(C));
    r.continuous = std::make_shared<ContinuousFlowModel>(arch, 0);
    load_module_state(ck, *r.continuous);
    r.continuous->eval();
    r.continuous->prepare_inference();
  } else {
    r.model = std::make_shared<FlowModel>(arch, 0);
    load_module_state(ck, *r.model);
    r.model->eval();
    r.model->prepare_inference();
  }
  r.kappa.exponent = ck.config.at("train").value("kappa_exponent", 1.0);
  if (int64_t(r.pair.conditions.size()) != arch.num_conditions)
    throw std::runtime_error(file + ": the model has " + std::to_string(arch.num_conditions) + " conditions, the pair " +
                             std::to_string(r.pair.conditions.size()));
  return r;
}

int64_t condition_index(const FlowRun& run, const std::string& name) {
  std::string all;
  for (size_t c = 0; c < run.pair.conditions.size(); ++c) {
    if (run.pair.conditions[c].name == name) return static_cast<int64_t>(c);
    all += (c ? ", " : "") + run.pair.conditions[c].name;
  }
  throw std::invalid_argument("condition '" + name + "' is not in the model's set (" + all + ")");
}

const kin::LoadedCharacter& input_character(const FlowRun& run, bool reverse) {
  return reverse ? run.pair.target_lc : run.pair.source_lc;
}
const kin::LoadedCharacter& output_character(const FlowRun& run, bool reverse) {
  return reverse ? run.pair.source_lc : run.pair.target_lc;
}

PosteriorFn model_posterior(FlowModel& model, bool reverse, int64_t c, const Tensor& phi_in, double guidance) {
  FlowModel* m = &model;
  const bool need_null = c == 0 || guidance != 1.0, need_cond = c != 0 && guidance != 0.0;
  Tensor phi = phi_in.defined() ? phi_in.contiguous() : Tensor();
  const int64_t dim = phi.defined() ? phi.size(1) : 0;
  return [m, reverse, c, phi, dim, guidance, need_null, need_cond](const IndexTensor& x, double q) {
    NoGradGuard ng;
    const int64_t N = x.size(0), L = x.size(1);
    const int64_t copies = (need_null ? 1 : 0) + (need_cond ? 1 : 0), R = copies * N;
    FlowInput in;
    in.tokens = IndexTensor::empty({R, L});
    in.q.assign(static_cast<size_t>(R), static_cast<float>(q));
    in.cond = Tensor::empty({R, m->cond_input_dim()});
    in.null_mask = Tensor::empty({R, 1});
    in.direction = IndexTensor::full({R}, reverse ? 1 : 0);
    for (int64_t k = 0; k < copies; ++k) {
      const bool is_null = need_null && k == 0;
      std::copy(x.data(), x.data() + N * L, in.tokens.data() + k * N * L);
      m->condition_input(in.cond.data(), k * N, N, is_null ? 0 : c, is_null ? nullptr : phi.data(), is_null ? 0 : dim);
      std::fill(in.null_mask.data() + k * N, in.null_mask.data() + (k + 1) * N, is_null ? 1.0f : 0.0f);
    }
    Tensor h = m->encode(in);
    Tensor p = softmax(reverse ? m->logits_source(h) : m->logits_target(h));  // [R, L, V]
    if (copies == 1) return p;
    return guided_posterior(p.narrow0(0, N), p.narrow0(N, N), guidance);
  };
}

IndexTensor sample_codes(FlowModel& model, const IndexTensor& codes, int64_t c, const Tensor& phi, bool reverse,
                         double guidance, const SamplerOptions& so, const IndexTensor* fixed) {
  const int64_t Vs = model.arch.source_vocab, Vt = model.arch.target_vocab;
  IndexTensor x0 = codes.clone();
  if (reverse)  // source codes are unified ids already; target codes are offset by Vs
    for (int64_t i = 0; i < x0.numel(); ++i) x0.data()[i] += static_cast<int32_t>(Vs);
  const int64_t out_offset = reverse ? 0 : Vs, V = reverse ? Vs : Vt;
  return euler_sample(model_posterior(model, reverse, c, c == 0 ? Tensor() : phi, guidance), x0, out_offset, V, so,
                      nullptr, fixed);
}

IndexTensor retarget_tokens(FlowRun& run, const IndexTensor& codes, const Tensor& phi, const RetargetOptions& o,
                            const IndexTensor* fixed, int first_step) {
  if (!run.model)
    throw std::invalid_argument("retarget_tokens: " + run.path + " is a continuous-latent flow run (no tokens)");
  const int64_t c = condition_index(run, o.condition);
  if (run.fast && !o.sample && run.pair.condition_segments == 1) {
    // one window at a time through the graph-free sampler (flow/fast_sampler.h)
    const IndexTensor in = codes.contiguous(), held = fixed ? fixed->contiguous() : IndexTensor();
    const int64_t N = in.size(0), L = in.size(1);
    if (fixed && (held.size(0) != N || held.size(1) != L))
      throw std::invalid_argument("retarget_tokens: fixed is " + held.shape().str() + ", codes " + in.shape().str());
    const Tensor ph = c != 0 ? phi.contiguous() : Tensor();
    const int64_t dim = c != 0 ? ph.size(1) : 0;
    IndexTensor out = IndexTensor::empty({N, L});
    TokenSampleRequest req;
    req.condition = c;
    req.phi_dim = dim;
    req.guidance = o.guidance;
    req.steps = o.steps;
    req.reverse = o.reverse;
    req.first_step = first_step;
    for (int64_t n = 0; n < N; ++n) {
      req.phi = c != 0 ? ph.data() + n * dim : nullptr;
      req.held = fixed ? held.data() + n * L : nullptr;
      run.fast->sample(req, in.data() + n * L, out.data() + n * L);
    }
    return out;
  }
  SamplerOptions so;
  so.steps = o.steps;
  so.sample = o.sample;
  so.seed = o.seed;
  so.kappa = run.kappa;
  so.first_step = first_step;
  return sample_codes(*run.model, codes, c, phi, o.reverse, o.guidance, so, fixed);
}

Stitching parse_stitching(const std::string& name) {
  if (name == "tokens") return Stitching::tokens;
  if (name == "tokens-one-pass") return Stitching::tokens_one_pass;
  if (name == "crossfade") return Stitching::crossfade;
  throw std::invalid_argument("stitching '" + name + "': expected tokens, tokens-one-pass or crossfade");
}
const char* stitching_name(Stitching s) {
  return s == Stitching::tokens ? "tokens" : s == Stitching::tokens_one_pass ? "tokens-one-pass" : "crossfade";
}

EncodedWindows encode_windows(FlowRun& run, const Tensor& windows, const RetargetOptions& o) {
  NoGradGuard ng;
  const vq::LoadedTokenizer& in_tok = o.reverse ? run.pair.target_tok : run.pair.source_tok;
  const int64_t c = condition_index(run, o.condition);
  EncodedWindows e;
  if (c != 0) e.phi = condition_input_features(run.pair, o.reverse, windows.transpose_last2().contiguous(), c);
  if (!run.continuous) e.codes = in_tok.model->encode(windows);
  return e;
}

namespace {

// RetargetOptions::candidates: r holds candidate 0 (the plain sampler's tokens and decode);
// K - 1 sampled proposals are added in one batch and every window keeps the proposal whose
// decoded features are closest to phi [N, dim] (sum over features of ((phi_out - phi) / std_c)^2,
// the first of equals).
// With `fixed` [N, L] every proposal holds the same tokens (token-space stitching).
void pick_best_candidates(FlowRun& run, const Tensor& phi, int64_t c, const RetargetOptions& o, WindowResult& r,
                          const IndexTensor* fixed = nullptr, int first_step = 0) {
  const vq::LoadedTokenizer& out_tok = o.reverse ? run.pair.source_tok : run.pair.target_tok;
  const kin::LoadedCharacter& out_lc = output_character(run, o.reverse);
  const kin::FeatureStats& out_stats = o.reverse ? run.pair.source_stats : run.pair.target_stats;
  const kin::ConditionTerm& out_term = o.reverse ? run.pair.conditions[c].source : run.pair.conditions[c].target;
  // phi is the condition input (condition_input_features): its first dim columns are the whole
  // window's Phi, which the ranking compares; `stride` columns per row
  const int64_t N = r.input_codes.size(0), L = r.input_codes.size(1), K = o.candidates, stride = phi.size(1);
  const int64_t dim = out_term.dim();
  r.output = r.output.contiguous();
  const int64_t Do = r.output.size(1), W = r.output.size(2);
  IndexTensor codes = IndexTensor::empty({(K - 1) * N, L}), held;
  if (fixed) held = IndexTensor::empty({(K - 1) * N, L});
  Tensor phis = Tensor::empty({(K - 1) * N, stride});
  for (int64_t k = 0; k + 1 < K; ++k) {
    std::copy(r.input_codes.data(), r.input_codes.data() + N * L, codes.data() + k * N * L);
    std::copy(phi.data(), phi.data() + N * stride, phis.data() + k * N * stride);
    if (fixed) std::copy(fixed->data(), fixed->data() + N * L, held.data() + k * N * L);
  }
  RetargetOptions so = o;
  so.sample = true;
  so.seed = o.seed + 0x9e3779b97f4a7c15ull;  // not the plain sampler's stream (candidate 0 with --sample)
  const IndexTensor proposals = retarget_tokens(run, codes, phis, so, fixed ? &held : nullptr, first_step);
  const Tensor decoded = out_tok.model->decode(proposals).contiguous();  // [(K-1) N, Do, W]
  auto features = [&](const Tensor& dec) {
    return kin::condition_features(dec.transpose_last2().contiguous(), out_stats, *out_lc.character, out_term, run.pair.fps)
        .contiguous();
  };
  const Tensor f0 = features(r.output), fk = features(decoded);
  const std::vector<float> sd = run.model->condition_std(c, dim);
  auto error = [&](const Tensor& f, int64_t row, int64_t n) {
    double e = 0;
    for (int64_t j = 0; j < dim; ++j) {
      const double d = (double(f.data()[row * dim + j]) - double(phi.data()[n * stride + j])) / sd[j];
      e += d * d;
    }
    return e;
  };
  for (int64_t n = 0; n < N; ++n) {
    double best = error(f0, n, n);
    int64_t pick = -1;
    for (int64_t k = 0; k + 1 < K; ++k) {
      const double e = error(fk, k * N + n, n);
      if (e < best) best = e, pick = k;
    }
    if (pick < 0) continue;
    const int64_t row = pick * N + n;
    std::copy(proposals.data() + row * L, proposals.data() + (row + 1) * L, r.output_codes.data() + n * L);
    std::copy(decoded.data() + row * Do * W, decoded.data() + (row + 1) * Do * W, r.output.data() + n * Do * W);
  }
}

}  // namespace

WindowResult retarget_windows(FlowRun& run, const Tensor& windows, const RetargetOptions& o) {
  NoGradGuard ng;
  const vq::LoadedTokenizer& in_tok = o.reverse ? run.pair.target_tok : run.pair.source_tok;
  const vq::LoadedTokenizer& out_tok = o.reverse ? run.pair.source_tok : run.pair.target_tok;
  const int64_t c = condition_index(run, o.condition);
  EncodedWindows e = encode_windows(run, windows, o);
  WindowResult r;
  if (run.continuous) {
    // z_in -> Euler ODE -> z_out -> the output decoder (no quantisation on either side)
    const Tensor z = in_tok.model->encode_latent(windows);  // [N, C_code, L] (input checked)
    const Tensor z_out = transport_latents(*run.continuous, z, c, e.phi, o.reverse, o.guidance, o.steps);
    r.output = out_tok.model->decoder->forward(z_out);
    return r;
  }
  r.input_codes = e.codes;
  r.output_codes = retarget_tokens(run, r.input_codes, e.phi, o);
  r.output = out_tok.model->decode(r.output_codes);
  if (o.candidates > 1 && c != 0) pick_best_candidates(run, e.phi, c, o, r);
  return r;
}

TokenChain::TokenChain(FlowRun& run, const RetargetOptions& o) : run_(&run), o_(o) {
  if (!run.model)
    throw std::invalid_argument("token stitching: " + run.path + " is a continuous-latent flow run (no tokens)");
  const vq::LoadedTokenizer& out_tok = o.reverse ? run.pair.source_tok : run.pair.target_tok;
  const int64_t W = run.pair.window, f = out_tok.model->arch.downsample_factor();
  L_ = W / f;
  frames_per_token_ = f;
  stride_ = o.stride < 1 ? W / 2 : o.stride;
  if (stride_ % f != 0 || stride_ > W)
    throw std::invalid_argument("token stitching: the stride must be a multiple of " + std::to_string(f) +
                                " frames (one token) and at most the window, " + std::to_string(W) + " (got " +
                                std::to_string(stride_) + ")");
  new_tokens_ = stride_ / f;
  // the held share (L - S) / L of positions is the share the path has jumped at q = kappa^-1(share)
  first_step_ = first_step_for_held(double(L_ - new_tokens_) / double(L_), run.kappa, o.steps);
}

void TokenChain::push(const IndexTensor& codes, const Tensor& phi) {
  NoGradGuard ng;
  const int64_t O = windows_ == 0 ? 0 : L_ - new_tokens_;  // held positions
  IndexTensor fixed = IndexTensor::full({1, L_}, -1);
  for (int64_t j = 0; j < O; ++j) fixed.data()[j] = tokens_[tokens_.size() - size_t(O) + size_t(j)];
  RetargetOptions o = o_;
  o.seed = o_.seed + 0x632be59bd9b4e019ull * static_cast<uint64_t>(windows_);  // a stream per window
  const int first_step = O > 0 ? first_step_ : 0;
  WindowResult r;
  r.input_codes = codes;
  r.output_codes = retarget_tokens(*run_, codes, phi, o, &fixed, first_step);
  const int64_t c = condition_index(*run_, o.condition);
  if (o.candidates > 1 && c != 0) {
    const vq::LoadedTokenizer& out_tok = o.reverse ? run_->pair.source_tok : run_->pair.target_tok;
    r.output = out_tok.model->decode(r.output_codes);
    pick_best_candidates(*run_, phi, c, o, r, &fixed, first_step);
  }
  for (int64_t j = O; j < L_; ++j) tokens_.push_back(r.output_codes.data()[j]);
  ++windows_;
}

IndexTensor TokenChain::tokens(int64_t b, int64_t e) const {
  if (b < first_ || b > e || e > end())
    throw std::out_of_range("TokenChain::tokens: [" + std::to_string(b) + ", " + std::to_string(e) + ") outside [" +
                            std::to_string(first_) + ", " + std::to_string(end()) + ")");
  IndexTensor t = IndexTensor::empty({1, e - b});
  std::copy(tokens_.begin() + (b - first_), tokens_.begin() + (e - first_), t.data());
  return t;
}

void TokenChain::discard_before(int64_t index) {
  // the last L - S tokens stay: the next window holds them
  index = std::min(index, end() - (L_ - new_tokens_));
  if (index <= first_) return;
  tokens_.erase(tokens_.begin(), tokens_.begin() + (index - first_));
  first_ = index;
}

namespace {

// [N, D, W] windows of features f [T, D] starting at `starts` (frames past the end repeat the last row).
Tensor cut_windows(const Tensor& f, const std::vector<int64_t>& starts, int64_t W) {
  const int64_t T = f.size(0), D = f.size(1), N = static_cast<int64_t>(starts.size());
  Tensor windows = Tensor::empty({N, D, W});
  for (int64_t n = 0; n < N; ++n)
    for (int64_t t = 0; t < W; ++t) {
      const int64_t src = std::min(starts[n] + t, T - 1);  // pads a short clip with its last frame
      for (int64_t d = 0; d < D; ++d) windows.data()[(n * D + d) * W + t] = f.data()[src * D + d];
    }
  return windows;
}

// retarget_motion with token-space stitching.
kin::Motion token_stitched_motion(FlowRun& run, const kin::Motion& input, const RetargetOptions& o) {
  if (input.frames.empty()) throw std::invalid_argument("retarget: the input motion has no frames");
  NoGradGuard ng;
  const kin::LoadedCharacter& in_lc = input_character(run, o.reverse);
  const kin::LoadedCharacter& out_lc = output_character(run, o.reverse);
  const kin::FeatureStats& in_stats = o.reverse ? run.pair.target_stats : run.pair.source_stats;
  const kin::FeatureStats& out_stats = o.reverse ? run.pair.source_stats : run.pair.target_stats;
  const vq::LoadedTokenizer& out_tok = o.reverse ? run.pair.source_tok : run.pair.target_tok;
  TokenChain chain(run, o);
  const int64_t T = static_cast<int64_t>(input.frames.size()), W = run.pair.window, stride = chain.stride();
  const int64_t N = 1 + (std::max<int64_t>(T - W, 0) + stride - 1) / stride;
  std::vector<int64_t> starts(static_cast<size_t>(N));
  for (int64_t n = 0; n < N; ++n) starts[n] = n * stride;
  const Tensor f = kin::normalize_features(kin::encode_motion(*in_lc.character, input, in_lc.contact), in_stats);
  const EncodedWindows e = encode_windows(run, cut_windows(f, starts, W), o);
  for (int64_t n = 0; n < N; ++n)
    chain.push(e.codes.narrow0(n, 1).contiguous(), e.phi.defined() ? e.phi.narrow0(n, 1).contiguous() : Tensor());
  const int64_t Do = out_tok.model->arch.input_dim;
  Tensor blended;
  if (o.stitching == Stitching::tokens_one_pass) {
    const Tensor decoded = out_tok.model->decode(chain.tokens(0, chain.end()));  // [1, Do, W + (N - 1) stride]
    const Tensor frames = decoded.transpose_last2().contiguous();
    blended = Tensor::from(Shape{T, Do}, frames.data());  // the first T of the padded clip's frames
  } else {
    // each window's L tokens decoded alone (one batch), cross-faded
    const IndexTensor all = chain.tokens(0, chain.end());
    const int64_t L = chain.tokens_per_window(), S = chain.new_tokens();
    IndexTensor per_window = IndexTensor::empty({N, L});
    for (int64_t n = 0; n < N; ++n) std::copy(all.data() + n * S, all.data() + n * S + L, per_window.data() + n * L);
    blended = crossfade_windows(out_tok.model->decode(per_window), starts, T);
  }
  const Tensor feats = kin::denormalize_features(blended, out_stats);
  return kin::decode_motion(*out_lc.character, feats, input.fps, kin::trajectory_start(*in_lc.character, input));
}

}  // namespace

Tensor crossfade_windows(const Tensor& windows, const std::vector<int64_t>& starts, int64_t T) {
  const Tensor out = windows.contiguous();
  const int64_t N = out.size(0), Do = out.size(1), W = out.size(2);
  if (N != static_cast<int64_t>(starts.size()))
    throw std::invalid_argument("crossfade_windows: " + std::to_string(N) + " windows, " + std::to_string(starts.size()) +
                                " starts");
  std::vector<double> acc(static_cast<size_t>(T * Do), 0.0), wsum(static_cast<size_t>(T), 0.0);
  for (int64_t n = 0; n < N; ++n)  // window n is channel-first [Do, W]: frame step 1, channel step W
    crossfade_accumulate(acc.data(), wsum.data(), out.data() + n * Do * W, W, Do, 1, W, starts[n], 0, T);
  for (int64_t t = 0; t < T; ++t)
    if (wsum[t] <= 0) throw std::invalid_argument("crossfade_windows: frame " + std::to_string(t) + " is in no window");
  Tensor blended = Tensor::empty({T, Do});
  crossfade_resolve(blended.data(), acc.data(), wsum.data(), T, Do);
  return blended;
}

kin::Motion windowed_motion(const kin::LoadedCharacter& in_lc, const kin::FeatureStats& in_stats,
                            const kin::LoadedCharacter& out_lc, const kin::FeatureStats& out_stats, const kin::Motion& input,
                            int64_t W, int64_t stride, const std::function<Tensor(const Tensor&)>& map_windows) {
  if (input.frames.empty()) throw std::invalid_argument("retarget: the input motion has no frames");
  const int64_t T = static_cast<int64_t>(input.frames.size());
  if (stride < 1) stride = std::max<int64_t>(1, W / 2);
  Tensor f = kin::normalize_features(kin::encode_motion(*in_lc.character, input, in_lc.contact), in_stats);  // [T, D]
  const int64_t Tp = std::max(T, W);
  // window starts: 0, stride, ..., and one ending at the last frame
  std::vector<int64_t> starts;
  for (int64_t s = 0; s + W <= Tp; s += stride) starts.push_back(s);
  if (starts.back() + W < Tp) starts.push_back(Tp - W);
  const int64_t N = static_cast<int64_t>(starts.size());
  const Tensor out = map_windows(cut_windows(f, starts, W)).contiguous();
  if (out.ndim() != 3 || out.size(0) != N || out.size(2) != W)
    throw std::runtime_error("windowed_motion: the window map returned " + out.shape().str());
  const Tensor blended = crossfade_windows(out, starts, T);
  Tensor feats = kin::denormalize_features(blended, out_stats);
  const kin::TrajectoryStart start = kin::trajectory_start(*in_lc.character, input);
  return kin::decode_motion(*out_lc.character, feats, input.fps, start);
}

kin::Motion retarget_motion(FlowRun& run, const kin::Motion& input, const RetargetOptions& o) {
  if (o.stitching != Stitching::crossfade && !run.continuous) return token_stitched_motion(run, input, o);
  const kin::FeatureStats& in_stats = o.reverse ? run.pair.target_stats : run.pair.source_stats;
  const kin::FeatureStats& out_stats = o.reverse ? run.pair.source_stats : run.pair.target_stats;
  return windowed_motion(input_character(run, o.reverse), in_stats, output_character(run, o.reverse), out_stats, input,
                         run.pair.window, o.stride, [&](const Tensor& windows) { return retarget_windows(run, windows, o).output; });
}

}  // namespace mf::flow
