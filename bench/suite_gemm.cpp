// `moreflow-bench gemm`: SGEMM throughput of mf::gemm against Eigen and OpenBLAS.
//
//   moreflow-bench gemm [--json] [--repeats N] [--threads 1,2] [--cases MxNxK,...] [--min-sample-ms T]
//
// Cases are named MxNxK: C[M, N] = A[M, K] B[K, N], all row-major, no transposes, alpha 1,
// beta 0. Default cases: 256x256x256, 512x512x512, 1024x1024x1024 and the workload shapes
// 2048x512x1536 (M=2048, N=512, K=1536) and 4096x2048x512 (M=4096, N=2048, K=512).
// Per case and thread count the three implementations are timed INTERLEAVED: one untimed
// warm-up each (it also sizes the batch so a sample lasts >= --min-sample-ms, default 20), then
// --repeats rounds (default 7, at least 5), each round one sample of every implementation in a
// rotating order. On a shared, loaded machine this keeps the ratios fair: every
// implementation sees the same load. A sample reports wall ms per call and process CPU ms per
// call (all threads; spinning threads count). GFLOP/s = 2 M N K / median wall time; peak_pct
// relates it to the FP32 FMA peak measured first at the same thread count (fma_peak_probe,
// active ISA, 12 register accumulators per thread, rated by thread CPU time so the load does
// not lower the ceiling).
//
// Peers (each validated against mf::gemm's result before it is timed):
//   eigen     Eigen::Map of the row-major buffers, C.noalias() = A * B, Eigen::setNbThreads.
//             Compiled with this file's flags (the project builds without -march, so Eigen's
//             kernels here are its SSE2 baseline).
//   openblas  cblas_sgemm in a child process (this program re-executed with --openblas-child,
//             talking over pipes: "case M N K", "warm NT", "sample NT BATCH", "quit") whose
//             environment lacks OPENBLAS_CORETYPE / OPENBLAS_L2_SIZE (they force slower Haswell
//             kernels and are read when the library loads), so it runs its native kernel; the
//             child reports openblas_get_corename() and openblas_get_config() and calls
//             openblas_set_num_threads. Keeping OpenBLAS's pthread pool out of this process
//             also keeps it from spinning while our OpenMP pool is timed. Skipped (with a
//             message) when moreflow-bench was built without MF_HAVE_OPENBLAS.
// bf16 (Precision::Bf16: bf16 operands, fp32 accumulation, core/kernels/bf16_gemm.cpp) is timed in
// the same rounds as a fourth implementation "moreflow-bf16" where bf16_gemm_available(): validated
// first against the fp32 result within bf16's rounding bound ((2^-7 + 2^-16) sum_k |a b| per
// element) and at every thread count bit for bit against its own 1-thread result; its peak_pct
// relates to the bf16 dot-product peak (bf16_dot_peak_probe: vdpbf16ps, 4 flops per fp32 lane).
// A "bf16_speedup" meta line gives its median GFLOP/s over fp32's, same run.
// With --json every line is one JSON object: result lines
//   {"suite":"gemm","case":"512x512x512","impl":"moreflow","threads":2,"median_ms":..,"min_ms":..,
//    "max_ms":..,"gflops":..,"peak_pct":..,"cpu_ms":..}
// "ratio" lines per case and thread count (moreflow's median GFLOP/s over each peer's, same
// interleaved run), and "meta" lines (the case convention and blocking, the FMA peak per thread
// count, OpenBLAS's core, the load average before and after and OMP_WAIT_POLICY).
#include <spawn.h>
#include <sys/wait.h>
#include <time.h>
#include <unistd.h>

#include <Eigen/Core>
#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <functional>
#include <string>
#include <utility>
#include <vector>

#include <omp.h>

#include "bench/phases.h"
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

using mf::bench::measure_fma_peak;
using mf::bench::median_of;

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

// Process CPU time in ms (all threads).
double process_cpu_ms() {
  timespec ts;
  clock_gettime(CLOCK_PROCESS_CPUTIME_ID, &ts);
  return 1e3 * static_cast<double>(ts.tv_sec) + 1e-6 * static_cast<double>(ts.tv_nsec);
}

// The 1-minute load average from /proc/loadavg (-1 when unreadable).
double load_average() {
  double l = -1;
  if (FILE* f = std::fopen("/proc/loadavg", "r")) {
    if (std::fscanf(f, "%lf", &l) != 1) l = -1;
    std::fclose(f);
  }
  return l;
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
// Returns an empty string when close, else what differs.
std::string compare(const char* impl, const GemmCase& c, const std::vector<float>& got, const std::vector<float>& ours) {
  const double atol = 1e-5 * static_cast<double>(c.K), rtol = 1e-4;
  double worst = 0;
  int64_t worst_i = -1;
  for (size_t i = 0; i < ours.size(); ++i) {
    const double d = std::fabs(static_cast<double>(got[i]) - ours[i]);
    const double excess = d - (atol + rtol * std::fabs(static_cast<double>(ours[i])));
    if (!(excess <= worst)) worst = excess, worst_i = static_cast<int64_t>(i);
  }
  if (worst_i < 0) return "";
  char buf[256];
  std::snprintf(buf, sizeof buf, "%s result differs from mf::gemm on %s at %lld: %g vs %g", impl, c.name().c_str(),
                static_cast<long long>(worst_i), got[worst_i], ours[worst_i]);
  return buf;
}

void our_gemm(const GemmCase& c, const Operands& o, float* C) {
  mf::gemm(false, false, c.M, c.N, c.K, 1.0f, o.A.data(), c.K, o.B.data(), c.N, 0.0f, C, c.N);
}

void our_gemm_bf16(const GemmCase& c, const Operands& o, float* C) {
  mf::gemm(false, false, c.M, c.N, c.K, 1.0f, o.A.data(), c.K, o.B.data(), c.N, 0.0f, C, c.N, mf::Precision::Bf16);
}

// The bf16 result against the fp32 one: |bf16 - fp32| <= (2^-7 + 2^-16) S + 1e-5 K with
// S = |A| |B| (bf16 keeps 8 significant bits: 2^-8 per operand, 2^-7 + 2^-16 per product; the
// last term covers both results' fp32 summation). "" when within, else what differs.
std::string compare_bf16(const GemmCase& c, const Operands& o, const std::vector<float>& bf16,
                         const std::vector<float>& fp32) {
  std::vector<float> absA(o.A.size()), absB(o.B.size()), S(fp32.size());
  for (size_t i = 0; i < absA.size(); ++i) absA[i] = std::fabs(o.A[i]);
  for (size_t i = 0; i < absB.size(); ++i) absB[i] = std::fabs(o.B[i]);
  mf::gemm(false, false, c.M, c.N, c.K, 1.0f, absA.data(), c.K, absB.data(), c.N, 0.0f, S.data(), c.N);
  for (size_t i = 0; i < fp32.size(); ++i) {
    const double d = std::fabs(static_cast<double>(bf16[i]) - fp32[i]);
    if (!(d <= (1.0 / 128 + 1.0 / 65536) * S[i] + 1e-5 * static_cast<double>(c.K))) {
      char buf[256];
      std::snprintf(buf, sizeof buf, "bf16 result on %s at %zu: %g vs fp32 %g (S %g)", c.name().c_str(), i, bf16[i],
                    fp32[i], S[i]);
      return buf;
    }
  }
  return "";
}

struct Sample {
  double wall_ms, cpu_ms;  // per call
};

// `batch` calls of f; wall and process CPU time per call.
template <class F>
Sample sample_batch(int batch, F&& f) {
  const double c0 = process_cpu_ms();
  const auto t0 = Clock::now();
  for (int b = 0; b < batch; ++b) f();
  const double wall = std::chrono::duration<double, std::milli>(Clock::now() - t0).count();
  return {wall / batch, (process_cpu_ms() - c0) / batch};
}

int batch_for(double once_ms, double min_sample_ms) {
  return std::max(1, static_cast<int>(std::ceil(min_sample_ms / std::max(once_ms, 1e-3))));
}

// ---- the OpenBLAS peer: a child process on pipes ----

#ifdef MF_HAVE_OPENBLAS
// The child's command loop (stdin -> stdout, one line each way).
int run_openblas_child() {
  char line[256];
  std::vector<float> ours, theirs;
  GemmCase c{0, 0, 0};
  Operands* o = nullptr;
  auto call = [&] {
    cblas_sgemm(CblasRowMajor, CblasNoTrans, CblasNoTrans, static_cast<int>(c.M), static_cast<int>(c.N),
                static_cast<int>(c.K), 1.0f, o->A.data(), static_cast<int>(c.K), o->B.data(), static_cast<int>(c.N),
                0.0f, theirs.data(), static_cast<int>(c.N));
  };
  std::printf("%s|%s\n", openblas_get_corename(), openblas_get_config());
  std::fflush(stdout);
  mf::set_num_threads(1);  // our reference result, on the calling thread only
  while (std::fgets(line, sizeof line, stdin)) {
    long long m, n, k;
    int nt, batch;
    if (std::sscanf(line, "case %lld %lld %lld", &m, &n, &k) == 3) {
      delete o;
      c = {m, n, k};
      o = new Operands(c);
      ours.assign(static_cast<size_t>(m * n), 0.0f);
      theirs.assign(ours.size(), 0.0f);
      our_gemm(c, *o, ours.data());
      openblas_set_num_threads(1);
      call();
      const std::string err = compare("openblas", c, theirs, ours);
      std::printf("%s\n", err.empty() ? "ok" : ("fail " + err).c_str());
    } else if (o && std::sscanf(line, "warm %d", &nt) == 1) {
      openblas_set_num_threads(nt);
      std::printf("%.6f\n", sample_batch(1, call).wall_ms);
    } else if (o && std::sscanf(line, "sample %d %d", &nt, &batch) == 2) {
      openblas_set_num_threads(nt);
      const Sample smp = sample_batch(batch, call);
      std::printf("%.6f %.6f\n", smp.wall_ms, smp.cpu_ms);
    } else {
      break;  // "quit" or anything unknown
    }
    std::fflush(stdout);
  }
  delete o;
  return 0;
}
#endif

// The parent's handle on the child: spawn without the two OPENBLAS_* overrides, then
// one request line, one reply line.
class OpenblasPeer {
 public:
  bool start() {
#ifdef MF_HAVE_OPENBLAS
    int to_child[2], from_child[2];
    if (pipe(to_child) != 0 || pipe(from_child) != 0) return false;
    posix_spawn_file_actions_t fa;
    posix_spawn_file_actions_init(&fa);
    posix_spawn_file_actions_adddup2(&fa, to_child[0], 0);
    posix_spawn_file_actions_adddup2(&fa, from_child[1], 1);
    posix_spawn_file_actions_addclose(&fa, to_child[1]);
    posix_spawn_file_actions_addclose(&fa, from_child[0]);
    std::vector<std::string> args = {"moreflow-bench", "gemm", "--openblas-child"};
    std::vector<char*> argv;
    for (auto& a : args) argv.push_back(a.data());
    argv.push_back(nullptr);
    std::vector<char*> envp;
    for (char** e = environ; *e; ++e)
      if (std::strncmp(*e, "OPENBLAS_CORETYPE=", 18) != 0 && std::strncmp(*e, "OPENBLAS_L2_SIZE=", 17) != 0)
        envp.push_back(*e);
    envp.push_back(nullptr);
    std::fflush(stdout);
    const int rc = posix_spawn(&pid_, "/proc/self/exe", &fa, nullptr, argv.data(), envp.data());
    posix_spawn_file_actions_destroy(&fa);
    close(to_child[0]);
    close(from_child[1]);
    if (rc != 0) {
      close(to_child[1]);
      close(from_child[0]);
      pid_ = -1;
      return false;
    }
    to_ = fdopen(to_child[1], "w");
    from_ = fdopen(from_child[0], "r");
    const std::string hello = reply();
    const size_t bar = hello.find('|');
    if (bar == std::string::npos) return false;
    corename_ = hello.substr(0, bar);
    config_ = hello.substr(bar + 1);
    return true;
#else
    return false;
#endif
  }
  std::string request(const std::string& line) {
    if (!to_) return "";
    std::fprintf(to_, "%s\n", line.c_str());
    std::fflush(to_);
    return reply();
  }
  void stop() {
    if (to_) {
      std::fprintf(to_, "quit\n");
      std::fclose(to_);
      to_ = nullptr;
    }
    if (from_) std::fclose(from_), from_ = nullptr;
    if (pid_ > 0) {
      int status = 0;
      waitpid(pid_, &status, 0);
      pid_ = -1;
    }
  }
  ~OpenblasPeer() { stop(); }
  const std::string& corename() const { return corename_; }
  const std::string& config() const { return config_; }

 private:
  std::string reply() {
    char buf[512];
    if (!from_ || !std::fgets(buf, sizeof buf, from_)) return "";
    std::string s(buf);
    while (!s.empty() && (s.back() == '\n' || s.back() == '\r')) s.pop_back();
    return s;
  }
  pid_t pid_ = -1;
  FILE* to_ = nullptr;
  FILE* from_ = nullptr;
  std::string corename_, config_;
};

// One implementation in the interleaved loop: warm-up returns ms of one call, sample(batch).
struct Impl {
  Impl(const char* n, std::function<double()> w, std::function<Sample(int)> s)
      : name(n), warm(std::move(w)), sample(std::move(s)) {}
  const char* name;
  std::function<double()> warm;
  std::function<Sample(int)> sample;
  int batch = 1;
  std::vector<double> wall, cpu;
  bool ok = true;
};

void print_result(bool json, const GemmCase& c, const Impl& im, int threads, double peak_gflops) {
  const double med = median_of(im.wall);
  const double mn = *std::min_element(im.wall.begin(), im.wall.end());
  const double mx = *std::max_element(im.wall.begin(), im.wall.end());
  const double gflops = c.flops() / (med * 1e6);
  const double pct = peak_gflops > 0 ? 100.0 * gflops / peak_gflops : 0.0;
  const double cpu = median_of(im.cpu);
  if (json)
    std::printf("{\"suite\":\"gemm\",\"case\":\"%s\",\"impl\":\"%s\",\"threads\":%d,\"median_ms\":%.4f,"
                "\"min_ms\":%.4f,\"max_ms\":%.4f,\"gflops\":%.1f,\"peak_pct\":%.1f,\"cpu_ms\":%.4f}\n",
                c.name().c_str(), im.name, threads, med, mn, mx, gflops, pct, cpu);
  else
    std::printf("%-16s %-9s %7d %10.3f %10.3f %10.3f %9.1f %7.1f %10.3f\n", c.name().c_str(), im.name, threads, med,
                mn, mx, gflops, pct, cpu);
}

int run_gemm_suite(const mf::bench::Args& a) {
  if (std::find(a.rest.begin(), a.rest.end(), "--openblas-child") != a.rest.end()) {
#ifdef MF_HAVE_OPENBLAS
    return run_openblas_child();
#else
    return 1;
#endif
  }
  const std::string case_list = a.get("--cases", "256x256x256,512x512x512,1024x1024x1024,2048x512x1536,4096x2048x512");
  const std::vector<GemmCase> cases = parse_cases(case_list);
  const double min_sample_ms = std::stod(a.get("--min-sample-ms", "20"));
  if (a.repeats < 5) {
    std::fprintf(stderr, "moreflow-bench gemm: --repeats must be >= 5\n");
    return 2;
  }

  const mf::GemmBlocking blk = mf::gemm_blocking();
  const char* isa = mf::isa_name(mf::active_isa());
  if (a.json)
    std::printf("{\"suite\":\"gemm\",\"meta\":\"convention\",\"case\":\"MxNxK\",\"op\":\"C[M,N] = A[M,K] B[K,N], "
                "row-major, alpha 1, beta 0\",\"isa\":\"%s\",\"mr\":%lld,\"nr\":%lld,\"mc\":%lld,\"kc\":%lld,"
                "\"nc\":%lld,\"timing\":\"interleaved rounds\",\"repeats\":%d}\n",
                isa, (long long)blk.mr, (long long)blk.nr, (long long)blk.mc, (long long)blk.kc, (long long)blk.nc,
                a.repeats);
  else
    std::printf("# case MxNxK: C[M,N] = A[M,K] B[K,N], row-major; mf::gemm isa %s, tile %lldx%lld, mc %lld kc %lld "
                "nc %lld; %d interleaved rounds\n",
                isa, (long long)blk.mr, (long long)blk.nr, (long long)blk.mc, (long long)blk.kc, (long long)blk.nc,
                a.repeats);
  const double load_before = load_average();
  // OMP_WAIT_POLICY decides how our (and Eigen's) idle OpenMP threads wait: libgomp's default
  // spins first, which on an oversubscribed machine burns the time slice the other thread
  // needs; PASSIVE sleeps at once (docs/bench-gemm.md has runs with both).
  const char* wait_policy = std::getenv("OMP_WAIT_POLICY");
  if (!wait_policy || !*wait_policy) wait_policy = "unset (libgomp default: spin, then sleep)";
  if (a.json)
    std::printf("{\"suite\":\"gemm\",\"meta\":\"load\",\"when\":\"start\",\"loadavg1\":%.2f,"
                "\"omp_wait_policy\":\"%s\"}\n",
                load_before, wait_policy);
  else std::printf("# load average (1 min) at start: %.2f; OMP_WAIT_POLICY %s\n", load_before, wait_policy);

  OpenblasPeer blas;
  const bool have_blas = blas.start();
  if (a.json) {
    if (have_blas)
      std::printf("{\"suite\":\"gemm\",\"meta\":\"openblas\",\"corename\":\"%s\",\"config\":\"%s\"}\n",
                  blas.corename().c_str(), blas.config().c_str());
    else
      std::printf("{\"suite\":\"gemm\",\"meta\":\"openblas\",\"skipped\":\"%s\"}\n",
#ifdef MF_HAVE_OPENBLAS
                  "the child process did not start"
#else
                  "built without MF_HAVE_OPENBLAS"
#endif
      );
  } else {
    if (have_blas) std::printf("# OpenBLAS core %s, config: %s\n", blas.corename().c_str(), blas.config().c_str());
    else std::printf("# openblas peer skipped\n");
  }

  std::vector<double> peaks, bf16_peaks;
  const bool have_bf16 = mf::bf16_gemm_available();
  for (int nt : a.threads) {
    peaks.push_back(measure_fma_peak(nt));
    if (a.json)
      std::printf("{\"suite\":\"gemm\",\"meta\":\"fma_peak\",\"isa\":\"%s\",\"threads\":%d,\"gflops\":%.1f}\n", isa, nt,
                  peaks.back());
    else
      std::printf("# FP32 FMA peak (%s, %d threads): %.1f GFLOP/s\n", isa, nt, peaks.back());
    bf16_peaks.push_back(have_bf16 ? measure_fma_peak(nt, mf::bf16_dot_peak_probe) : 0.0);
    if (!have_bf16) continue;
    if (a.json)
      std::printf("{\"suite\":\"gemm\",\"meta\":\"bf16_dot_peak\",\"threads\":%d,\"gflops\":%.1f}\n", nt,
                  bf16_peaks.back());
    else
      std::printf("# bf16 vdpbf16ps peak (%d threads): %.1f GFLOP/s\n", nt, bf16_peaks.back());
  }
  if (!have_bf16) {
    if (a.json) std::printf("{\"suite\":\"gemm\",\"meta\":\"bf16\",\"skipped\":\"no AVX512_BF16 (or kernel set below avx512)\"}\n");
    else std::printf("# bf16 skipped: no AVX512_BF16 (or kernel set below avx512)\n");
  }
  if (!a.json)
    std::printf("%-16s %-9s %7s %10s %10s %10s %9s %7s %10s\n", "case", "impl", "threads", "median_ms", "min_ms",
                "max_ms", "GFLOP/s", "%peak", "cpu_ms");
  std::fflush(stdout);

  const int saved_threads = mf::num_threads();
  int rc = 0;
  for (const GemmCase& c : cases) {
    const Operands o(c);
    std::vector<float> ours(static_cast<size_t>(c.M * c.N)), mine(ours.size()), theirs(ours.size());
    std::vector<float> ours_bf16, mine_bf16;
    mf::set_num_threads(1);
    our_gemm(c, o, ours.data());
    bool bf16_ok = have_bf16;
    if (have_bf16) {
      ours_bf16.resize(ours.size());
      mine_bf16.resize(ours.size());
      our_gemm_bf16(c, o, ours_bf16.data());
      const std::string err = compare_bf16(c, o, ours_bf16, ours);
      if (!err.empty()) {
        std::fprintf(stderr, "moreflow-bench gemm: %s\n", err.c_str());
        bf16_ok = false;
        rc = 1;
      }
    }
    using RowMajor = Eigen::Matrix<float, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor>;
    Eigen::Map<const RowMajor> A(o.A.data(), c.M, c.K), B(o.B.data(), c.K, c.N);
    Eigen::Map<RowMajor> C(theirs.data(), c.M, c.N);
    bool blas_ok = have_blas;
    if (have_blas) {
      const std::string r = blas.request("case " + std::to_string(c.M) + " " + std::to_string(c.N) + " " +
                                         std::to_string(c.K));
      if (r != "ok") {
        std::fprintf(stderr, "moreflow-bench gemm: openblas peer: %s\n", r.empty() ? "no reply" : r.c_str());
        blas_ok = false;
        rc = 1;
      }
    }
    for (size_t ti = 0; ti < a.threads.size(); ++ti) {
      const int nt = a.threads[ti];
      mf::set_num_threads(nt);
      Eigen::setNbThreads(nt);
      // Ours at nt threads must equal ours at one thread bit for bit; Eigen must agree.
      our_gemm(c, o, mine.data());
      if (std::memcmp(mine.data(), ours.data(), ours.size() * sizeof(float)) != 0) {
        std::fprintf(stderr, "moreflow-bench gemm: mf::gemm at %d threads differs from 1 thread on %s\n", nt,
                     c.name().c_str());
        rc = 1;
      }
      if (bf16_ok) {
        our_gemm_bf16(c, o, mine_bf16.data());
        if (std::memcmp(mine_bf16.data(), ours_bf16.data(), ours.size() * sizeof(float)) != 0) {
          std::fprintf(stderr, "moreflow-bench gemm: bf16 gemm at %d threads differs from 1 thread on %s\n", nt,
                       c.name().c_str());
          rc = 1;
        }
      }
      std::fill(theirs.begin(), theirs.end(), 0.0f);
      C.noalias() = A * B;
      const std::string eigen_err = compare("eigen", c, theirs, ours);
      if (!eigen_err.empty()) {
        std::fprintf(stderr, "moreflow-bench gemm: %s\n", eigen_err.c_str());
        rc = 1;
      }
      std::vector<Impl> impls;
      impls.emplace_back("moreflow", [&] { return sample_batch(1, [&] { our_gemm(c, o, mine.data()); }).wall_ms; },
                       [&](int b) { return sample_batch(b, [&] { our_gemm(c, o, mine.data()); }); });
      if (bf16_ok)
        impls.emplace_back("moreflow-bf16",
                           [&] { return sample_batch(1, [&] { our_gemm_bf16(c, o, mine_bf16.data()); }).wall_ms; },
                           [&](int b) { return sample_batch(b, [&] { our_gemm_bf16(c, o, mine_bf16.data()); }); });
      if (eigen_err.empty())
        impls.emplace_back("eigen", [&] { return sample_batch(1, [&] { C.noalias() = A * B; }).wall_ms; },
                         [&](int b) { return sample_batch(b, [&] { C.noalias() = A * B; }); });
      if (blas_ok)
        impls.emplace_back("openblas",
                         [&] { return std::atof(blas.request("warm " + std::to_string(nt)).c_str()); },
                         [&](int b) {
                           Sample s{-1, -1};
                           const std::string r = blas.request("sample " + std::to_string(nt) + " " + std::to_string(b));
                           if (std::sscanf(r.c_str(), "%lf %lf", &s.wall_ms, &s.cpu_ms) != 2) s = {-1, -1};
                           return s;
                         });
      for (Impl& im : impls) im.batch = batch_for(im.warm(), min_sample_ms);
      for (int r = 0; r < a.repeats; ++r)
        for (size_t j = 0; j < impls.size(); ++j) {
          Impl& im = impls[(j + static_cast<size_t>(r)) % impls.size()];  // rotating order
          const Sample s = im.sample(im.batch);
          if (s.wall_ms < 0) im.ok = false;
          im.wall.push_back(s.wall_ms);
          im.cpu.push_back(s.cpu_ms);
        }
      double ours_gflops = 0;
      for (const Impl& im : impls) {
        if (!im.ok) {
          std::fprintf(stderr, "moreflow-bench gemm: %s lost its samples on %s\n", im.name, c.name().c_str());
          rc = 1;
          continue;
        }
        const bool is_bf16 = im.name == std::string("moreflow-bf16");
        print_result(a.json, c, im, nt, is_bf16 ? bf16_peaks[ti] : peaks[ti]);
        if (im.name == std::string("moreflow")) ours_gflops = c.flops() / (median_of(im.wall) * 1e6);
      }
      for (const Impl& im : impls) {
        if (!im.ok || im.name != std::string("moreflow-bf16")) continue;
        const double speedup = c.flops() / (median_of(im.wall) * 1e6) / ours_gflops;
        if (a.json)
          std::printf("{\"suite\":\"gemm\",\"meta\":\"bf16_speedup\",\"case\":\"%s\",\"threads\":%d,\"ratio\":%.3f}\n",
                      c.name().c_str(), nt, speedup);
        else
          std::printf("%-16s bf16 / fp32 (same rounds), %d threads: %.2fx\n", c.name().c_str(), nt, speedup);
      }
      for (const Impl& im : impls) {
        if (!im.ok || im.name == std::string("moreflow") || im.name == std::string("moreflow-bf16")) continue;
        const double ratio = ours_gflops / (c.flops() / (median_of(im.wall) * 1e6));
        if (a.json)
          std::printf("{\"suite\":\"gemm\",\"meta\":\"ratio\",\"case\":\"%s\",\"threads\":%d,\"moreflow_over\":\"%s\","
                      "\"ratio\":%.3f}\n",
                      c.name().c_str(), nt, im.name, ratio);
        else
          std::printf("# %s, %d threads: moreflow / %s = %.3f\n", c.name().c_str(), nt, im.name, ratio);
      }
      std::fflush(stdout);
    }
  }
  mf::set_num_threads(saved_threads);
  blas.stop();
  const double load_after = load_average();
  if (a.json) std::printf("{\"suite\":\"gemm\",\"meta\":\"load\",\"when\":\"end\",\"loadavg1\":%.2f}\n", load_after);
  else std::printf("# load average (1 min) at end: %.2f\n", load_after);
  return rc;
}

}  // namespace

MF_REGISTER_SUITE("gemm", "SGEMM: mf::gemm vs Eigen and OpenBLAS (native kernel, child process), interleaved", run_gemm_suite);
