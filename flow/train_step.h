// Steps 4-5 of the flow trainers in one place, after each has its direction losses: the feature
// term over both directions (the discrete trainer's plain step and shards, flow/trainer.cpp, and
// the continuous-latent trainer, flow/continuous_trainer.cpp) and the plain step's update.
// Not here: the rows (flow/train_rows.h) and each trainer's L_FM and per-direction L_feat.
#pragma once
#include <cstdint>
#include <vector>

#include "core/ops/elementwise.h"
#include "core/tensor.h"
#include "flow/train_data.h"
#include "flow/train_rows.h"
#include "flow/trainer.h"
#include "nn/optim.h"

namespace mf::flow {

// L = L_FM + alpha L_feat (Eq. 12). L_feat sums the directions that have a feature term: forward
// when the target side has a decoder and the batch kept rows (k.kept[0] > 0), reverse likewise
// with the source side's decoder when it trains; `direction_feature_loss(dir)` (0 forward,
// 1 reverse) gives one direction's, forward first. Adds alpha L_feat to `loss`; returns L_feat's
// value, 0 when no direction has a term.
template <class DirectionFeatureLoss>
double add_feature_term(Tensor& loss, const FlowTrainData& data, const FlowRowConditions& k, bool reverse,
                        double alpha, DirectionFeatureLoss direction_feature_loss) {
  Tensor feat;
  if (data.decode_target && k.kept[0] > 0) feat = direction_feature_loss(0);
  if (reverse && data.decode_source && k.kept[1] > 0) {
    Tensor fr = direction_feature_loss(1);
    feat = feat.defined() ? add(feat, fr) : fr;
  }
  if (!feat.defined()) return 0;
  const double value = feat.item();
  loss = add(loss, mul_scalar(feat, static_cast<float>(alpha)));
  return value;
}

// Step 5 of a one-process step at 0-based `step`: L's value into st.loss (non-finite refused),
// the gradients of L (non-finite refused), clipped to global norm grad_clip (0: measured only)
// with the norm before clipping into st.grad_norm, and the optimizer's update.
void apply_flow_update(const Tensor& loss, AdamW& optimizer, const std::vector<NamedTensor>& params,
                       double grad_clip, int64_t step, FlowStepStats& st);

}  // namespace mf::flow
