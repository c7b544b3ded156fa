// The one OpenMP pool: thread count control and the size threshold below which kernels stay
// on one thread. Never create a second pool (two spinning pools on two cores ruin scaling).
#pragma once
#include <cstdint>

namespace mf {

// Sets the OpenMP thread count for all kernels (>= 1).
void set_num_threads(int n);
int num_threads();
// True when a loop with `work` multiply-adds (or element ops) should run in parallel.
inline bool worth_parallel(int64_t work) { return work >= (int64_t{1} << 15); }

}  // namespace mf
