// The training suites' --phases tables (see phases.h).
#include "bench/phases.h"

#include <time.h>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>

#include "core/kernels/gemm.h"
#include "core/profile.h"

namespace mf::bench {

namespace {

double thread_cpu_seconds() {
  timespec ts;
  clock_gettime(CLOCK_THREAD_CPUTIME_ID, &ts);
  return static_cast<double>(ts.tv_sec) + 1e-9 * static_cast<double>(ts.tv_nsec);
}

std::chrono::steady_clock::time_point g_profile_t0;

}  // namespace

double median_of(std::vector<double> v) {
  std::sort(v.begin(), v.end());
  const size_t h = v.size() / 2;
  return v.size() % 2 ? v[h] : 0.5 * (v[h - 1] + v[h]);
}

double measure_fma_peak(int threads, int64_t (*probe)(int64_t, float*)) {
  if (!probe) probe = mf::fma_peak_probe;
  const int64_t iterations = int64_t{1} << 23;
  std::vector<double> rates;
  float sink = 0.0f;
  for (int rep = 0; rep < 6; ++rep) {
    double rate = 0;
#pragma omp parallel num_threads(threads) reduction(+ : rate)
    {
      float s = 0.0f;
      const double c0 = thread_cpu_seconds();
      const int64_t flops = probe(iterations, &s);
      rate += static_cast<double>(flops) / (thread_cpu_seconds() - c0) * 1e-9;
#pragma omp atomic
      sink += s;
    }
    if (rep > 0) rates.push_back(rate);  // rep 0 warms up
  }
  if (!std::isfinite(sink)) std::fprintf(stderr, "moreflow-bench: FMA probe produced %g\n", sink);
  return median_of(rates);
}

bool wants_phases(const Args& a) { return std::find(a.rest.begin(), a.rest.end(), "--phases") != a.rest.end(); }

void profile_begin() {
  prof::enable(true);
  g_profile_t0 = std::chrono::steady_clock::now();
}

double profile_end_ms() {
  const double ms = std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - g_profile_t0).count();
  prof::g_enabled = false;  // keeps the counts for the table
  return ms;
}

void print_phase_table(const Args& a, const std::string& label, int threads, int steps, double total_ms, double peak) {
  const double step_ms = total_ms / steps;
  auto rows = [&](const char* kind, std::vector<prof::Entry> list) {
    if (std::string(kind) == "op")  // slowest first
      std::stable_sort(list.begin(), list.end(), [](const prof::Entry& x, const prof::Entry& y) { return x.ms > y.ms; });
    double sum = 0;
    for (const prof::Entry& e : list) {
      const double ms = e.ms / steps, gflops = e.ms > 0 ? e.flops / (e.ms * 1e6) : 0.0;
      sum += e.ms;
      if (a.json)
        std::printf("{\"suite\":\"%s\",\"kind\":\"%s\",\"threads\":%d,\"name\":\"%s\",\"ms_per_step\":%.4f,\"share\":%.4f,"
                    "\"calls_per_step\":%.1f,\"gemm_gflop_per_step\":%.4f,\"gemm_gflops\":%.2f,\"fma_peak_gflops\":%.1f}\n",
                    label.c_str(), kind, threads, e.name.c_str(), ms, ms / step_ms, double(e.calls) / steps,
                    e.flops / steps * 1e-9, gflops, peak);
      else
        std::printf("  %-5s %-34s %9.3f %6.1f%% %7.1f %10.3f %9.1f %6.1f%%\n", kind, e.name.c_str(), ms, 100.0 * ms / step_ms,
                    double(e.calls) / steps, e.flops / steps * 1e-9, gflops, 100.0 * gflops / peak);
    }
    return sum / steps;
  };
  if (!a.json) {
    std::printf("%s, %d thread(s): %d profiled steps, %.2f ms/step, FMA peak %.1f GFLOP/s\n", label.c_str(), threads, steps,
                step_ms, peak);
    std::printf("  %-5s %-34s %9s %7s %7s %10s %9s %7s\n", "kind", "name", "ms/step", "share", "calls", "GEMM GFLOP",
                "GFLOP/s", "% peak");
  }
  const double phase_ms = rows("phase", prof::phases());
  const double op_ms = rows("op", prof::ops());
  if (!a.json)
    std::printf("  phases cover %.1f%% of the step (the rest: the loop, logging-free stats), ops %.1f%%\n",
                100.0 * phase_ms / step_ms, 100.0 * op_ms / step_ms);
  std::fflush(stdout);
}

}  // namespace mf::bench
