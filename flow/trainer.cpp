// The codebook-flow trainer (see trainer.h).
#include "flow/trainer.h"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <fstream>
#include <limits>
#include <optional>
#include <stdexcept>

#include "core/autograd.h"
#include "core/ops/elementwise.h"
#include "core/ops/linalg.h"
#include "core/ops/nn.h"
#include "core/ops/reduce.h"
#include "core/precision.h"
#include "flow/train_step.h"
#include "nn/checkpoint.h"
#include "nn/training_utils.h"

namespace mf::flow {

// Mean and std (population) of each feature column over the rows of both sides.
void flow_condition_stats(const FlowTrainData& d, std::vector<std::vector<double>>& mean,
                          std::vector<std::vector<double>>& stdv) {
  const size_t C = d.condition_names.size();
  mean.assign(C, {});
  stdv.assign(C, {});
  for (size_t c = 1; c < C; ++c) {
    const int64_t dim = d.condition_input_dim(c);
    std::vector<double> s(dim, 0.0), s2(dim, 0.0);
    int64_t n = 0;
    for (const FlowSide* side : {&d.source, &d.target}) {
      const Tensor& f = FlowTrainData::input_features_of(*side, c);
      for (int64_t r = 0; r < f.size(0); ++r, ++n)
        for (int64_t j = 0; j < dim; ++j) {
          const double v = f.data()[r * dim + j];
          s[j] += v;
          s2[j] += v * v;
        }
    }
    mean[c].resize(dim);
    stdv[c].resize(dim);
    for (int64_t j = 0; j < dim; ++j) {
      mean[c][j] = n ? s[j] / n : 0.0;
      stdv[c][j] = n ? std::sqrt(std::max(0.0, s2[j] / n - mean[c][j] * mean[c][j])) : 1.0;
    }
  }
}

void check_flow_conditions(const FlowTrainData& d) {
  const size_t C = d.condition_names.size();
  if (C == 0 || d.condition_names[0] != "null") throw std::invalid_argument("FlowTrainData: the condition set must start with null");
  if (d.condition_dims.size() != C) throw std::invalid_argument("FlowTrainData: condition_dims and condition_names differ in size");
  for (const FlowSide* side : {&d.source, &d.target}) {
    const char* who = side == &d.source ? "source" : "target";
    if (side->features.size() != C)
      throw std::invalid_argument(std::string("FlowTrainData: ") + who + " has features for " +
                                  std::to_string(side->features.size()) + " conditions, expected " + std::to_string(C));
    for (size_t c = 1; c < C; ++c)
      if (side->features[c].shape() != Shape{side->rows(), d.condition_dims[c]})
        throw std::invalid_argument(std::string("FlowTrainData: ") + who + " features of '" + d.condition_names[c] +
                                    "' are " + side->features[c].shape().str() + ", expected [" +
                                    std::to_string(side->rows()) + ", " + std::to_string(d.condition_dims[c]) + "]");
    if (d.condition_input_dims.empty()) continue;
    if (d.condition_input_dims.size() != C || side->input_features.size() != C)
      throw std::invalid_argument(std::string("FlowTrainData: ") + who + " has condition inputs for " +
                                  std::to_string(side->input_features.size()) + " conditions, expected " + std::to_string(C));
    for (size_t c = 1; c < C; ++c)
      if (side->input_features[c].shape() != Shape{side->rows(), d.condition_input_dims[c]})
        throw std::invalid_argument(std::string("FlowTrainData: ") + who + " condition inputs of '" +
                                    d.condition_names[c] + "' are " + side->input_features[c].shape().str() +
                                    ", expected [" + std::to_string(side->rows()) + ", " +
                                    std::to_string(d.condition_input_dims[c]) + "]");
  }
}

Tensor feature_loss_of_latent(const Tensor& z, const FeatureDecoder& decode, int64_t c, const Tensor& phi_in,
                              const Tensor& inv_std, const Tensor& keep, double denominator) {
  Tensor phi_hat = decode(z, c);                                    // [B, dim]
  Tensor diff = mul(sub(phi_hat, phi_in), inv_std);                 // [B, dim]
  Tensor per_row = sum(square(diff), 1);                            // [B]
  return div_scalar(sum_all(mul(per_row, keep)), static_cast<float>(denominator));
}

std::unique_ptr<AdamW> make_flow_optimizer(Module& model, const FlowTrainOptions& o) {
  // No weight decay on biases, norms and embeddings' null/positions (as is usual for transformers).
  ParamGroup decay, no_decay;
  no_decay.weight_decay = 0.0;
  for (const NamedTensor& p : model.named_parameters()) {
    const bool is_matrix = p.tensor.ndim() >= 2 && p.name.find("norm") == std::string::npos;
    (is_matrix ? decay : no_decay).params.push_back(p);
  }
  AdamWOptions ao;
  ao.lr = o.lr;
  ao.beta1 = o.beta1;
  ao.beta2 = o.beta2;
  ao.weight_decay = o.weight_decay;
  return std::make_unique<AdamW>(std::vector<ParamGroup>{decay, no_decay}, ao);
}

CosineWithWarmup make_flow_schedule(const FlowTrainOptions& o) {
  CosineWithWarmup schedule;
  schedule.base_lr = o.lr;
  schedule.min_lr = o.min_lr;
  schedule.warmup_steps = o.warmup;
  schedule.total_steps = o.iterations;
  schedule.validate();
  return schedule;
}

FlowPairDraw::FlowPairDraw(const FlowTrainOptions& o, const FlowTrainData& data)
    : k_(o.coupling_k), batch_(o.batch), segments_(o.coupling_segments), paired_(o.coupling == "paired"),
      coupling_(paired_ ? CouplingMethod::Random : parse_coupling_method(o.coupling)),
      metric_(parse_cost_metric(o.coupling_metric)) {
  rows_s.resize(k_);
  rows_t.resize(k_);
  pi.resize(k_);
  if (paired_ && data.source.rows() != data.target.rows())
    throw std::invalid_argument("coupling \"paired\": the source side has " + std::to_string(data.source.rows()) +
                                " windows and the target side " + std::to_string(data.target.rows()) +
                                "; the paired oracle needs the same clips on both (e.g. the target dataset made by "
                                "`prepare --keep source` from the source dataset's clips)");
  conditions_ = static_cast<int64_t>(data.condition_names.size());
  if (!o.condition_weights.empty()) {
    std::vector<double> w(static_cast<size_t>(conditions_), 1.0);
    for (const auto& [name, weight] : o.condition_weights) {
      const auto it = std::find(data.condition_names.begin(), data.condition_names.end(), name);
      if (it == data.condition_names.end()) {
        std::string all;
        for (const auto& n : data.condition_names) all += (all.empty() ? "" : ", ") + n;
        throw std::invalid_argument("train.condition_weights: '" + name + "' is not in the run's condition set (" + all + ")");
      }
      w[static_cast<size_t>(it - data.condition_names.begin())] = weight;
    }
    double total = 0;
    for (double v : w) total += v;
    if (!(total > 0)) throw std::invalid_argument("train.condition_weights: every condition has weight 0");
    double acc = 0;
    for (double v : w) cumulative_.push_back((acc += v) / total);
    cumulative_.back() = 1.0;
  }
  if (segments_ > 1) {
    // the segment columns' own statistics over both sides (as flow_condition_stats does for the
    // whole-window features): each column weighs alike in the coupling cost
    const size_t C = data.condition_names.size();
    seg_mean_.assign(C, {});
    seg_std_.assign(C, {});
    for (size_t c = 1; c < C; ++c) {
      const int64_t w = segments_ * data.condition_dims[c];
      for (const FlowSide* side : {&data.source, &data.target})
        if (side->segment_features.size() != C || side->segment_features[c].shape() != Shape{side->rows(), w})
          throw std::invalid_argument("coupling_segments " + std::to_string(segments_) + ": the " +
                                      (side == &data.source ? "source" : "target") + " side has no [" +
                                      std::to_string(side->rows()) + ", " + std::to_string(w) +
                                      "] segment features for condition '" + data.condition_names[c] + "'");
      std::vector<double> sum(w, 0.0), sq(w, 0.0);
      double n = 0;
      for (const FlowSide* side : {&data.source, &data.target}) {
        const float* F = side->segment_features[c].data();
        for (int64_t i = 0; i < side->rows(); ++i, n += 1)
          for (int64_t j = 0; j < w; ++j) sum[j] += F[i * w + j], sq[j] += double(F[i * w + j]) * F[i * w + j];
      }
      seg_mean_[c].resize(w), seg_std_[c].resize(w);
      for (int64_t j = 0; j < w; ++j) {
        const double m = sum[j] / n;
        seg_mean_[c][j] = static_cast<float>(m);
        seg_std_[c][j] = static_cast<float>(std::max(std::sqrt(std::max(sq[j] / n - m * m, 0.0)), 1e-3));
      }
    }
  }
  const int64_t widest = data.condition_dims.empty() ? 0 : *std::max_element(data.condition_dims.begin(), data.condition_dims.end());
  int64_t base_width = 0;
  for (const std::string& name : o.coupling_base) {
    const auto it = std::find(data.condition_names.begin(), data.condition_names.end(), name);
    if (it == data.condition_names.end() || it == data.condition_names.begin()) {
      std::string all;
      for (size_t c = 1; c < data.condition_names.size(); ++c) all += (all.empty() ? "" : ", ") + data.condition_names[c];
      throw std::invalid_argument("train.coupling_base: '" + name + "' is not a condition of the run's set (" + all + ")");
    }
    base_.push_back(it - data.condition_names.begin());
    base_width += data.condition_dims[static_cast<size_t>(base_.back())];
  }
  base_scale_ = static_cast<float>(std::sqrt(o.coupling_base_weight));
  base_width_ = base_width;
  fs_.resize(static_cast<size_t>(k_ * (segments_ * std::max<int64_t>(1, widest) + base_width)));
  ft_.resize(fs_.size());
}

std::vector<double> FlowPairDraw::condition_probabilities() const {
  std::vector<double> p(static_cast<size_t>(conditions_), conditions_ ? 1.0 / double(conditions_) : 0.0);
  for (size_t c = 0; c < cumulative_.size(); ++c) p[c] = cumulative_[c] - (c ? cumulative_[c - 1] : 0.0);
  return p;
}

int64_t FlowPairDraw::draw(Rng& rng, const FlowTrainData& data, const FlowBackbone& model, FlowStepStats& st) {
  const int64_t k = k_, B = batch_;

  // 1. condition and independent batches
  const int64_t C = model.arch.num_conditions;
  int64_t c = 0;
  if (cumulative_.empty()) {
    c = static_cast<int64_t>(rng.below(static_cast<uint64_t>(C)));
  } else {
    const double u = rng.uniform_double();
    while (c + 1 < C && !(u < cumulative_[static_cast<size_t>(c)])) ++c;
  }
  st.condition = c;
  const int64_t Ns = data.source.rows(), Nt = data.target.rows();
  for (int64_t i = 0; i < k; ++i) rows_s[i] = static_cast<int32_t>(rng.below(static_cast<uint64_t>(Ns)));
  if (paired_)
    rows_t = rows_s;
  else
    for (int64_t i = 0; i < k; ++i) rows_t[i] = static_cast<int32_t>(rng.below(static_cast<uint64_t>(Nt)));

  // 2. coupling on normalised condition features, then the base conditions' (coupling_base)
  const int64_t dim = data.condition_dims[c];
  if (c == 0 || paired_) {
    for (int64_t i = 0; i < k; ++i) pi[i] = static_cast<int32_t>(i);
  }
  if (c == 0 && base_.empty()) return c;
  const int64_t wc = c == 0 ? 0 : (segments_ == 1 ? dim : segments_ * dim);  // c's columns
  const int64_t w = wc + base_width_;                                       // row width
  if (c != 0) {
    const float* Fs = data.source.features[c].data();
    const float* Ft = data.target.features[c].data();
    if (segments_ == 1) {
      for (int64_t i = 0; i < k; ++i) {
        model.normalize_condition(fs_.data() + i * w, Fs + int64_t(rows_s[i]) * dim, c, dim);
        model.normalize_condition(ft_.data() + i * w, Ft + int64_t(rows_t[i]) * dim, c, dim);
      }
    } else {
      const float* Ss = data.source.segment_features[c].data();
      const float* St = data.target.segment_features[c].data();
      const float* mean = seg_mean_[c].data();
      const float* sd = seg_std_[c].data();
      for (int64_t i = 0; i < k; ++i)
        for (int64_t j = 0; j < wc; ++j) {
          fs_[i * w + j] = (Ss[int64_t(rows_s[i]) * wc + j] - mean[j]) / sd[j];
          ft_[i * w + j] = (St[int64_t(rows_t[i]) * wc + j] - mean[j]) / sd[j];
        }
    }
  }
  add_base_columns(data, model, k, wc, w);
  if (!paired_) {
    const prof::Scope timed("coupling");
    pi = couple(fs_.data(), k, ft_.data(), k, w, coupling_, metric_);
  }
  double cost = 0;
  for (int64_t i = 0; i < B; ++i)
    for (int64_t j = 0; j < w; ++j) {
      const double dd = fs_[i * w + j] - ft_[int64_t(pi[i]) * w + j];
      cost += dd * dd;
    }
  st.coupling_cost = cost / double(B);
  if (c != 0 && data.condition_names[c].rfind("root-vel", 0) == 0)
    pair_speed_stats(data.source.features[c].data(), data.target.features[c].data(), dim, B, st);
  return c;
}

void FlowPairDraw::add_base_columns(const FlowTrainData& data, const FlowBackbone& model, int64_t k, int64_t first,
                                    int64_t stride) {
  int64_t col = first;
  for (const int64_t b : base_) {
    const int64_t db = data.condition_dims[static_cast<size_t>(b)];
    const float* Fs = data.source.features[static_cast<size_t>(b)].data();
    const float* Ft = data.target.features[static_cast<size_t>(b)].data();
    for (int64_t i = 0; i < k; ++i) {
      float* rs = fs_.data() + i * stride + col;
      float* rt = ft_.data() + i * stride + col;
      model.normalize_condition(rs, Fs + int64_t(rows_s[i]) * db, b, db);
      model.normalize_condition(rt, Ft + int64_t(rows_t[i]) * db, b, db);
      for (int64_t j = 0; j < db; ++j) rs[j] *= base_scale_, rt[j] *= base_scale_;
    }
    col += db;
  }
}

// Mean source / target vx (column 0, raw m/s) of the first B pairs and their correlation.
void FlowPairDraw::pair_speed_stats(const float* Fs, const float* Ft, int64_t dim, int64_t B, FlowStepStats& st) const {
  double ms = 0, mt = 0;
  for (int64_t i = 0; i < B; ++i) {
    ms += Fs[int64_t(rows_s[i]) * dim];
    mt += Ft[int64_t(rows_t[pi[i]]) * dim];
  }
  ms /= double(B), mt /= double(B);
  double sst = 0, sss = 0, stt = 0;
  for (int64_t i = 0; i < B; ++i) {
    const double a = Fs[int64_t(rows_s[i]) * dim] - ms, b = Ft[int64_t(rows_t[pi[i]]) * dim] - mt;
    sst += a * b, sss += a * a, stt += b * b;
  }
  st.pair_vx_source = ms, st.pair_vx_target = mt;
  st.pair_vx_corr = sss > 0 && stt > 0 ? sst / std::sqrt(sss * stt) : std::numeric_limits<double>::quiet_NaN();
}

namespace {

void check_data(const FlowTrainData& d) {
  // tokens first: a side without tokens (continuous-only data) reports that, not its features
  for (const FlowSide* side : {&d.source, &d.target})
    if (!side->tokens.defined() || side->tokens.ndim() != 2 || side->tokens.size(0) < 1)
      throw std::invalid_argument(std::string("FlowTrainData: ") + (side == &d.source ? "source" : "target") +
                                  " tokens must be [N >= 1, L]");
  check_flow_conditions(d);
  for (const FlowSide* side : {&d.source, &d.target}) {
    const char* who = side == &d.source ? "source" : "target";
    for (int64_t i = 0; i < side->tokens.numel(); ++i)
      if (side->tokens.data()[i] < 0 || side->tokens.data()[i] >= side->vocab)
        throw std::invalid_argument(std::string("FlowTrainData: ") + who + " token " + std::to_string(side->tokens.data()[i]) +
                                    " outside the vocabulary [0, " + std::to_string(side->vocab) + ")");
  }
  if (d.source.tokens.size(1) != d.target.tokens.size(1))
    throw std::invalid_argument("FlowTrainData: source and target windows have different token counts");
}

// Feature loss of one direction from the posterior: z = E[e] under softmax(logits), then Eq. 12
// (feature_loss_of_latent). `denominator` is max(1, kept) * dim for the whole batch (a shard
// passes the global one / S).
Tensor feature_loss(const Tensor& logits, const Tensor& codebook, const FeatureDecoder& decode, int64_t c,
                    const Tensor& phi_in, const Tensor& inv_std, const Tensor& keep, double denominator) {
  Tensor post = softmax(logits);                                    // [B, L, V]
  Tensor emb = matmul(post, codebook);                              // [B, L, C_code]: E[e] under the posterior
  Tensor z = emb.transpose_last2().contiguous();                    // [B, C_code, L]
  return feature_loss_of_latent(z, decode, c, phi_in, inv_std, keep, denominator);
}

}  // namespace

int64_t flow_cond_max_dim(const FlowTrainData& d) {
  int64_t widest = 0;
  for (size_t c = 0; c < d.condition_dims.size(); ++c) widest = std::max(widest, d.condition_input_dim(c));
  return widest;
}

FlowTrainer::FlowTrainer(const FlowConfig& c, const FlowTrainData& d)
    : cfg(c), data(d), data_rng(c.train.seed, 2), draw_(c.train, d) {
  check_data(d);
  cfg.arch.code_dim = 0;  // discrete: no latent width (a stale value would mark the checkpoint continuous)
  cfg.arch.seq_len = d.source.tokens.size(1);
  cfg.arch.source_vocab = d.source.vocab;
  cfg.arch.target_vocab = d.target.vocab;
  cfg.arch.num_conditions = static_cast<int64_t>(d.condition_names.size());
  cfg.arch.cond_max_dim = flow_cond_max_dim(d);
  cfg.arch.validate(cfg.name);
  kappa.exponent = cfg.train.kappa_exponent;
  model = std::make_shared<FlowModel>(cfg.arch, cfg.train.seed);
  model->train();
  std::vector<std::vector<double>> mean, stdv;
  flow_condition_stats(d, mean, stdv);
  model->set_condition_stats(mean, stdv);
  optimizer = make_flow_optimizer(*model, cfg.train);
  params_ = model->named_parameters();
  schedule = make_flow_schedule(cfg.train);
}

void FlowTrainer::set_data_parallel(Communicator& comm, int64_t accumulate) {
  comm_ = &comm;
  plan_.ranks = comm.size();
  plan_.rank = comm.rank();
  plan_.accumulate = accumulate;
  plan_.shard_rows(cfg.train.batch, "train_flow");  // validates
  if (plan_.shards() > 1) {
    grads_ = std::make_unique<GradientAccumulator>(params_);
    shard_rngs_ = std::make_unique<ShardRngStreams>(*model);
  }
}

FlowStepStats FlowTrainer::step(int64_t step) {
  const FlowTrainOptions& o = cfg.train;
  const int64_t B = o.batch, L = cfg.arch.seq_len;
  const int64_t Vs = cfg.arch.source_vocab;
  const int64_t dirs = o.reverse ? 2 : 1;
  FlowStepStats st;
  st.lr = schedule.lr(step);
  optimizer->set_lr(st.lr);
  if (comm_) comm_->set_step(step + 1);
  // core/profile.h scopes: the phases of `moreflow-bench flow-train --phases` (off: nothing)
  const int64_t c = [&] {
    const prof::Scope timed("batch draw + coupling");
    return draw_.draw(data_rng, data, *model, st);
  }();
  // 3. every row's draws (the same on every rank), then the mixture-path rows (flow/train_rows.h)
  std::optional<prof::Scope> rows_timed(std::in_place, "mixture-path rows");
  draw_flow_rows(data_rng, c, o.p_mask, &kappa, dirs, B, L, row_draws_);
  if (plan_.shards() > 1) {
    rows_timed.reset();
    return step_sharded(step, st, c);
  }
  const int64_t dim = data.condition_dims[c];
  const FlowTokenRows rows = flow_token_rows(data, draw_, *model, c, row_draws_, dirs, B, 0, B);  // [0, B) fwd, [B, 2B) rev
  const FlowRowConditions& k = rows.conditions;
  rows_timed.reset();

  // 4. losses
  std::optional<prof::Scope> forward_timed(std::in_place, "transformer forward + L_FM");
  prof::forward_start();
  Tensor hidden = model->encode(rows.in);  // [R, L, d]
  Tensor logits_f = model->logits_target(hidden.narrow0(0, B));                  // [B, L, Vt]
  Tensor loss = cross_entropy(logits_f.reshape({B * L, cfg.arch.target_vocab}), rows.target[0]);
  Tensor logits_r;
  if (o.reverse) {
    logits_r = model->logits_source(hidden.narrow0(B, B));                       // [B, L, Vs]
    loss = add(loss, cross_entropy(logits_r.reshape({B * L, Vs}), rows.target[1]));
  }
  st.fm = loss.item();
  forward_timed.reset();
  if (c != 0 && o.alpha > 0 && (data.decode_target || data.decode_source)) {
    const prof::Scope timed("feature loss forward (decode)");
    const Tensor inv_std = condition_inv_std(*model, c, dim);
    st.feat = add_feature_term(loss, data, k, o.reverse, o.alpha, [&](int64_t dir) {
      return feature_loss(dir == 0 ? logits_f : logits_r, data.codebook_of_output(dir), data.decoder_of_output(dir),
                          c, k.phi[dir], inv_std, k.keep.narrow0(dir * B, B),
                          std::max(1.0, k.kept[dir]) * double(k.phi[dir].size(1)));
    });
  }

  // 5. update
  apply_flow_update(loss, *optimizer, params_, o.grad_clip, step, st);
  return st;
}

FlowStepStats FlowTrainer::step_sharded(int64_t step, FlowStepStats st, int64_t c) {
  const FlowTrainOptions& o = cfg.train;
  const int64_t B = o.batch, L = cfg.arch.seq_len, Vs = cfg.arch.source_vocab, Vt = cfg.arch.target_vocab;
  const int64_t dirs = o.reverse ? 2 : 1;
  const int64_t b = plan_.shard_rows(B, "train_flow"), S = plan_.shards();
  const int64_t dim = data.condition_dims[c];
  // 3a. every pair's draws, in the plain step's order, on every rank: row_draws_ (step())
  const double* kept_global = row_draws_.kept;
  const bool feature_terms = c != 0 && o.alpha > 0 && (data.decode_target || data.decode_source);
  const Tensor inv_std = feature_terms ? condition_inv_std(*model, c, dim) : Tensor();

  // 3b-5. this rank's shards: rows [0, b) forward and [b, 2b) reverse of pairs [i0, i0 + b)
  double sums[3] = {0, 0, 0};  // loss, fm, feat over this rank's shards
  optimizer->zero_grad();
  shard_rngs_->begin_step();
  for (int64_t m = 0; m < plan_.accumulate; ++m) {
    const int64_t s = plan_.first_shard() + m, i0 = s * b;
    const FlowTokenRows rows = flow_token_rows(data, draw_, *model, c, row_draws_, dirs, B, i0, b);
    const FlowRowConditions& k = rows.conditions;

    shard_rngs_->begin_shard(s);
    Tensor hidden = model->encode(rows.in);  // [dirs * b, L, d]
    Tensor logits_f = model->logits_target(hidden.narrow0(0, b));
    Tensor loss = cross_entropy(logits_f.reshape({b * L, Vt}), rows.target[0]);
    Tensor logits_r;
    if (o.reverse) {
      logits_r = model->logits_source(hidden.narrow0(b, b));
      loss = add(loss, cross_entropy(logits_r.reshape({b * L, Vs}), rows.target[1]));
    }
    const double fm = loss.item();
    double feat_v = 0;
    if (feature_terms) {
      // the global batch's denominator over S shards: the shards' mean is the batch's L_feat
      const double den_f = std::max(1.0, kept_global[0]) * double(dim) / double(S);
      const double den_r = std::max(1.0, kept_global[1]) * double(dim) / double(S);
      feat_v = add_feature_term(loss, data, k, o.reverse, o.alpha, [&](int64_t dir) {
        return feature_loss(dir == 0 ? logits_f : logits_r, data.codebook_of_output(dir), data.decoder_of_output(dir),
                            c, k.phi[dir], inv_std, k.keep.narrow0(dir * b, b), dir == 0 ? den_f : den_r);
      });
    }
    const double lv = loss.item();
    check_finite(lv, "loss", step + 1);
    backward(loss);
    grads_->add_micro_batch(m);
    const double parts[3] = {lv, fm, feat_v};
    for (int j = 0; j < 3; ++j) sums[j] = m == 0 ? parts[j] : sums[j] + parts[j];
  }
  shard_rngs_->end_step(S);

  comm_->allreduce_sum(sums, 3);
  st.loss = sums[0] / double(S);
  st.fm = sums[1] / double(S);
  st.feat = sums[2] / double(S);
  grads_->finish(*comm_, S);
  check_finite_gradients(params_, step + 1);
  st.grad_norm = clip_grad_norm(params_, o.grad_clip);  // grad_clip 0: the norm alone, nothing scaled
  optimizer->step();
  return st;
}

nlohmann::json flow_checkpoint_config(const FlowConfig& cfg, const FlowArch& arch, const nlohmann::json& identity) {
  return {{"kind", "flow"}, {"config_name", cfg.name}, {"arch", arch.to_json()}, {"train", cfg.train.to_json()},
          {"identity", identity}};
}

FlowTrainResult run_flow_loop(const FlowConfig& cfg, const nlohmann::json& ckpt_config, const FlowRunOptions& opt,
                              Communicator& comm, const FlowLoop& lp) {
  const bool root = comm.is_root();
  std::FILE* progress_out = root ? opt.progress_out : nullptr;
  // train.precision: the linear / conv1d GEMMs (the flow, and the frozen decoder of the feature
  // loss) in bf16 for the whole loop; fp32 where the CPU has no AVX512_BF16. Restored on return.
  const Precision precision = effective_precision(parse_precision(cfg.train.precision.c_str()));
  const PrecisionScope precision_scope(precision);
  if (progress_out && cfg.train.precision != precision_name(precision))
    std::fprintf(progress_out, "train-flow: train.precision %s asked for, but this CPU or kernel set has no "
                               "AVX512_BF16: running fp32\n", cfg.train.precision.c_str());
  RunDir run(opt.run_dir, root);
  const bool sharded = lp.sharded;
  Module& model = *lp.model;
  int64_t step = 0;
  if (opt.resume) {
    if (auto path = run.find_resume_checkpoint()) {
      Checkpoint ck = load_checkpoint(*path);
      check_config(ck.config, ckpt_config, *path);
      check_saved_precision(ck.config, cfg.train.precision, *path);
      load_module_state(ck, model);
      load_optimizer_state(ck, *lp.optimizer);
      lp.optimizer->set_num_steps(ck.optimizer_steps);
      *lp.data_rng = ck.rng("data");
      step = ck.step;
      if (lp.after_resume) lp.after_resume();
      if (progress_out)
        std::fprintf(progress_out, "train-flow: resuming from %s at step %lld\n", path->c_str(), (long long)step);
    } else if (progress_out) {
      std::fprintf(progress_out, "train-flow: --resume: no checkpoint in %s, starting fresh\n", run.path().c_str());
    }
  }
  if (sharded) check_same_resume_step(comm, step, "train_flow", run.path());
  if (root) {
    std::ofstream cj(run.config_json());
    cj << ckpt_config.dump(2) << "\n";
  }
  const int64_t total = cfg.train.iterations;
  const int64_t end = opt.stop_after >= 0 ? std::min(total, opt.stop_after) : total;
  std::unique_ptr<CsvLog> log;
  if (root)
    log = std::make_unique<CsvLog>(
        run.log_csv(),
        std::vector<std::string>{"step", "lr", "loss", "l_fm", "l_feat", "coupling_cost", "condition", "grad_norm",
                                 "pair_vx_source", "pair_vx_target", "pair_vx_corr"},
        opt.resume ? step : -1);
  ProgressOptions po;
  po.print_every = cfg.train.log_every;
  std::unique_ptr<ProgressPrinter> progress;
  if (progress_out) progress = std::make_unique<ProgressPrinter>(total, progress_out, po);
  if (progress) progress->start(step);
  auto save = [&](int64_t s) {
    if (!root) return;
    Checkpoint ck = make_checkpoint(model, lp.optimizer, ckpt_config, s);
    ck.add_rng("data", *lp.data_rng);
    save_checkpoint(run.checkpoint(s), ck);
    save_checkpoint(run.latest_checkpoint(), ck);
  };
  // per-condition L_FM (log_conditions.csv): mean over the steps since the last row that drew each
  // condition; empty (NaN) when none did
  const std::vector<std::string>& cond_names = lp.condition_names;
  std::unique_ptr<CsvLog> cond_log;
  if (root && !cond_names.empty()) {
    std::vector<std::string> cols{"step"};
    for (const std::string& n : cond_names) cols.push_back("l_fm:" + n);
    cond_log = std::make_unique<CsvLog>(run.file("log_conditions.csv"), cols, opt.resume ? step : -1);
  }
  std::vector<double> acc_cond_fm(cond_names.size(), 0.0);
  std::vector<int64_t> acc_cond_n(cond_names.size(), 0);
  FlowTrainResult res;
  // running means of the logged values between log rows
  double acc_fm = 0, acc_feat = 0, acc_cost = 0, acc_vs = 0, acc_vt = 0, acc_vc = 0;
  int64_t acc_n = 0, acc_feat_n = 0, acc_cost_n = 0, acc_v_n = 0, acc_vc_n = 0;
  const auto t0 = std::chrono::steady_clock::now();
  for (; step < end; ++step) {
    const int64_t s1 = step + 1;
    res.last = lp.step(step);
    acc_fm += res.last.fm;
    ++acc_n;
    if (res.last.condition >= 0 && size_t(res.last.condition) < acc_cond_fm.size())
      acc_cond_fm[size_t(res.last.condition)] += res.last.fm, ++acc_cond_n[size_t(res.last.condition)];
    if (res.last.condition != 0) {
      acc_feat += res.last.feat, ++acc_feat_n;
      acc_cost += res.last.coupling_cost, ++acc_cost_n;
    }
    if (std::isfinite(res.last.pair_vx_source)) {
      acc_vs += res.last.pair_vx_source, acc_vt += res.last.pair_vx_target, ++acc_v_n;
      if (std::isfinite(res.last.pair_vx_corr)) acc_vc += res.last.pair_vx_corr, ++acc_vc_n;
    }
    const double m_fm = acc_fm / acc_n, m_feat = acc_feat_n ? acc_feat / acc_feat_n : 0.0,
                 m_cost = acc_cost_n ? acc_cost / acc_cost_n : 0.0;
    if (s1 % cfg.train.log_every == 0 || s1 == end) {
      const double nan = std::numeric_limits<double>::quiet_NaN();
      if (log) log->write_row({double(s1), res.last.lr, res.last.loss, m_fm, m_feat, m_cost, double(res.last.condition),
                     res.last.grad_norm, acc_v_n ? acc_vs / acc_v_n : nan, acc_v_n ? acc_vt / acc_v_n : nan,
                     acc_vc_n ? acc_vc / acc_vc_n : nan});
      if (cond_log) {
        std::vector<double> row{double(s1)};
        for (size_t c = 0; c < acc_cond_fm.size(); ++c) row.push_back(acc_cond_n[c] ? acc_cond_fm[c] / double(acc_cond_n[c]) : nan);
        cond_log->write_row(row);
      }
      std::fill(acc_cond_fm.begin(), acc_cond_fm.end(), 0.0);
      std::fill(acc_cond_n.begin(), acc_cond_n.end(), 0);
      acc_fm = acc_feat = acc_cost = acc_vs = acc_vt = acc_vc = 0;
      acc_n = acc_feat_n = acc_cost_n = acc_v_n = acc_vc_n = 0;
    }
    if (progress || (root && opt.on_progress)) {
      const NamedValues fields{{"L_FM", m_fm}, {"L_feat", m_feat}, {"cost", m_cost}};
      if (progress) progress->update(s1, fields);
      if (root && opt.on_progress) opt.on_progress(s1, total, fields);
    }
    if (s1 % cfg.train.checkpoint_every == 0 && s1 != end) save(s1);
  }
  if (progress) progress->finish();
  res.seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  res.steps = step;
  save(step);
  if (sharded) comm.barrier();  // the last checkpoint is on disk before any rank returns
  return res;
}

FlowTrainResult train_discrete_flow(const FlowConfig& cfg, const FlowTrainData& data, const FlowRunOptions& opt) {
  Communicator& comm = opt.comm ? *opt.comm : local_communicator();
  FlowTrainer tr(cfg, data);
  tr.set_data_parallel(comm, opt.accumulate);
  FlowLoop lp;
  lp.model = tr.model.get();
  lp.optimizer = tr.optimizer.get();
  lp.data_rng = &tr.data_rng;
  lp.step = [&tr](int64_t s) { return tr.step(s); };
  lp.sharded = tr.plan().shards() > 1;
  lp.condition_names = data.condition_names;
  FlowTrainResult res = run_flow_loop(cfg, flow_checkpoint_config(cfg, tr.arch(), opt.identity), opt, comm, lp);
  res.model = tr.model;
  return res;
}

}  // namespace mf::flow
