// Scope guards for tests that switch the kernel set or the thread count: the value a test found
// is put back when the guard leaves scope, so one test's setting never leaks into the next.
#pragma once
#include "core/kernels/isa.h"
#include "core/parallel.h"

namespace mf::test {

// Restores the ISA level (set_isa_for_testing) active at construction.
struct IsaRestore {
  Isa saved = active_isa();
  ~IsaRestore() { set_isa_for_testing(saved); }
};

// Restores the OpenMP thread count (set_num_threads) active at construction.
struct ThreadRestore {
  int saved = num_threads();
  ~ThreadRestore() { set_num_threads(saved); }
};

}  // namespace mf::test
