// train_flow: the one entry point of flow training, dispatching on cfg.train.latent to the
// discrete codebook flow's trainer (flow/trainer.h) or the continuous-latent variant's
// (flow/continuous_trainer.h). A thin file so that neither trainer includes the other.
#pragma once
#include "flow/config.h"
#include "flow/train_data.h"
#include "flow/trainer.h"

namespace mf::flow {

// Trains the discrete flow, or the continuous-latent variant when cfg.train.latent is
// "continuous" (train_continuous_flow, which refuses data parallel options).
FlowTrainResult train_flow(const FlowConfig& cfg, const FlowTrainData& data, const FlowRunOptions& options);

}  // namespace mf::flow
