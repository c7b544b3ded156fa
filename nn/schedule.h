// Learning-rate schedules as pure functions of the training step (0-based: `step` is the number
// of optimizer updates already done, so lr(step) is the rate of update number step+1). Being
// pure, a resumed run gets the same rates as an uninterrupted one with no schedule state to
// save.
//
//   WarmupMultiStep (T2M-GPT's VQ schedule):
//     lr(s) = base * w(s) * gamma^#{m in milestones : m <= s - warmup_offset}
//     w(s)  = (s + 1) / warmup   for s < warmup, else 1
//   T2M-GPT runs its warm-up (lr*(i+1)/(W+1), i = 1..W-1) as a separate loop before the main
//   loop and counts its MultiStepLR milestones from the end of it; set
//   milestones_from_warmup_end = true to count milestones from step `warmup` the same way.
//   CosineWithWarmup (the flow trainer):
//     lr(s) = base * (s + 1) / warmup                                   for s < warmup
//     lr(s) = min + (base - min) * (1 + cos(pi * p)) / 2, p = (s - warmup) / (total - warmup)
//   with p clamped to [0, 1] (lr stays at min after `total` steps).
#pragma once
#include <cstdint>
#include <vector>

namespace mf {

struct WarmupMultiStep {
  double base_lr = 2e-4;
  int64_t warmup_steps = 0;         // 0: no warm-up
  std::vector<int64_t> milestones;  // increasing
  double gamma = 0.05;
  bool milestones_from_warmup_end = false;
  // Throws std::invalid_argument naming the bad field.
  void validate() const;
  double lr(int64_t step) const;
};

struct CosineWithWarmup {
  double base_lr = 1e-4;
  double min_lr = 0.0;
  int64_t warmup_steps = 0;
  int64_t total_steps = 1;  // > warmup_steps
  void validate() const;
  double lr(int64_t step) const;
};

}  // namespace mf
