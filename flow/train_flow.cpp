// The dispatch of flow training on train.latent (see train_flow.h).
#include "flow/train_flow.h"

#include "flow/continuous_trainer.h"

namespace mf::flow {

FlowTrainResult train_flow(const FlowConfig& cfg, const FlowTrainData& data, const FlowRunOptions& options) {
  if (cfg.train.continuous()) return train_continuous_flow(cfg, data, options);
  return train_discrete_flow(cfg, data, options);
}

}  // namespace mf::flow
