// The continuous-latent variant's trainer (see continuous_trainer.h).
#include "flow/continuous_trainer.h"

#include <algorithm>
#include <cmath>
#include <stdexcept>
#include <string>

#include "core/autograd.h"
#include "core/ops/elementwise.h"
#include "core/ops/loss.h"
#include "flow/train_step.h"
#include "nn/training_utils.h"

namespace mf::flow {

namespace {

void check_continuous_data(const FlowTrainData& d) {
  for (const FlowSide* side : {&d.source, &d.target}) {
    const char* who = side == &d.source ? "source" : "target";
    if (!side->latents.defined() || side->latents.ndim() != 3 || side->latents.size(0) < 1)
      throw std::invalid_argument(std::string("FlowTrainData: the continuous variant needs ") + who +
                                  " latents [N >= 1, C_code, L] (build_flow_train_data with train.latent \"continuous\")");
    if (side->tokens.defined() && side->tokens.size(0) != side->latents.size(0))
      throw std::invalid_argument(std::string("FlowTrainData: ") + who + " has " + std::to_string(side->tokens.size(0)) +
                                  " token rows but " + std::to_string(side->latents.size(0)) + " latent rows");
    if (count_non_finite(side->latents.data(), side->latents.numel()) > 0)
      throw std::invalid_argument(std::string("FlowTrainData: ") + who + " latents have non-finite values");
  }
  check_flow_conditions(d);
  if (d.source.latents.size(1) != d.target.latents.size(1))
    throw std::invalid_argument("FlowTrainData: source latents have code_dim " + std::to_string(d.source.latents.size(1)) +
                                ", target latents " + std::to_string(d.target.latents.size(1)) +
                                ": the continuous variant needs equal code_dim");
  if (d.source.latents.size(2) != d.target.latents.size(2))
    throw std::invalid_argument("FlowTrainData: source and target latents have different lengths (" +
                                std::to_string(d.source.latents.size(2)) + " and " +
                                std::to_string(d.target.latents.size(2)) + ")");
}

// Per-channel mean and population std of z [N, C, L] over N and L.
void latent_stats(const Tensor& z, std::vector<double>& mean, std::vector<double>& stdv) {
  const int64_t N = z.size(0), C = z.size(1), L = z.size(2);
  mean.assign(C, 0.0);
  stdv.assign(C, 0.0);
  for (int64_t c = 0; c < C; ++c) {
    double s = 0, s2 = 0;
    for (int64_t n = 0; n < N; ++n)
      for (int64_t l = 0; l < L; ++l) {
        const double v = z.data()[(n * C + c) * L + l];
        s += v;
        s2 += v * v;
      }
    const double cnt = double(N * L);
    mean[c] = s / cnt;
    stdv[c] = std::sqrt(std::max(0.0, s2 / cnt - mean[c] * mean[c]));
  }
}

}  // namespace

ContinuousFlowTrainer::ContinuousFlowTrainer(const FlowConfig& c, const FlowTrainData& d)
    : cfg(c), data(d), data_rng(c.train.seed, 2), draw_(c.train, d) {
  check_continuous_data(d);
  cfg.arch.seq_len = d.source.latents.size(2);
  cfg.arch.code_dim = d.source.latents.size(1);
  cfg.arch.source_vocab = std::max<int64_t>(1, d.source.vocab);  // informational: not used by the model
  cfg.arch.target_vocab = std::max<int64_t>(1, d.target.vocab);
  cfg.arch.num_conditions = static_cast<int64_t>(d.condition_names.size());
  cfg.arch.cond_max_dim = flow_cond_max_dim(d);
  cfg.arch.validate(cfg.name);
  model = std::make_shared<ContinuousFlowModel>(cfg.arch, cfg.train.seed);
  model->train();
  std::vector<std::vector<double>> mean, stdv;
  flow_condition_stats(d, mean, stdv);
  model->set_condition_stats(mean, stdv);
  std::vector<double> lm, ls;
  latent_stats(d.source.latents.contiguous(), lm, ls);
  model->set_latent_stats(false, lm, ls);
  latent_stats(d.target.latents.contiguous(), lm, ls);
  model->set_latent_stats(true, lm, ls);
  standardize_latents();
  optimizer = make_flow_optimizer(*model, cfg.train);
  params_ = model->named_parameters();
  schedule = make_flow_schedule(cfg.train);
}

void ContinuousFlowTrainer::standardize_latents() {
  xs_ = model->standardize(data.source.latents, false);
  xt_ = model->standardize(data.target.latents, true);
}

Tensor continuous_x1_hat(const ContinuousFlowModel& model, const Tensor& x_t, const Tensor& v,
                         const Tensor& one_minus_t, int64_t dir) {
  // x1_hat = x_t + (1 - t) v, in the output side's units: target forward (dir 0), source reverse
  return model.destandardize(add(x_t, mul(v, one_minus_t)), /*target_side=*/dir == 0);
}

FlowStepStats ContinuousFlowTrainer::step(int64_t step) {
  const FlowTrainOptions& o = cfg.train;
  const int64_t B = o.batch, L = cfg.arch.seq_len;
  const int64_t dirs = o.reverse ? 2 : 1;
  FlowStepStats st;
  st.lr = schedule.lr(step);
  optimizer->set_lr(st.lr);
  const int64_t c = draw_.draw(data_rng, data, *model, st);
  const int64_t dim = data.condition_dims[c];

  // 3. the path batch (flow/train_rows.h): rows [0, B) forward, [B, 2B) reverse
  draw_flow_rows(data_rng, c, o.p_mask, nullptr, dirs, B, L, row_draws_);
  const FlowLatentRows rows = flow_latent_rows(data, draw_, *model, xs_, xt_, c, row_draws_, dirs, B);
  const ContinuousFlowInput& in = rows.in;
  const Tensor& u = rows.u;
  const Tensor& one_minus_t = rows.one_minus_t;
  const FlowRowConditions& k = rows.conditions;

  // 4. losses
  Tensor hidden = model->encode(in);                                 // [R, L, d]
  Tensor v_f = model->velocity_target(hidden.narrow0(0, B));         // [B, L, C]
  Tensor loss = mse_loss(v_f, u.narrow0(0, B));
  Tensor v_r;
  if (o.reverse) {
    v_r = model->velocity_source(hidden.narrow0(B, B));
    loss = add(loss, mse_loss(v_r, u.narrow0(B, B)));
  }
  st.fm = loss.item();
  if (c != 0 && o.alpha > 0 && (data.decode_target || data.decode_source)) {
    const Tensor inv_std = condition_inv_std(*model, c, dim);
    // x1_hat = x_t + (1 - t) v_pred, de-standardised with the output side's statistics
    auto x1_hat = [&](const Tensor& v, int64_t dir) {
      return continuous_x1_hat(*model, in.x.narrow0(dir * B, B), v, one_minus_t.narrow0(dir * B, B), dir);
    };
    st.feat = add_feature_term(loss, data, k, o.reverse, o.alpha, [&](int64_t dir) {
      return feature_loss_of_latent(x1_hat(dir == 0 ? v_f : v_r, dir), data.decoder_of_output(dir), c, k.phi[dir],
                                    inv_std, k.keep.narrow0(dir * B, B),
                                    std::max(1.0, k.kept[dir]) * double(k.phi[dir].size(1)));
    });
  }

  // 5. update
  apply_flow_update(loss, *optimizer, params_, o.grad_clip, step, st);
  return st;
}

void check_continuous_single_process(const FlowConfig& cfg, int64_t ranks, int64_t accumulate) {
  if (!cfg.train.continuous() || (ranks <= 1 && accumulate <= 1)) return;
  throw std::invalid_argument(
      "train_flow: the continuous-latent variant (train.latent \"continuous\") does not support data parallel training "
      "(got " + std::to_string(ranks) + " rank(s), --accumulate " + std::to_string(accumulate) +
      "); run it as one process without --accumulate");
}

FlowTrainResult train_continuous_flow(const FlowConfig& cfg, const FlowTrainData& data, const FlowRunOptions& opt) {
  Communicator& comm = opt.comm ? *opt.comm : local_communicator();
  FlowConfig c = cfg;  // the run records latent "continuous" even when called directly with another value
  c.train.latent = "continuous";
  check_continuous_single_process(c, comm.size(), opt.accumulate);
  ContinuousFlowTrainer tr(c, data);
  FlowLoop lp;
  lp.model = tr.model.get();
  lp.optimizer = tr.optimizer.get();
  lp.data_rng = &tr.data_rng;
  lp.step = [&tr](int64_t s) { return tr.step(s); };
  lp.condition_names = data.condition_names;
  // The constructor standardised the latents with statistics recomputed from `data`; resume then
  // loads the checkpoint's latent statistics buffers into the model. Re-standardising from the
  // loaded ones keeps x_t and the model's destandardize on one set of statistics (as the discrete
  // trainer, whose condition statistics also come from the checkpoint). With the run's own data
  // the two sets are bit-equal (the same sums in the same order), so resume stays bit-identical.
  lp.after_resume = [&tr] { tr.standardize_latents(); };
  FlowTrainResult res = run_flow_loop(c, flow_checkpoint_config(c, tr.arch(), opt.identity), opt, comm, lp);
  res.continuous = tr.model;
  return res;
}

}  // namespace mf::flow
