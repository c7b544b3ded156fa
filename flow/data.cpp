// Flow training data from tokenizers and datasets (see data.h).
#include "flow/data.h"

#include <cmath>
#include <stdexcept>

#include "core/autograd.h"
#include "vq/motion_io.h"

namespace mf::flow {

FlowPair load_flow_pair(const std::string& src_path, const std::string& tgt_path, const std::vector<std::string>& names,
                        const kin::SpecSearchPaths& search) {
  FlowPair p;
  p.source_tok = vq::load_tokenizer(src_path);
  p.target_tok = vq::load_tokenizer(tgt_path);
  p.source_tok.model->freeze();
  p.target_tok.model->freeze();
  p.source_lc = vq::load_tokenizer_character(p.source_tok, search);
  p.target_lc = vq::load_tokenizer_character(p.target_tok, search);
  p.source_stats = vq::tokenizer_stats(p.source_tok);
  p.target_stats = vq::tokenizer_stats(p.target_tok);
  const double fs = vq::tokenizer_fps(p.source_tok), ft = vq::tokenizer_fps(p.target_tok);
  if (std::fabs(fs - ft) > 1e-6 * fs)
    throw std::runtime_error(tgt_path + ": tokenizer trained at " + std::to_string(ft) + " fps, the source tokenizer (" +
                             src_path + ") at " + std::to_string(fs));
  p.fps = fs;
  const int64_t ws = p.source_tok.config.at("train").value("window", int64_t{32});
  const int64_t wt = p.target_tok.config.at("train").value("window", int64_t{32});
  if (ws != wt) throw std::runtime_error(tgt_path + ": window " + std::to_string(wt) + " frames, the source tokenizer's is " +
                                         std::to_string(ws));
  if (ws % p.source_tok.model->arch.downsample_factor() || ws % p.target_tok.model->arch.downsample_factor() ||
      ws / p.source_tok.model->arch.downsample_factor() != ws / p.target_tok.model->arch.downsample_factor())
    throw std::runtime_error(tgt_path + ": the two tokenizers give different token counts per window");
  p.window = ws;
  p.conditions = kin::build_condition_set(p.source_lc, p.target_lc, names);
  return p;
}

int64_t condition_segments_of(const FlowTrainOptions& train) {
  return train.segment_condition ? train.coupling_segments : 1;
}

Tensor dataset_windows(const kin::Dataset& ds, const kin::FeatureStats& stats, kin::SplitPart part, int64_t window,
                       int64_t stride) {
  std::vector<int> clips = ds.clip_indices(part);
  if (clips.empty()) clips = ds.clip_indices(kin::SplitPart::Train);
  const int64_t D = ds.layout().dim;
  int64_t n = 0;
  for (int ci : clips) n += static_cast<int64_t>(kin::window_starts(ds.clips()[ci].num_frames(), int(window), int(stride)).size());
  Tensor out = Tensor::empty({n, D, window});
  int64_t row = 0;
  for (int ci : clips) {
    const kin::DatasetClip& clip = ds.clips()[ci];
    Tensor f = kin::normalize_features(clip.features, stats);  // [T, D]
    for (int s : kin::window_starts(clip.num_frames(), int(window), int(stride))) {
      float* dst = out.data() + row * D * window;
      for (int64_t t = 0; t < window; ++t)
        for (int64_t d = 0; d < D; ++d) dst[d * window + t] = f.data()[(s + t) * D + d];
      ++row;
    }
  }
  return out;
}

int64_t continuous_code_dim(const FlowPair& pair) {
  const int64_t cs = pair.source_tok.model->arch.code_dim, ct = pair.target_tok.model->arch.code_dim;
  if (cs != ct)
    throw std::invalid_argument("continuous-latent flow: the source tokenizer " + pair.source_tok.path + " has code_dim " +
                                std::to_string(cs) + " but the target tokenizer " + pair.target_tok.path +
                                " has code_dim " + std::to_string(ct) + " (the latents must have the same width)");
  return cs;
}

namespace {

// The segment condition's input: [whole-window Phi ; the S segments' Phi] per row.
// phi [N, dim], segments [N, S dim], both contiguous -> [N, (1 + S) dim]
Tensor window_and_segment_features(const Tensor& phi, const Tensor& segments) {
  const int64_t n = phi.size(0), dim = phi.size(1), w = segments.size(1), wi = dim + w;
  Tensor out = Tensor::empty({n, wi});
  for (int64_t i = 0; i < n; ++i) {
    std::copy(phi.data() + i * dim, phi.data() + (i + 1) * dim, out.data() + i * wi);
    std::copy(segments.data() + i * w, segments.data() + (i + 1) * w, out.data() + i * wi + dim);
  }
  return out;
}

}  // namespace

FlowSide make_flow_side(const FlowPair& pair, bool target_side, const Tensor& windows, bool with_latents,
                        int64_t segments) {
  const vq::LoadedTokenizer& tok = target_side ? pair.target_tok : pair.source_tok;
  const kin::LoadedCharacter& lc = target_side ? pair.target_lc : pair.source_lc;
  const kin::FeatureStats& stats = target_side ? pair.target_stats : pair.source_stats;
  NoGradGuard ng;
  const int64_t N = windows.size(0), D = windows.size(1), W = windows.size(2);
  if (D != tok.model->arch.input_dim)
    throw std::invalid_argument(tok.path + ": windows have " + std::to_string(D) + " features, the tokenizer expects " +
                                std::to_string(tok.model->arch.input_dim));
  FlowSide side;
  side.vocab = tok.model->arch.nb_code;
  const int64_t L = W / tok.model->arch.downsample_factor();
  side.tokens = IndexTensor::empty({N, L});
  if (with_latents) side.latents = Tensor::empty({N, tok.model->arch.code_dim, L});
  side.features.resize(pair.conditions.size());
  for (size_t c = 1; c < pair.conditions.size(); ++c) {
    const kin::ConditionTerm& term = target_side ? pair.conditions[c].target : pair.conditions[c].source;
    side.features[c] = Tensor::empty({N, term.dim()});
  }
  if (segments < 1 || W % segments)
    throw std::invalid_argument("coupling_segments " + std::to_string(segments) + " does not divide the window of " +
                                std::to_string(W) + " frames");
  if (pair.condition_segments > 1 && pair.condition_segments != segments)
    throw std::invalid_argument("segment condition of " + std::to_string(pair.condition_segments) +
                                " segments, but the coupling's are " + std::to_string(segments));
  if (segments > 1) {
    side.segment_features.resize(pair.conditions.size());
    for (size_t c = 1; c < pair.conditions.size(); ++c)
      side.segment_features[c] = Tensor::empty({N, segments * side.features[c].size(1)});
  }
  const int64_t chunk = 256;
  for (int64_t s = 0; s < N; s += chunk) {
    const int64_t n = std::min(chunk, N - s);
    Tensor x = windows.narrow0(s, n).contiguous();
    // one encoder pass: the tokens are the latent's nearest codes (exactly VqVae::encode)
    const Tensor z = tok.model->encode_latent(x);  // [n, C_code, L]
    IndexTensor codes = tok.model->quantize_latent(z);
    std::copy(codes.data(), codes.data() + n * L, side.tokens.data() + s * L);
    if (with_latents) {
      const Tensor zc = z.contiguous();
      std::copy(zc.data(), zc.data() + zc.numel(), side.latents.data() + s * zc.size(1) * L);
    }
    Tensor xw = x.transpose_last2().contiguous();  // [n, W, D]
    for (size_t c = 1; c < pair.conditions.size(); ++c) {
      const kin::ConditionTerm& term = target_side ? pair.conditions[c].target : pair.conditions[c].source;
      Tensor phi = kin::condition_features(xw, stats, *lc.character, term, pair.fps).contiguous();
      std::copy(phi.data(), phi.data() + phi.numel(), side.features[c].data() + s * term.dim());
    }
    for (size_t c = 1; segments > 1 && c < pair.conditions.size(); ++c) {
      const kin::ConditionTerm& term = target_side ? pair.conditions[c].target : pair.conditions[c].source;
      const Tensor seg = segment_condition_features(xw, stats, *lc.character, term, pair.fps, segments);
      std::copy(seg.data(), seg.data() + seg.numel(), side.segment_features[c].data() + s * seg.size(1));
    }
  }
  if (pair.condition_segments > 1) {
    side.input_features.resize(pair.conditions.size());
    for (size_t c = 1; c < pair.conditions.size(); ++c)
      side.input_features[c] = window_and_segment_features(side.features[c], side.segment_features[c]);
  }
  return side;
}

Tensor segment_condition_features(const Tensor& xw_in, const kin::FeatureStats& stats, const kin::Character& character,
                                  const kin::ConditionTerm& term, double fps, int64_t segments) {
  const Tensor xw = xw_in.contiguous();
  const int64_t n = xw.size(0), W = xw.size(1), D = xw.size(2), dim = term.dim();
  if (segments < 1 || W % segments)
    throw std::invalid_argument("segment_condition_features: " + std::to_string(segments) +
                                " segments do not divide the window of " + std::to_string(W) + " frames");
  const int64_t Wseg = W / segments, w = segments * dim;
  Tensor out = Tensor::empty({n, w});
  Tensor seg = Tensor::empty({n, Wseg, D});
  for (int64_t g = 0; g < segments; ++g) {
    for (int64_t i = 0; i < n; ++i)  // frames [g Wseg, (g + 1) Wseg) of each window
      std::copy(xw.data() + (i * W + g * Wseg) * D, xw.data() + (i * W + (g + 1) * Wseg) * D, seg.data() + i * Wseg * D);
    const Tensor phi = kin::condition_features(seg, stats, character, term, fps).contiguous();
    for (int64_t i = 0; i < n; ++i) std::copy(phi.data() + i * dim, phi.data() + (i + 1) * dim, out.data() + i * w + g * dim);
  }
  return out;
}

Tensor condition_input_features(const FlowPair& pair, bool input_is_target, const Tensor& xw_in, int64_t c) {
  const kin::ConditionTerm& term = input_is_target ? pair.conditions[c].target : pair.conditions[c].source;
  const kin::FeatureStats& stats = input_is_target ? pair.target_stats : pair.source_stats;
  const kin::Character& character = *(input_is_target ? pair.target_lc : pair.source_lc).character;
  const Tensor xw = xw_in.contiguous();
  const Tensor phi = kin::condition_features(xw, stats, character, term, pair.fps).contiguous();
  const int64_t S = pair.condition_segments;
  if (S <= 1) return phi;
  return window_and_segment_features(phi, segment_condition_features(xw, stats, character, term, pair.fps, S));
}

int64_t condition_input_dim(const FlowPair& pair, int64_t c) {
  if (c == 0) return 0;
  const int64_t dim = pair.conditions[c].source.dim();
  return pair.condition_segments > 1 ? (1 + pair.condition_segments) * dim : dim;
}

FeatureDecoder make_feature_decoder(const FlowPair& pair, bool target_side) {
  const vq::LoadedTokenizer* tok = target_side ? &pair.target_tok : &pair.source_tok;
  const kin::LoadedCharacter* lc = target_side ? &pair.target_lc : &pair.source_lc;
  const kin::FeatureStats* stats = target_side ? &pair.target_stats : &pair.source_stats;
  const std::vector<kin::PairCondition>* conds = &pair.conditions;
  const double fps = pair.fps;
  return [tok, lc, stats, conds, fps, target_side](const Tensor& z, int64_t c) {
    Tensor x = tok->model->decoder->forward(z);         // [B, D, W], frozen weights, grad to z
    Tensor xw = x.transpose_last2().contiguous();       // [B, W, D]
    const kin::ConditionTerm& term = target_side ? (*conds)[c].target : (*conds)[c].source;
    return kin::condition_features(xw, *stats, *lc->character, term, fps);
  };
}

FlowTrainData build_flow_train_data(const FlowPair& pair, const kin::Dataset& src_ds, const kin::Dataset& tgt_ds,
                                    int64_t stride, std::FILE* log, bool with_latents, int64_t coupling_segments) {
  auto check_ds = [](const kin::Dataset& ds, const vq::LoadedTokenizer& tok) {
    const std::string ch = tok.config.at("identity").value("character", "");
    if (ds.character() != ch)
      throw std::runtime_error(ds.source_path() + ": dataset of character '" + ds.character() + "', the tokenizer " +
                               tok.path + " is for '" + ch + "'");
  };
  check_ds(src_ds, pair.source_tok);
  check_ds(tgt_ds, pair.target_tok);
  FlowTrainData d;
  Tensor ws = dataset_windows(src_ds, pair.source_stats, kin::SplitPart::Source, pair.window, stride);
  Tensor wt = dataset_windows(tgt_ds, pair.target_stats, kin::SplitPart::Target, pair.window, stride);
  if (ws.size(0) == 0 || wt.size(0) == 0)
    throw std::runtime_error((ws.size(0) == 0 ? src_ds.source_path() : tgt_ds.source_path()) + ": no windows of " +
                             std::to_string(pair.window) + " frames");
  if (log) std::fprintf(log, "train-flow: tokenizing %lld source and %lld target windows\n", (long long)ws.size(0),
                        (long long)wt.size(0));
  d.source = make_flow_side(pair, false, ws, with_latents, coupling_segments);
  d.target = make_flow_side(pair, true, wt, with_latents, coupling_segments);
  for (const kin::PairCondition& pc : pair.conditions) {
    d.condition_names.push_back(pc.name);
    d.condition_dims.push_back(pc.source.dim());
    if (pair.condition_segments > 1)
      d.condition_input_dims.push_back(condition_input_dim(pair, int64_t(d.condition_dims.size()) - 1));
    if (pc.source.dim() != pc.target.dim())
      throw std::runtime_error("condition '" + pc.name + "': " + std::to_string(pc.source.dim()) + " source features but " +
                               std::to_string(pc.target.dim()) + " target features");
  }
  d.source_codebook = pair.source_tok.model->quantizer->codebook;
  d.target_codebook = pair.target_tok.model->quantizer->codebook;
  d.decode_target = make_feature_decoder(pair, true);
  d.decode_source = make_feature_decoder(pair, false);
  return d;
}

FlowTrainData build_flow_train_data(const FlowPair& pair, const kin::Dataset& src_ds, const kin::Dataset& tgt_ds,
                                    const FlowTrainOptions& train, std::FILE* log) {
  if (train.continuous()) continuous_code_dim(pair);  // throws when the widths differ
  if (pair.condition_segments != condition_segments_of(train))
    throw std::invalid_argument("build_flow_train_data: the pair's condition_segments (" +
                                std::to_string(pair.condition_segments) + ") is not the recipe's (" +
                                std::to_string(condition_segments_of(train)) + ")");
  return build_flow_train_data(pair, src_ds, tgt_ds, train.window_stride, log, train.continuous(), train.coupling_segments);
}

}  // namespace mf::flow
