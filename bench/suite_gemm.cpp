// `moreflow-bench gemm`: SGEMM throughput of mf::gemm against Eigen and OpenBLAS.
//
//   moreflow-bench gemm [--json] [--repeats N] [--threads 1,2] [--cases MxNxK,...] [--min-sample-ms T]
//
// Cases are named MxNxK: C[M, N] = A[M, K] B[K, N], all row-major, no transposes, alpha 1,
// beta 0. Default cases: 256x256x256, 512x512x512, 1024x1024x1024 and the workload shapes
// 2048x512x1536 (M=2048, N=512, K=1536) and 4096x2048x512 (M=4096, N=2048, K=512).
// Per case, implementation and thread count: one untimed warm-up, then --repeats (default 7,
// at least 5) timed samples; a sample is a batch of calls lasting >= --min-sample-ms (default
// 20) and reports ms per call. GFLOP/s = 2 M N K / median time; peak_pct relates it to the FP32
// FMA peak measured first at the same thread count (fma_peak_probe, active ISA, 12 register
// accumulators per thread).
//
// Peers (each validated against mf::gemm's result before it is timed):
//   eigen     Eigen::Map of the row-major buffers, C.noalias() = A * B, Eigen::setNbThreads.
//             Compiled with this file's flags (the project builds without -march, so Eigen's
//             kernels here are its SSE2 baseline).
//   openblas  cblas_sgemm, run in a child process (this program re-executed with
//             --openblas-child) whose environment lacks OPENBLAS_CORETYPE / OPENBLAS_L2_SIZE
//             (they force slower Haswell kernels and are read when the library loads), so it
//             runs its native kernel; the child prints openblas_get_corename() and
//             openblas_get_config(), sets openblas_set_num_threads. Keeping OpenBLAS's pthread
//             pool out of this process also keeps it from spinning while our OpenMP pool is timed.
//             Skipped (with a message) when moreflow-bench was built without MF_HAVE_OPENBLAS.
// With --json every line is one JSON object: result lines
//   {"suite":"gemm","case":"512x512x512","impl":"moreflow","threads":2,"median_ms":..,"min_ms":..,
//    "max_ms":..,"gflops":..,"peak_pct":..}
// and "meta" lines (the case convention, the FMA peak per thread count, OpenBLAS's core).
#include <spawn.h>
#include <sys/wait.h>
#include <unistd.h>

#include <Eigen/Core>
#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <string>
#include <vector>

#include <omp.h>

#include "bench/suite_registry.h"
#include "bench/timing.h"
#include "core/kernels/gemm.h"
#include "core/kernels/isa.h"
#include "core/parallel.h"
#include "core/rng.h"

#ifdef MF_HAVE_OPENBLAS
#include <cblas.h>
#endif

extern char** environ;

namespace {

using Clock = std::chrono::steady_clock;

struct GemmCase {
  int64_t M, N, K;
  std::string name() const { return std::to_string(M) + "x" + std::to_string(N) + "x" + std::to_string(K); }
  double flops() const { return 2.0 * static_cast<double>(M) * static_cast<double>(N) * static_cast<double>(K); }
};

std::vector<std::string> split(const std::string& s, char sep) {
  std::vector<std::string> out;
  size_t pos = 0;
  while (pos < s.size()) {
    size_t end = s.find(sep, pos);
    if (end == std::string::npos) end = s.size();
    if (end > pos) out.push_back(s.substr(pos, end - pos));
    pos = end + 1;
  }
  return out;
}

std::vector<GemmCase> parse_cases(const std::string& list) {
  std::vector<GemmCase> cases;
  for (const std::string& c : split(list, ',')) {
    const std::vector<std::string> d = split(c, 'x');
    if (d.size() != 3) {
      std::fprintf(stderr, "moreflow-bench gemm: case '%s' is not MxNxK\n", c.c_str());
      std::exit(2);
    }
    cases.push_back({std::stoll(d[0]), std::stoll(d[1]), std::stoll(d[2])});
  }
  return cases;
}

std::string join_ints(const std::vector<int>& v) {
  std::string s;
  for (size_t i = 0; i < v.size(); ++i) s += (i ? "," : "") + std::to_string(v[i]);
  return s;
}

// Operands of a case, filled from fixed seeds (the OpenBLAS child rebuilds the same ones).
struct Operands {
  std::vector<float> A, B;  // A [M, K], B [K, N], row-major
  explicit Operands(const GemmCase& c) {
    A.resize(static_cast<size_t>(c.M * c.K));
    B.resize(static_cast<size_t>(c.K * c.N));
    mf::Rng ra(11), rb(12);
    for (float& x : A) x = ra.uniform(-1.0f, 1.0f);
    for (float& x : B) x = rb.uniform(-1.0f, 1.0f);
  }
};

// Our result, the reference every peer is validated against (K-sum float rounding tolerance).
bool validate(const char* impl, const GemmCase& c, const std::vector<float>& got, const std::vector<float>& ours) {
  const double atol = 1e-5 * static_cast<double>(c.K), rtol = 1e-4;
  double worst = 0;
  int64_t worst_i = -1;
  for (size_t i = 0; i < ours.size(); ++i) {
    const double d = std::fabs(static_cast<double>(got[i]) - ours[i]);
    const double excess = d - (atol + rtol * std::fabs(static_cast<double>(ours[i])));
    if (!(excess <= worst)) worst = excess, worst_i = static_cast<int64_t>(i);
  }
  if (worst_i >= 0) {
    std::fprintf(stderr, "moreflow-bench gemm: %s result differs from mf::gemm on %s at %lld: %g vs %g\n", impl,
                 c.name().c_str(), static_cast<long long>(worst_i), got[worst_i], ours[worst_i]);
    return false;
  }
  return true;
}

void our_gemm(const GemmCase& c, const Operands& o, float* C) {
  mf::gemm(false, false, c.M, c.N, c.K, 1.0f, o.A.data(), c.K, o.B.data(), c.N, 0.0f, C, c.N);
}

// Times f: calls per sample chosen from the warm-up so a sample lasts >= min_sample_ms.
template <class F>
mf::bench::Timing time_case(int repeats, double min_sample_ms, F&& f) {
  const auto t0 = Clock::now();
  f();  // warm-up (also sizes the batch)
  const double once_ms = std::chrono::duration<double, std::milli>(Clock::now() - t0).count();
  const int batch = std::max(1, static_cast<int>(std::ceil(min_sample_ms / std::max(once_ms, 1e-3))));
  mf::bench::Timing t = mf::bench::time_repeats(
      repeats,
      [&] {
        for (int b = 0; b < batch; ++b) f();
      },
      0);
  t.median_ms /= batch;
  t.min_ms /= batch;
  t.max_ms /= batch;
  return t;
}

void print_result(bool json, const GemmCase& c, const char* impl, int threads, const mf::bench::Timing& t,
                  double peak_gflops) {
  const double gflops = c.flops() / (t.median_ms * 1e6);
  const double pct = peak_gflops > 0 ? 100.0 * gflops / peak_gflops : 0.0;
  if (json)
    std::printf("{\"suite\":\"gemm\",\"case\":\"%s\",\"impl\":\"%s\",\"threads\":%d,\"median_ms\":%.4f,"
                "\"min_ms\":%.4f,\"max_ms\":%.4f,\"gflops\":%.1f,\"peak_pct\":%.1f}\n",
                c.name().c_str(), impl, threads, t.median_ms, t.min_ms, t.max_ms, gflops, pct);
  else
    std::printf("%-16s %-9s %7d %10.3f %10.3f %10.3f %9.1f %7.1f\n", c.name().c_str(), impl, threads, t.median_ms,
                t.min_ms, t.max_ms, gflops, pct);
  std::fflush(stdout);
}

// FP32 FMA peak with `threads` threads: every thread runs the register-only probe, wall time of
// the slowest, median of 5.
double measure_fma_peak(int threads) {
  const int64_t iterations = int64_t{1} << 23;
  std::vector<double> rates;
  float sink = 0.0f;
  for (int rep = 0; rep < 6; ++rep) {
    int64_t flops = 0;
    const auto t0 = Clock::now();
#pragma omp parallel num_threads(threads) reduction(+ : flops)
    {
      float s = 0.0f;
      flops += mf::fma_peak_probe(iterations, &s);
#pragma omp atomic
      sink += s;
    }
    const double s = std::chrono::duration<double>(Clock::now() - t0).count();
    if (rep > 0) rates.push_back(static_cast<double>(flops) / s * 1e-9);  // rep 0 warms up
  }
  std::sort(rates.begin(), rates.end());
  if (!std::isfinite(sink)) std::fprintf(stderr, "moreflow-bench gemm: FMA probe produced %g\n", sink);
  return rates[rates.size() / 2];
}

#ifdef MF_HAVE_OPENBLAS
// The child: OpenBLAS with its native kernel. peaks[i] belongs to threads[i].
int run_openblas_child(const mf::bench::Args& a, const std::vector<GemmCase>& cases, const std::vector<double>& peaks,
                       double min_sample_ms) {
  if (a.json)
    std::printf("{\"suite\":\"gemm\",\"meta\":\"openblas\",\"corename\":\"%s\",\"config\":\"%s\"}\n",
                openblas_get_corename(), openblas_get_config());
  else
    std::printf("# OpenBLAS core %s, config: %s\n", openblas_get_corename(), openblas_get_config());
  std::fflush(stdout);
  mf::set_num_threads(1);  // our result for validation, on the calling thread only
  for (const GemmCase& c : cases) {
    const Operands o(c);
    std::vector<float> ours(static_cast<size_t>(c.M * c.N)), theirs(ours.size());
    our_gemm(c, o, ours.data());
    for (size_t ti = 0; ti < a.threads.size(); ++ti) {
      const int nt = a.threads[ti];
      openblas_set_num_threads(nt);
      auto f = [&] {
        cblas_sgemm(CblasRowMajor, CblasNoTrans, CblasNoTrans, static_cast<int>(c.M), static_cast<int>(c.N),
                    static_cast<int>(c.K), 1.0f, o.A.data(), static_cast<int>(c.K), o.B.data(), static_cast<int>(c.N),
                    0.0f, theirs.data(), static_cast<int>(c.N));
      };
      std::fill(theirs.begin(), theirs.end(), 0.0f);
      f();
      if (!validate("openblas", c, theirs, ours)) return 1;
      print_result(a.json, c, "openblas", nt, time_case(a.repeats, min_sample_ms, f), ti < peaks.size() ? peaks[ti] : 0);
    }
  }
  return 0;
}

// Re-executes this program as the OpenBLAS child without the two OPENBLAS_* overrides.
int spawn_openblas_child(const mf::bench::Args& a, const std::string& cases, const std::vector<double>& peaks,
                         double min_sample_ms) {
  std::string peak_list;
  for (size_t i = 0; i < peaks.size(); ++i) peak_list += (i ? "," : "") + std::to_string(peaks[i]);
  std::vector<std::string> args = {"moreflow-bench", "gemm", "--openblas-child", "--repeats", std::to_string(a.repeats),
                                   "--threads", join_ints(a.threads), "--cases", cases, "--peaks", peak_list,
                                   "--min-sample-ms", std::to_string(min_sample_ms)};
  if (a.json) args.push_back("--json");
  std::vector<char*> argv;
  for (auto& s : args) argv.push_back(s.data());
  argv.push_back(nullptr);
  std::vector<char*> envp;
  for (char** e = environ; *e; ++e)
    if (std::strncmp(*e, "OPENBLAS_CORETYPE=", 18) != 0 && std::strncmp(*e, "OPENBLAS_L2_SIZE=", 17) != 0)
      envp.push_back(*e);
  envp.push_back(nullptr);
  std::fflush(stdout);
  pid_t pid;
  if (posix_spawn(&pid, "/proc/self/exe", nullptr, nullptr, argv.data(), envp.data()) != 0) {
    std::perror("moreflow-bench gemm: posix_spawn of the OpenBLAS child");
    return 1;
  }
  int status = 0;
  if (waitpid(pid, &status, 0) < 0 || !WIFEXITED(status) || WEXITSTATUS(status) != 0) {
    std::fprintf(stderr, "moreflow-bench gemm: the OpenBLAS child failed\n");
    return 1;
  }
  return 0;
}
#endif

int run_gemm_suite(const mf::bench::Args& a) {
  const std::string case_list = a.get("--cases", "256x256x256,512x512x512,1024x1024x1024,2048x512x1536,4096x2048x512");
  const std::vector<GemmCase> cases = parse_cases(case_list);
  const double min_sample_ms = std::stod(a.get("--min-sample-ms", "20"));
  if (a.repeats < 5) {
    std::fprintf(stderr, "moreflow-bench gemm: --repeats must be >= 5\n");
    return 2;
  }
  const bool child = std::find(a.rest.begin(), a.rest.end(), "--openblas-child") != a.rest.end();
  if (child) {
#ifdef MF_HAVE_OPENBLAS
    std::vector<double> peaks;
    for (const std::string& p : split(a.get("--peaks", ""), ',')) peaks.push_back(std::stod(p));
    return run_openblas_child(a, cases, peaks, min_sample_ms);
#else
    return 1;
#endif
  }

  const mf::GemmBlocking blk = mf::gemm_blocking();
  const char* isa = mf::isa_name(mf::active_isa());
  if (a.json)
    std::printf("{\"suite\":\"gemm\",\"meta\":\"convention\",\"case\":\"MxNxK\",\"op\":\"C[M,N] = A[M,K] B[K,N], "
                "row-major, alpha 1, beta 0\",\"isa\":\"%s\",\"mr\":%lld,\"nr\":%lld,\"mc\":%lld,\"kc\":%lld,"
                "\"nc\":%lld}\n",
                isa, (long long)blk.mr, (long long)blk.nr, (long long)blk.mc, (long long)blk.kc, (long long)blk.nc);
  else
    std::printf("# case MxNxK: C[M,N] = A[M,K] B[K,N], row-major; mf::gemm isa %s, tile %lldx%lld, mc %lld kc %lld nc %lld\n",
                isa, (long long)blk.mr, (long long)blk.nr, (long long)blk.mc, (long long)blk.kc, (long long)blk.nc);
  std::vector<double> peaks;
  for (int nt : a.threads) {
    peaks.push_back(measure_fma_peak(nt));
    if (a.json)
      std::printf("{\"suite\":\"gemm\",\"meta\":\"fma_peak\",\"isa\":\"%s\",\"threads\":%d,\"gflops\":%.1f}\n", isa, nt,
                  peaks.back());
    else
      std::printf("# FP32 FMA peak (%s, %d threads): %.1f GFLOP/s\n", isa, nt, peaks.back());
  }
  if (!a.json)
    std::printf("%-16s %-9s %7s %10s %10s %10s %9s %7s\n", "case", "impl", "threads", "median_ms", "min_ms", "max_ms",
                "GFLOP/s", "%peak");
  std::fflush(stdout);

  const int saved_threads = mf::num_threads();
  int rc = 0;
  for (const GemmCase& c : cases) {
    const Operands o(c);
    std::vector<float> ours(static_cast<size_t>(c.M * c.N)), theirs(ours.size());
    mf::set_num_threads(1);
    our_gemm(c, o, ours.data());
    using RowMajor = Eigen::Matrix<float, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor>;
    Eigen::Map<const RowMajor> A(o.A.data(), c.M, c.K), B(o.B.data(), c.K, c.N);
    Eigen::Map<RowMajor> C(theirs.data(), c.M, c.N);
    for (size_t ti = 0; ti < a.threads.size(); ++ti) {
      const int nt = a.threads[ti];
      mf::set_num_threads(nt);
      // Ours at nt threads must equal ours at one thread bit for bit.
      our_gemm(c, o, theirs.data());
      if (std::memcmp(theirs.data(), ours.data(), ours.size() * sizeof(float)) != 0) {
        std::fprintf(stderr, "moreflow-bench gemm: mf::gemm at %d threads differs from 1 thread on %s\n", nt,
                     c.name().c_str());
        rc = 1;
      }
      print_result(a.json, c, "moreflow", nt, time_case(a.repeats, min_sample_ms, [&] { our_gemm(c, o, theirs.data()); }),
                   peaks[ti]);
      Eigen::setNbThreads(nt);
      std::fill(theirs.begin(), theirs.end(), 0.0f);
      C.noalias() = A * B;
      if (!validate("eigen", c, theirs, ours)) {
        rc = 1;
        continue;
      }
      print_result(a.json, c, "eigen", nt, time_case(a.repeats, min_sample_ms, [&] { C.noalias() = A * B; }), peaks[ti]);
    }
  }
  mf::set_num_threads(saved_threads);
#ifdef MF_HAVE_OPENBLAS
  if (spawn_openblas_child(a, case_list, peaks, min_sample_ms) != 0) rc = 1;
#else
  if (a.json) std::printf("{\"suite\":\"gemm\",\"meta\":\"openblas\",\"skipped\":\"built without MF_HAVE_OPENBLAS\"}\n");
  else std::printf("# openblas peer skipped: moreflow-bench was built without MF_HAVE_OPENBLAS\n");
#endif
  return rc;
}

}  // namespace

MF_REGISTER_SUITE("gemm", "SGEMM: mf::gemm vs Eigen and OpenBLAS (native kernel, child process)", run_gemm_suite);
