// Step 3 of the flow trainers in one place: the per-row random draws and the training rows built
// from them, for the plain step and the data-parallel shards of the discrete trainer
// (flow/trainer.cpp) and for the continuous-latent trainer (flow/continuous_trainer.cpp).
//
// Rows: with B pairs (FlowPairDraw's first B) and dirs = 2 when the reverse direction trains (else
// 1), row dir * B + i is pair i in direction dir: forward x0 = source, x1 = target; reverse
// x0 = target, x1 = source. A batch of pairs [i0, i0 + b) holds rows dir * b + j for pair i0 + j
// (the plain step: i0 = 0, b = B; a shard: its b pairs, both directions).
// Not here: the coupling (FlowPairDraw, flow/trainer.h) and the losses.
#pragma once
#include <cstdint>
#include <vector>

#include "core/rng.h"
#include "core/tensor.h"
#include "flow/backbone.h"
#include "flow/continuous_model.h"
#include "flow/model.h"
#include "flow/path.h"
#include "flow/train_data.h"

namespace mf::flow {

class FlowPairDraw;  // flow/trainer.h: the pairs (rows_s, rows_t, pi) the rows are built from

// The draws of every row of a step, in the order resume and the equivalence of the plain and
// sharded steps rest on: direction outer, pair inner; per row the time q ~ U[0, 1), then (c != null
// only) the guidance drop u < p_mask, then with `kappa` (the mixture path, discrete) for each of
// the L positions u < kappa(q): the position holds x1.
struct FlowRowDraws {
  std::vector<float> q;               // [dirs * B] float(q)
  std::vector<unsigned char> dropped; // [dirs * B] condition dropped to null (always for c = null)
  std::vector<unsigned char> take;    // [dirs * B * L] x_q takes x1 at the position (kappa given only)
  double kept[2] = {0, 0};            // per direction: rows not dropped, c != null (0 for c = null)
};
// Sizes `out` (no reallocation once it has held a step of this size).
void draw_flow_rows(Rng& rng, int64_t c, double p_mask, const KappaScheduler* kappa, int64_t dirs, int64_t B, int64_t L,
                    FlowRowDraws& out);

// What the rows of both trainers share: the condition input measured on the input side (source
// features forward, target reverse), its null mask, the direction and keep flags, and the input
// side's raw Phi for the feature loss.
struct FlowRowConditions {
  Tensor cond;            // [dirs * b, cond_input_dim] FlowBackbone::condition_input
  Tensor null_mask;       // [dirs * b, 1] 1 where dropped
  IndexTensor direction;  // [dirs * b]
  Tensor keep;            // [dirs * b] 1 where not dropped
  Tensor phi[2];          // per direction [b, max(dim_c, 1)] raw Phi of the pairs' input side (c != null)
  double kept[2] = {0, 0};  // per direction: rows of this batch not dropped (c != null)
};
FlowRowConditions flow_row_conditions(const FlowTrainData& data, const FlowPairDraw& draw, const FlowBackbone& model,
                                      int64_t c, const FlowRowDraws& draws, int64_t dirs, int64_t B, int64_t i0,
                                      int64_t b);

// The discrete rows of pairs [i0, i0 + b): the mixture-path state x_q (unified ids: source
// tokens in [0, Vs), target tokens Vs + [0, Vt)) and each direction's cross-entropy targets x1.
struct FlowTokenRows {
  FlowInput in;              // tokens [dirs * b, L], q, and the conditions' cond, null_mask, direction
  IndexTensor target[2];     // per direction [b * L] x1 in the output vocabulary
  FlowRowConditions conditions;
};
FlowTokenRows flow_token_rows(const FlowTrainData& data, const FlowPairDraw& draw, const FlowModel& model, int64_t c,
                              const FlowRowDraws& draws, int64_t dirs, int64_t B, int64_t i0, int64_t b);

// The continuous-latent rows of all B pairs: x_t = (1 - t) x0 + t x1 of the standardised latents
// (xs [N_s, L, C] source, xt [N_t, L, C] target) and the conditional velocity u = x1 - x0.
struct FlowLatentRows {
  ContinuousFlowInput in;  // x [dirs * B, L, C], t, and the conditions' cond, null_mask, direction
  Tensor u;                // [dirs * B, L, C] x1 - x0
  Tensor one_minus_t;      // [dirs * B, 1, 1]
  FlowRowConditions conditions;
};
FlowLatentRows flow_latent_rows(const FlowTrainData& data, const FlowPairDraw& draw, const ContinuousFlowModel& model,
                                const Tensor& xs, const Tensor& xt, int64_t c, const FlowRowDraws& draws, int64_t dirs,
                                int64_t B);

// 1 / std_c of condition c's dim columns [1, dim] (the feature loss's scale).
Tensor condition_inv_std(const FlowBackbone& model, int64_t c, int64_t dim);

}  // namespace mf::flow
