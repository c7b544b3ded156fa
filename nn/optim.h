// Optimizers and gradient utilities: AdamW exactly as torch.optim.AdamW (amsgrad off,
// maximize off), and gradient-norm clipping as torch.nn.utils.clip_grad_norm_ (L2).
//
// AdamW step for one parameter p with gradient g, at that parameter's step t (1-based):
//   p <- p * (1 - lr*wd)                         decoupled weight decay, before the Adam update
//   m <- b1*m + (1-b1)*g,  v <- b2*v + (1-b2)*g*g
//   p <- p - (lr / (1-b1^t)) * m / (sqrt(v) / sqrt(1-b2^t) + eps)
// The scalars are computed in double (as Python does in torch) and rounded to float once; the
// element loop is a multi-ISA kernel (nn/kernels/isa_adamw.cpp) with a scalar reference, run in
// fixed chunks on the OpenMP pool (elementwise, so bit-identical for any thread count).
//
// Parameters whose gradient is undefined (never reached by backward) or that do not require
// grad (frozen) are skipped entirely, like torch skips p.grad is None: no decay, no step count.
//
// What it is not: a general optimizer framework. One class, param groups for per-group weight
// decay (e.g. none on biases and norms), a settable learning rate for the schedule.
#pragma once
#include <cstdint>
#include <string>
#include <vector>

#include "nn/kernels/adamw_kernel.h"
#include "nn/module.h"

namespace mf {

struct AdamWOptions {
  double lr = 1e-3;
  double beta1 = 0.9;
  double beta2 = 0.999;
  double eps = 1e-8;
  double weight_decay = 1e-2;  // torch.optim.AdamW's default
};

// Parameters sharing one weight decay (weight_decay < 0: use the optimizer's option).
struct ParamGroup {
  std::vector<NamedTensor> params;
  double weight_decay = -1.0;
};

// Per-parameter state (what a checkpoint saves): step count and the two moments.
struct AdamWParamState {
  int64_t step = 0;
  Tensor exp_avg;     // m, shape of the parameter (undefined until the first step)
  Tensor exp_avg_sq;  // v, shape of the parameter
};

class AdamW {
 public:
  AdamW(std::vector<NamedTensor> params, AdamWOptions options);
  AdamW(std::vector<ParamGroup> groups, AdamWOptions options);

  // One update of every parameter that has a gradient, at the current learning rate.
  void step();
  // Sets every managed parameter's gradient to zero.
  void zero_grad();

  void set_lr(double lr) { options_.lr = lr; }
  double lr() const { return options_.lr; }
  const AdamWOptions& options() const { return options_; }
  // Number of step() calls so far (the training step a schedule reads).
  int64_t num_steps() const { return num_steps_; }

  // --- state for checkpoints (parameter order = construction order) ---
  size_t size() const { return slots_.size(); }
  const std::string& name(size_t i) const { return slots_[i].name; }
  const Tensor& param(size_t i) const { return slots_[i].param; }
  const AdamWParamState& state(size_t i) const { return slots_[i].state; }
  // Restores one parameter's state (shapes checked; throws std::invalid_argument naming it).
  void set_state(const std::string& name, AdamWParamState state);
  void set_num_steps(int64_t n) { num_steps_ = n; }
  // Index of a parameter by name, or -1.
  int64_t find(const std::string& name) const;

 private:
  struct Slot {
    std::string name;
    Tensor param;
    double weight_decay;
    AdamWParamState state;
  };
  std::vector<Slot> slots_;
  AdamWOptions options_;
  int64_t num_steps_ = 0;
};

// The constants of one step of a parameter at its (1-based) step count t.
AdamWConstants adamw_constants(const AdamWOptions& options, double weight_decay, int64_t step);

// The element update for n elements (dispatches on active_isa()); p, m, v updated in place.
//   param[n], exp_avg[n], exp_avg_sq[n] updated; grad[n] read.
void adamw_update(float* param, float* exp_avg, float* exp_avg_sq, const float* grad, int64_t n,
                  const AdamWConstants& c);
// The scalar reference of the same update (the SIMD copies are tested against it).
void adamw_update_reference(float* param, float* exp_avg, float* exp_avg_sq, const float* grad, int64_t n,
                            const AdamWConstants& c);

// Total L2 norm of the gradients of `params` (those with a gradient), summed in double in a
// fixed order (parameter order; within a parameter fixed 4096-element chunks added in order),
// so the value does not depend on the thread count. If max_norm > 0 and the norm is finite,
// every gradient is scaled by min(1, max_norm / (norm + 1e-6)) as clip_grad_norm_ does.
// A non-finite norm is returned without scaling anything (let check_finite report it).
double clip_grad_norm(const std::vector<Tensor>& params, double max_norm);
double clip_grad_norm(const std::vector<NamedTensor>& params, double max_norm);
// The norm alone (no scaling).
double grad_norm(const std::vector<Tensor>& params);

}  // namespace mf
