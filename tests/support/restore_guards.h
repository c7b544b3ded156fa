// Scope guards for tests that switch the kernel set or the thread count: the value a test found
// is put back when the guard leaves scope, so one test's setting never leaks into the next; and
// the check that a computation gives the same bits at 1 and 2 threads on every ISA level.
#pragma once
#include <doctest/doctest.h>

#include <cstring>
#include <string>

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

// On every ISA level this CPU runs, run() (-> the float buffers it made, std::vector<std::vector<float>>)
// at 1 and at 2 threads must give the same buffers bit for bit. The caller holds the restore guards.
template <class Run>
void check_same_bits_on_1_and_2_threads(Run run) {
  for (Isa isa : available_isas()) {
    INFO("isa_name(isa): " << std::string(isa_name(isa)));
    set_isa_for_testing(isa);
    set_num_threads(1);
    const auto one = run();
    set_num_threads(2);
    const auto two = run();
    REQUIRE(one.size() == two.size());
    for (size_t i = 0; i < one.size(); ++i) {
      CAPTURE(i);
      REQUIRE(one[i].size() == two[i].size());
      CHECK(std::memcmp(one[i].data(), two[i].data(), sizeof(float) * one[i].size()) == 0);
    }
  }
}

}  // namespace mf::test
