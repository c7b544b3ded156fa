// The one OpenMP pool: thread count control, the size threshold below which kernels stay on
// one thread, and parallel_for. Never create a second pool (two spinning pools on two cores
// ruin scaling).
//
// A loop that stays on one thread must not enter an OpenMP region at all: libgomp builds (and
// frees) a fresh team, a malloc, for every region that runs with one thread (an `if (false)`
// clause, num_threads(1), one configured thread, or a region nested in another), while a
// multi-thread team is cached. team_available() and parallel_for keep such loops plain, so a
// training step makes no allocation (tests/core/test_pool.cpp).
#pragma once
#include <omp.h>

#include <cstdint>

namespace mf {

// Sets the OpenMP thread count for all kernels (>= 1).
void set_num_threads(int n);
int num_threads();
// True when a loop with `work` multiply-adds (or element ops) should run in parallel.
inline bool worth_parallel(int64_t work) { return work >= (int64_t{1} << 15); }
// True when a parallel region entered now would get more than one thread.
inline bool team_available() { return omp_get_max_threads() > 1 && !omp_in_parallel(); }

// body(i) for i in [0, n): static contiguous chunks over the pool when `parallel` and a team
// is available, else a plain loop on this thread. body must not throw when run in parallel.
template <class F>
void parallel_for(int64_t n, bool parallel, F&& body) {
  if (parallel && n > 1 && team_available()) {
#pragma omp parallel for schedule(static)
    for (int64_t i = 0; i < n; ++i) body(i);
  } else {
    for (int64_t i = 0; i < n; ++i) body(i);
  }
}

// body(ith, nth) once per thread of a team when `parallel` and a team is available, else
// body(0, 1) on this thread (for loops that split work by thread index themselves).
template <class F>
void parallel_region(bool parallel, F&& body) {
  if (parallel && team_available()) {
#pragma omp parallel
    body(static_cast<int64_t>(omp_get_thread_num()), static_cast<int64_t>(omp_get_num_threads()));
  } else {
    body(int64_t{0}, int64_t{1});
  }
}

}  // namespace mf
