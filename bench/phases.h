// Shared by the training suites' --phases tables and the gemm suite: the FP32 FMA peak and the
// per-phase / per-op breakdown of a training step from core/profile.h.
#pragma once
#include <cstdint>
#include <string>
#include <vector>

#include "bench/suite_registry.h"

namespace mf::bench {

double median_of(std::vector<double> v);

// FP32 FMA peak with `threads` threads (GFLOP/s): every thread runs the register-only probe and
// its rate is its flops over its own thread CPU time, summed over the threads; median of 5.
// CPU time, not wall time, because this is the hardware ceiling: on a loaded machine the wall
// clock would charge other processes' time slices to the probe (the timings do see them).
// `probe` (default: mf::fma_peak_probe, the fp32 FMA probe) may be another register-only probe
// with the same contract, e.g. mf::bf16_dot_peak_probe.
double measure_fma_peak(int threads, int64_t (*probe)(int64_t iterations, float* sink) = nullptr);

// Whether `--phases` is among the suite's arguments.
bool wants_phases(const Args& a);

// Runs `step` `steps` times with core/profile.h on and prints each phase's and each op's wall
// time per step, share of the step, GEMM GFLOP/s and share of the FMA peak at `threads`
// (text table, or one JSON object per row with --json). `label`: e.g. "flow-train cpu".
template <class F>
void profile_steps(const Args& a, const std::string& label, int threads, int steps, F&& step);

void print_phase_table(const Args& a, const std::string& label, int threads, int steps, double total_ms, double peak_gflops);
void profile_begin();
double profile_end_ms();  // wall time since profile_begin

template <class F>
void profile_steps(const Args& a, const std::string& label, int threads, int steps, F&& step) {
  const double peak = measure_fma_peak(threads);
  step();  // warm
  profile_begin();
  for (int i = 0; i < steps; ++i) step();
  const double total = profile_end_ms();
  print_phase_table(a, label, threads, steps, total, peak);
}

}  // namespace mf::bench
