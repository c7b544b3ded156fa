// A toy flow problem for trainer tests (no tokenizers, no characters): 64 random token windows of
// 8 tokens from a vocabulary of 12 on each side, a "per-position" condition whose features follow
// the tokens, random 4-dim codebooks and a stateless "decoder" (the sum over code channels), so
// the feature loss runs; a 1-layer transformer config with dropout, OT coupling and the feature
// loss. Used by the accumulation and real-kill tests. Also toy_pair_config, the config of the
// token-mapping toy pairs of test_toy_pair.cpp and test_continuous.cpp.
#pragma once
#include "core/ops/reduce.h"
#include "core/rng.h"
#include "flow/config.h"
#include "flow/train_data.h"

namespace mf::test {

using flow::FlowConfig;
using flow::FlowSide;
using flow::FlowTrainData;

inline constexpr int64_t kToyVocab = 12, kToyLen = 8, kToyPool = 64, kToyCode = 4;

inline FlowTrainData toy_flow_data() {
  FlowTrainData d;
  Rng rng(11);
  d.condition_names = {"null", "per-position"};
  d.condition_dims = {0, kToyLen};
  for (FlowSide* side : {&d.source, &d.target}) {
    side->tokens = IndexTensor::empty({kToyPool, kToyLen});
    for (int64_t i = 0; i < side->tokens.numel(); ++i) side->tokens.data()[i] = static_cast<int32_t>(rng.below(kToyVocab));
    side->vocab = kToyVocab;
    side->features.resize(2);
    side->features[1] = Tensor::empty({kToyPool, kToyLen});
    for (int64_t i = 0; i < kToyPool * kToyLen; ++i)
      side->features[1].data()[i] = 0.3f * float(side->tokens.data()[i]) + 0.1f * rng.uniform(-1, 1);
  }
  d.source_codebook = Tensor::empty({kToyVocab, kToyCode});
  d.target_codebook = Tensor::empty({kToyVocab, kToyCode});
  for (int64_t i = 0; i < kToyVocab * kToyCode; ++i) {
    d.source_codebook.data()[i] = rng.uniform(-1, 1);
    d.target_codebook.data()[i] = rng.uniform(-1, 1);
  }
  // "decoder": Phi [B, L] = sum over code channels of z [B, C, L] (differentiable in z, no state)
  d.decode_target = [](const Tensor& z, int64_t) { return sum(z, 1); };
  d.decode_source = d.decode_target;
  return d;
}

inline FlowConfig toy_flow_config(int64_t iterations) {
  FlowConfig c;
  c.name = "toy";
  c.arch.d_model = 16;
  c.arch.layers = 1;
  c.arch.heads = 2;
  c.arch.d_ff = 32;
  c.arch.dropout = 0.1;  // the dropout streams must give each shard the same masks on any rank
  c.train.iterations = iterations;
  c.train.batch = 8;
  c.train.coupling = "ot";
  c.train.coupling_k = 12;
  c.train.lr = 3e-3;
  c.train.warmup = 2;
  c.train.min_lr = 2e-4;
  c.train.p_mask = 0.3;
  c.train.alpha = 0.5;
  c.train.seed = 3;
  c.train.log_every = 1;
  c.train.checkpoint_every = 2;
  return c;
}

// The token-mapping toy pairs' config (tests/flow/test_toy_pair.cpp, and with latent = continuous
// test_continuous.cpp): 32 wide, two layers, no dropout, NN coupling.
inline FlowConfig toy_pair_config(int64_t iterations) {
  FlowConfig c;
  c.name = "toy";
  c.arch.d_model = 32;
  c.arch.layers = 2;
  c.arch.heads = 2;
  c.arch.d_ff = 64;
  c.arch.dropout = 0.0;
  c.train.iterations = iterations;
  c.train.batch = 64;
  c.train.coupling = "nn";
  c.train.coupling_k = 64;
  c.train.lr = 3e-3;
  c.train.warmup = 20;
  c.train.min_lr = 2e-4;
  c.train.p_mask = 0.1;
  c.train.seed = 7;
  c.train.log_every = 50;
  c.train.checkpoint_every = 1000;
  return c;
}

}  // namespace mf::test
