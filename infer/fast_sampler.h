// The graph-free token sampler of flow/fast_sampler.h, attached to a loaded FlowRun.
//
// attach_fast_sampler converts the run's weights to the model-file layout in memory
// (flow_model_writer + ModelFileWriter::serialize: the bytes `moreflow export-model` would
// write, verified by ModelFile the same way) and serves flow::retarget_tokens' most-likely
// requests from an infer::Engine on the calling thread (Engine::sample_tokens). `moreflow
// retarget`, `moreflow eval` and the Python Retargeter attach it after load_flow_run; their
// --graph-sampler flag (python: graph_sampler=True) keeps the graph path. Header-only for the
// same reason as export_flow.h: mf_infer must not link the training stack.
// Measured (docs/embed.md, `moreflow-bench retarget`): the flow's share of a window drops from
// the graph path's per-op dispatch to the engine's fixed-arena loop; codes agree with the graph
// path's on every window `export-model --verify` and the tests check.
#pragma once
#include <memory>
#include <mutex>

#include "flow/fast_sampler.h"
#include "flow/retarget.h"
#include "infer/engine.h"
#include "infer/export_flow.h"

namespace mf::infer {

class EngineTokenSampler final : public flow::FastTokenSampler {
 public:
  explicit EngineTokenSampler(const flow::FlowRun& run)
      : engine_(std::make_unique<ModelFile>(flow_model_writer(run, true, {{"fast_sampler", run.path}}).serialize(),
                                            run.path + " (in memory)"),
                1) {}
  void sample(const flow::TokenSampleRequest& r, const int32_t* codes_in, int32_t* codes_out) override {
    RetargetRequest req;
    req.condition = r.condition;
    req.phi = r.phi;
    req.phi_dim = r.phi_dim;
    req.guidance = r.guidance;
    req.steps = r.steps;
    req.reverse = r.reverse;
    req.held = r.held;
    req.first_step = r.first_step;
    std::lock_guard<std::mutex> lock(mu_);  // one arena: one window at a time
    engine_.sample_tokens(req, codes_in, codes_out);
  }
  const Engine& engine() const { return engine_; }

 private:
  std::mutex mu_;
  Engine engine_;
};

// A discrete run whose condition input is the whole window's Phi (not train.segment_condition)
// and whose model the model-file layout holds.
inline bool fast_sampler_supported(const flow::FlowRun& run) { return run.model && run.pair.condition_segments == 1; }

// Attaches the sampler when supported; returns whether it did.
inline bool attach_fast_sampler(flow::FlowRun& run) {
  if (!fast_sampler_supported(run)) return false;
  run.fast = std::make_shared<EngineTokenSampler>(run);
  return true;
}

}  // namespace mf::infer
