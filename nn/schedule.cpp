// Learning-rate schedules (formulas in schedule.h).
#include "nn/schedule.h"

#include <cmath>
#include <stdexcept>
#include <string>

namespace mf {

namespace {
double warmup_factor(int64_t step, int64_t warmup) {
  if (warmup <= 0 || step >= warmup) return 1.0;
  return static_cast<double>(step + 1) / static_cast<double>(warmup);
}
void check_step(const char* who, int64_t step) {
  if (step < 0) throw std::invalid_argument(std::string(who) + "::lr: negative step " + std::to_string(step));
}
}  // namespace

void WarmupMultiStep::validate() const {
  const std::string who = "WarmupMultiStep: ";
  if (!(base_lr >= 0)) throw std::invalid_argument(who + "base_lr must be >= 0, got " + std::to_string(base_lr));
  if (warmup_steps < 0) throw std::invalid_argument(who + "warmup_steps must be >= 0, got " + std::to_string(warmup_steps));
  if (!(gamma > 0)) throw std::invalid_argument(who + "gamma must be > 0, got " + std::to_string(gamma));
  for (size_t i = 0; i < milestones.size(); ++i) {
    if (milestones[i] < 0) throw std::invalid_argument(who + "milestone " + std::to_string(milestones[i]) + " is negative");
    if (i && milestones[i] <= milestones[i - 1])
      throw std::invalid_argument(who + "milestones must increase, got " + std::to_string(milestones[i - 1]) +
                                  " then " + std::to_string(milestones[i]));
  }
}

double WarmupMultiStep::lr(int64_t step) const {
  check_step("WarmupMultiStep", step);
  const int64_t counted = milestones_from_warmup_end ? step - warmup_steps : step;
  double lr = base_lr * warmup_factor(step, warmup_steps);
  for (int64_t m : milestones)
    if (m <= counted) lr *= gamma;
  return lr;
}

void CosineWithWarmup::validate() const {
  const std::string who = "CosineWithWarmup: ";
  if (!(base_lr >= 0)) throw std::invalid_argument(who + "base_lr must be >= 0, got " + std::to_string(base_lr));
  if (!(min_lr >= 0 && min_lr <= base_lr))
    throw std::invalid_argument(who + "min_lr must be in [0, base_lr], got " + std::to_string(min_lr));
  if (warmup_steps < 0) throw std::invalid_argument(who + "warmup_steps must be >= 0, got " + std::to_string(warmup_steps));
  if (total_steps <= warmup_steps)
    throw std::invalid_argument(who + "total_steps (" + std::to_string(total_steps) + ") must exceed warmup_steps (" +
                                std::to_string(warmup_steps) + ")");
}

double CosineWithWarmup::lr(int64_t step) const {
  check_step("CosineWithWarmup", step);
  if (step < warmup_steps) return base_lr * warmup_factor(step, warmup_steps);
  double p = static_cast<double>(step - warmup_steps) / static_cast<double>(total_steps - warmup_steps);
  if (p > 1.0) p = 1.0;
  return min_lr + (base_lr - min_lr) * 0.5 * (1.0 + std::cos(3.14159265358979323846 * p));
}

}  // namespace mf
