// The flow trainers' step 3: row draws and training rows (see train_rows.h).
#include "flow/train_rows.h"

#include <algorithm>

#include "flow/trainer.h"

namespace mf::flow {

void draw_flow_rows(Rng& rng, int64_t c, double p_mask, const KappaScheduler* kappa, int64_t dirs, int64_t B, int64_t L,
                    FlowRowDraws& out) {
  const int64_t R = dirs * B;
  out.q.resize(static_cast<size_t>(R));
  out.dropped.resize(static_cast<size_t>(R));
  out.take.resize(kappa ? static_cast<size_t>(R * L) : 0);
  out.kept[0] = out.kept[1] = 0;
  for (int64_t dir = 0; dir < dirs; ++dir)
    for (int64_t i = 0; i < B; ++i) {
      const int64_t r = dir * B + i;
      const double q = rng.uniform_double();
      const bool dropped = c == 0 || rng.uniform_double() < p_mask;
      if (kappa) {
        const double kq = kappa->kappa(q);
        for (int64_t l = 0; l < L; ++l) out.take[r * L + l] = rng.uniform_double() < kq;
      }
      out.q[r] = static_cast<float>(q);
      out.dropped[r] = dropped;
      if (c != 0) out.kept[dir] += dropped ? 0.0 : 1.0;
    }
}

FlowRowConditions flow_row_conditions(const FlowTrainData& data, const FlowPairDraw& draw, const FlowBackbone& model,
                                      int64_t c, const FlowRowDraws& draws, int64_t dirs, int64_t B, int64_t i0,
                                      int64_t b) {
  const int64_t dim = data.condition_dims[c], dim_in = data.condition_input_dim(c), R = dirs * b;
  FlowRowConditions k;
  k.cond = Tensor::empty({R, model.cond_input_dim()});
  k.null_mask = Tensor::empty({R, 1});
  k.direction = IndexTensor::empty({R});
  k.keep = Tensor::empty({R});
  for (Tensor& phi : k.phi) phi = Tensor::empty({b, std::max<int64_t>(dim, 1)});
  for (int64_t dir = 0; dir < dirs; ++dir)
    for (int64_t j = 0; j < b; ++j) {
      const int64_t i = i0 + j, r = dir * B + i, rr = dir * b + j;
      const bool dropped = draws.dropped[r];
      k.null_mask.data()[rr] = dropped ? 1.0f : 0.0f;
      k.keep.data()[rr] = dropped ? 0.0f : 1.0f;
      k.direction.data()[rr] = static_cast<int32_t>(dir);
      // the condition is measured on the input side: source features forward, target reverse
      const FlowSide& side = dir == 0 ? data.source : data.target;
      const int64_t fr = dir == 0 ? draw.rows_s[i] : draw.rows_t[draw.pi[i]];
      const float* phi = c == 0 ? nullptr : side.features[c].data() + fr * dim;
      const float* phi_in = c == 0 ? nullptr : FlowTrainData::input_features_of(side, c).data() + fr * dim_in;
      model.condition_input(k.cond.data(), rr, 1, c, phi_in, dim_in);
      if (c != 0) {
        std::copy(phi, phi + dim, k.phi[dir].data() + j * dim);
        k.kept[dir] += dropped ? 0.0 : 1.0;
      }
    }
  return k;
}

FlowTokenRows flow_token_rows(const FlowTrainData& data, const FlowPairDraw& draw, const FlowModel& model, int64_t c,
                              const FlowRowDraws& draws, int64_t dirs, int64_t B, int64_t i0, int64_t b) {
  const int64_t L = model.arch.seq_len, Vs = model.arch.source_vocab, R = dirs * b;
  FlowTokenRows t;
  t.conditions = flow_row_conditions(data, draw, model, c, draws, dirs, B, i0, b);
  t.in.tokens = IndexTensor::empty({R, L});
  t.in.q.resize(static_cast<size_t>(R));
  t.in.cond = t.conditions.cond;
  t.in.null_mask = t.conditions.null_mask;
  t.in.direction = t.conditions.direction;
  for (IndexTensor& target : t.target) target = IndexTensor::empty({b * L});
  for (int64_t dir = 0; dir < dirs; ++dir)
    for (int64_t j = 0; j < b; ++j) {
      const int64_t i = i0 + j, r = dir * B + i, rr = dir * b + j;
      const int32_t* src = data.source.tokens.data() + int64_t(draw.rows_s[i]) * L;
      const int32_t* tgt = data.target.tokens.data() + int64_t(draw.rows_t[draw.pi[i]]) * L;
      for (int64_t l = 0; l < L; ++l) {
        const bool take_x1 = draws.take[r * L + l];
        const int32_t s_id = src[l], t_id = static_cast<int32_t>(Vs + tgt[l]);
        // x_q: forward x0 = source, x1 = target; reverse x0 = target, x1 = source
        t.in.tokens.data()[rr * L + l] = dir == 0 ? (take_x1 ? t_id : s_id) : (take_x1 ? s_id : t_id);
        t.target[dir].data()[j * L + l] = dir == 0 ? tgt[l] : src[l];
      }
      t.in.q[rr] = draws.q[r];
    }
  return t;
}

FlowLatentRows flow_latent_rows(const FlowTrainData& data, const FlowPairDraw& draw, const ContinuousFlowModel& model,
                                const Tensor& xs, const Tensor& xt, int64_t c, const FlowRowDraws& draws, int64_t dirs,
                                int64_t B) {
  const int64_t L = model.arch.seq_len, C = model.arch.code_dim, LC = L * C, R = dirs * B;
  FlowLatentRows t;
  t.conditions = flow_row_conditions(data, draw, model, c, draws, dirs, B, 0, B);
  t.in.x = Tensor::empty({R, L, C});
  t.in.t.resize(static_cast<size_t>(R));
  t.in.cond = t.conditions.cond;
  t.in.null_mask = t.conditions.null_mask;
  t.in.direction = t.conditions.direction;
  t.u = Tensor::empty({R, L, C});
  t.one_minus_t = Tensor::empty({R, 1, 1});
  for (int64_t dir = 0; dir < dirs; ++dir)
    for (int64_t i = 0; i < B; ++i) {
      const int64_t r = dir * B + i;
      const float* s = xs.data() + int64_t(draw.rows_s[i]) * LC;
      const float* g = xt.data() + int64_t(draw.rows_t[draw.pi[i]]) * LC;
      // forward: x0 = source, x1 = target; reverse: x0 = target, x1 = source
      const float* x0 = dir == 0 ? s : g;
      const float* x1 = dir == 0 ? g : s;
      const float tf = draws.q[r];
      float* xr = t.in.x.data() + r * LC;
      float* ur = t.u.data() + r * LC;
      for (int64_t j = 0; j < LC; ++j) {
        xr[j] = (1.0f - tf) * x0[j] + tf * x1[j];  // x_t = (1 - t) x0 + t x1
        ur[j] = x1[j] - x0[j];
      }
      t.in.t[r] = tf;
      t.one_minus_t.data()[r] = 1.0f - tf;
    }
  return t;
}

Tensor condition_inv_std(const FlowBackbone& model, int64_t c, int64_t dim) {
  const std::vector<float> sd = model.condition_std(c, dim);
  Tensor inv_std = Tensor::empty({1, dim});
  for (int64_t j = 0; j < dim; ++j) inv_std.data()[j] = 1.0f / sd[j];
  return inv_std;
}

}  // namespace mf::flow
