// Retargeting with a trained codebook flow (see retarget.h).
#include "flow/retarget.h"

#include <algorithm>
#include <filesystem>
#include <stdexcept>

#include "core/autograd.h"
#include "core/ops/nn.h"
#include "flow/continuous_sampler.h"
#include "kinematics/motion_features.h"
#include "nn/checkpoint.h"
#include "nn/training_utils.h"

namespace mf::flow {

FlowRun load_flow_run(const std::string& path) {
  namespace fs = std::filesystem;
  std::string file = path;
  if (fs::is_directory(path)) {
    RunDir run(path, false);
    auto p = run.find_resume_checkpoint();
    if (!p) throw std::runtime_error(path + ": no checkpoint in " + run.checkpoint_dir() + " (is it a train-flow run directory?)");
    file = *p;
  }
  Checkpoint ck = load_checkpoint(file);
  if (!ck.config.is_object() || ck.config.value("kind", "") != "flow")
    throw std::runtime_error(file + ": not a flow checkpoint (config kind '" +
                             (ck.config.is_object() ? ck.config.value("kind", "") : std::string()) + "', expected 'flow')");
  FlowRun r;
  r.path = file;
  r.config = ck.config;
  const nlohmann::json& id = ck.config.at("identity");
  r.pair = load_flow_pair(id.at("source_tokenizer").get<std::string>(), id.at("target_tokenizer").get<std::string>(),
                          id.at("conditions").get<std::vector<std::string>>());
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
                         double guidance, const SamplerOptions& so) {
  const int64_t Vs = model.arch.source_vocab, Vt = model.arch.target_vocab;
  IndexTensor x0 = codes.clone();
  if (reverse)  // source codes are unified ids already; target codes are offset by Vs
    for (int64_t i = 0; i < x0.numel(); ++i) x0.data()[i] += static_cast<int32_t>(Vs);
  const int64_t out_offset = reverse ? 0 : Vs, V = reverse ? Vs : Vt;
  return euler_sample(model_posterior(model, reverse, c, c == 0 ? Tensor() : phi, guidance), x0, out_offset, V, so);
}

IndexTensor retarget_tokens(FlowRun& run, const IndexTensor& codes, const Tensor& phi, const RetargetOptions& o) {
  if (!run.model)
    throw std::invalid_argument("retarget_tokens: " + run.path + " is a continuous-latent flow run (no tokens)");
  SamplerOptions so;
  so.steps = o.steps;
  so.sample = o.sample;
  so.seed = o.seed;
  so.kappa = run.kappa;
  return sample_codes(*run.model, codes, condition_index(run, o.condition), phi, o.reverse, o.guidance, so);
}

namespace {

// RetargetOptions::candidates: r holds candidate 0 (the plain sampler's tokens and decode);
// K - 1 sampled proposals are added in one batch and every window keeps the proposal whose
// decoded features are closest to phi [N, dim] (sum over features of ((phi_out - phi) / std_c)^2,
// the first of equals).
void pick_best_candidates(FlowRun& run, const Tensor& phi, int64_t c, const RetargetOptions& o, WindowResult& r) {
  const vq::LoadedTokenizer& out_tok = o.reverse ? run.pair.source_tok : run.pair.target_tok;
  const kin::LoadedCharacter& out_lc = output_character(run, o.reverse);
  const kin::FeatureStats& out_stats = o.reverse ? run.pair.source_stats : run.pair.target_stats;
  const kin::ConditionTerm& out_term = o.reverse ? run.pair.conditions[c].source : run.pair.conditions[c].target;
  const int64_t N = r.input_codes.size(0), L = r.input_codes.size(1), K = o.candidates, dim = phi.size(1);
  r.output = r.output.contiguous();
  const int64_t Do = r.output.size(1), W = r.output.size(2);
  IndexTensor codes = IndexTensor::empty({(K - 1) * N, L});
  Tensor phis = Tensor::empty({(K - 1) * N, dim});
  for (int64_t k = 0; k + 1 < K; ++k) {
    std::copy(r.input_codes.data(), r.input_codes.data() + N * L, codes.data() + k * N * L);
    std::copy(phi.data(), phi.data() + N * dim, phis.data() + k * N * dim);
  }
  RetargetOptions so = o;
  so.sample = true;
  so.seed = o.seed + 0x9e3779b97f4a7c15ull;  // not the plain sampler's stream (candidate 0 with --sample)
  const IndexTensor proposals = retarget_tokens(run, codes, phis, so);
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
      const double d = (double(f.data()[row * dim + j]) - double(phi.data()[n * dim + j])) / sd[j];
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
  const kin::LoadedCharacter& in_lc = input_character(run, o.reverse);
  const kin::FeatureStats& in_stats = o.reverse ? run.pair.target_stats : run.pair.source_stats;
  WindowResult r;
  const int64_t c = condition_index(run, o.condition);
  Tensor phi;
  if (c != 0) {
    const kin::ConditionTerm& term = o.reverse ? run.pair.conditions[c].target : run.pair.conditions[c].source;
    phi = kin::condition_features(windows.transpose_last2().contiguous(), in_stats, *in_lc.character, term, run.pair.fps);
  }
  if (run.continuous) {
    // z_in -> Euler ODE -> z_out -> the output decoder (no quantisation on either side)
    const Tensor z = in_tok.model->encode_latent(windows);  // [N, C_code, L] (input checked)
    const Tensor z_out = transport_latents(*run.continuous, z, c, phi, o.reverse, o.guidance, o.steps);
    r.output = out_tok.model->decoder->forward(z_out);
    return r;
  }
  r.input_codes = in_tok.model->encode(windows);
  r.output_codes = retarget_tokens(run, r.input_codes, phi, o);
  r.output = out_tok.model->decode(r.output_codes);
  if (o.candidates > 1 && c != 0) pick_best_candidates(run, phi, c, o, r);
  return r;
}

kin::Motion windowed_motion(const kin::LoadedCharacter& in_lc, const kin::FeatureStats& in_stats,
                            const kin::LoadedCharacter& out_lc, const kin::FeatureStats& out_stats, const kin::Motion& input,
                            int64_t W, int64_t stride, const std::function<Tensor(const Tensor&)>& map_windows) {
  if (input.frames.empty()) throw std::invalid_argument("retarget: the input motion has no frames");
  const int64_t T = static_cast<int64_t>(input.frames.size());
  if (stride < 1) stride = std::max<int64_t>(1, W / 2);
  Tensor f = kin::normalize_features(kin::encode_motion(*in_lc.character, input, in_lc.contact), in_stats);  // [T, D]
  const int64_t D = f.size(1), Tp = std::max(T, W);
  // window starts: 0, stride, ..., and one ending at the last frame
  std::vector<int64_t> starts;
  for (int64_t s = 0; s + W <= Tp; s += stride) starts.push_back(s);
  if (starts.back() + W < Tp) starts.push_back(Tp - W);
  const int64_t N = static_cast<int64_t>(starts.size());
  Tensor windows = Tensor::empty({N, D, W});
  for (int64_t n = 0; n < N; ++n)
    for (int64_t t = 0; t < W; ++t) {
      const int64_t src = std::min(starts[n] + t, T - 1);  // pads a short clip with its last frame
      for (int64_t d = 0; d < D; ++d) windows.data()[(n * D + d) * W + t] = f.data()[src * D + d];
    }
  const Tensor out = map_windows(windows).contiguous();
  if (out.ndim() != 3 || out.size(0) != N || out.size(2) != W)
    throw std::runtime_error("windowed_motion: the window map returned " + out.shape().str());
  const int64_t Do = out.size(1);
  // triangular cross-fade of overlapping windows
  std::vector<double> acc(static_cast<size_t>(Tp * Do), 0.0), wsum(static_cast<size_t>(Tp), 0.0);
  for (int64_t n = 0; n < N; ++n)
    for (int64_t t = 0; t < W; ++t) {
      const double w = double(std::min(t + 1, W - t));
      const int64_t frame = starts[n] + t;
      wsum[frame] += w;
      for (int64_t d = 0; d < Do; ++d) acc[frame * Do + d] += w * out.data()[(n * Do + d) * W + t];
    }
  Tensor blended = Tensor::empty({T, Do});
  for (int64_t t = 0; t < T; ++t)
    for (int64_t d = 0; d < Do; ++d) blended.data()[t * Do + d] = static_cast<float>(acc[t * Do + d] / wsum[t]);
  Tensor feats = kin::denormalize_features(blended, out_stats);
  const kin::TrajectoryStart start = kin::trajectory_start(*in_lc.character, input);
  return kin::decode_motion(*out_lc.character, feats, input.fps, start);
}

kin::Motion retarget_motion(FlowRun& run, const kin::Motion& input, const RetargetOptions& o) {
  const kin::FeatureStats& in_stats = o.reverse ? run.pair.target_stats : run.pair.source_stats;
  const kin::FeatureStats& out_stats = o.reverse ? run.pair.source_stats : run.pair.target_stats;
  return windowed_motion(input_character(run, o.reverse), in_stats, output_character(run, o.reverse), out_stats, input,
                         run.pair.window, o.stride, [&](const Tensor& windows) { return retarget_windows(run, windows, o).output; });
}

}  // namespace mf::flow
