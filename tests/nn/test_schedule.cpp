// LR schedules against hand-computed values.
#include <doctest/doctest.h>

#include <cmath>
#include <stdexcept>

#include "nn/schedule.h"

using namespace mf;

TEST_CASE("WarmupMultiStep: linear warm-up, then gamma at each milestone") {
  WarmupMultiStep s;
  s.base_lr = 2e-4;
  s.warmup_steps = 4;
  s.milestones = {10, 20};
  s.gamma = 0.05;
  s.validate();
  // Warm-up: (step+1)/4 of the base rate.
  CHECK(s.lr(0) == doctest::Approx(0.5e-4));
  CHECK(s.lr(1) == doctest::Approx(1.0e-4));
  CHECK(s.lr(2) == doctest::Approx(1.5e-4));
  CHECK(s.lr(3) == doctest::Approx(2.0e-4));
  CHECK(s.lr(9) == doctest::Approx(2.0e-4));
  // Milestone 10 counted from step 0: update number 11 (step 10) runs at 2e-4 * 0.05.
  CHECK(s.lr(10) == doctest::Approx(1e-5));
  CHECK(s.lr(19) == doctest::Approx(1e-5));
  CHECK(s.lr(20) == doctest::Approx(5e-7));
  CHECK(s.lr(100000) == doctest::Approx(5e-7));
  // T2M-GPT style: milestones counted from the end of the warm-up.
  s.milestones_from_warmup_end = true;
  CHECK(s.lr(13) == doctest::Approx(2e-4));
  CHECK(s.lr(14) == doctest::Approx(1e-5));
  CHECK(s.lr(24) == doctest::Approx(5e-7));
  // No warm-up: the base rate from step 0.
  WarmupMultiStep flat;
  flat.base_lr = 1e-3;
  flat.milestones = {2};
  flat.gamma = 0.5;
  CHECK(flat.lr(0) == 1e-3);
  CHECK(flat.lr(1) == 1e-3);
  CHECK(flat.lr(2) == 5e-4);
}

TEST_CASE("CosineWithWarmup: warm-up, half-cosine to min_lr, then flat") {
  CosineWithWarmup s;
  s.base_lr = 1e-3;
  s.min_lr = 1e-5;
  s.warmup_steps = 10;
  s.total_steps = 110;
  s.validate();
  CHECK(s.lr(0) == doctest::Approx(1e-4));
  CHECK(s.lr(4) == doctest::Approx(5e-4));
  CHECK(s.lr(10) == doctest::Approx(1e-3));  // p = 0
  // p = 0.5: min + (base - min) / 2.
  CHECK(s.lr(60) == doctest::Approx(1e-5 + 0.5 * (1e-3 - 1e-5)));
  // p = 0.25: (1 + cos(pi/4)) / 2 = 0.853553...
  CHECK(s.lr(35) == doctest::Approx(1e-5 + (1e-3 - 1e-5) * 0.8535533905932737));
  CHECK(s.lr(110) == doctest::Approx(1e-5));
  CHECK(s.lr(500) == doctest::Approx(1e-5));
  // Monotone after warm-up.
  for (int64_t k = 10; k < 120; ++k) CHECK(s.lr(k + 1) <= s.lr(k));
}

TEST_CASE("schedules: bad settings throw naming the field") {
  WarmupMultiStep s;
  s.milestones = {5, 5};
  CHECK_THROWS_WITH_AS(s.validate(), doctest::Contains("milestones must increase"), std::invalid_argument);
  s.milestones = {5};
  s.gamma = 0;
  CHECK_THROWS_WITH_AS(s.validate(), doctest::Contains("gamma"), std::invalid_argument);
  CHECK_THROWS_AS(s.lr(-1), std::invalid_argument);
  CosineWithWarmup c;
  c.warmup_steps = 10;
  c.total_steps = 10;
  CHECK_THROWS_WITH_AS(c.validate(), doctest::Contains("total_steps"), std::invalid_argument);
  c.total_steps = 20;
  c.min_lr = 1.0;
  CHECK_THROWS_WITH_AS(c.validate(), doctest::Contains("min_lr"), std::invalid_argument);
}
