// `moreflow-bench hungarian`: the exact assignment solver (coupling/lsap.h) and the whole
// coupling step (coupling/couple.h).
//
//   moreflow-bench hungarian [--json] [--repeats N] [--sizes 256,512,1024] [--no-warm-start]
//     times our solver on uniform random costs in [0, 1) and on squared-Euclidean costs of
//     random normal 6-D and 12-D features (cases uniform-N, sqeuclid6-N, sqeuclid12-N), a fresh
//     instance per repeat from a fixed seed (one untimed warm-up instance first), each result
//     checked against its optimality certificate before its time counts; then the coupling
//     step, features of both batches -> cost matrix -> assignment: couple-ot-256 and
//     couple-nn-512 (12-D features, squared Euclidean), at each --threads count.
//   moreflow-bench hungarian --serve
//     the peer protocol of bench/hungarian_scipy.py: reads instances from stdin (int64 n,
//     int64 m, then n*m float32, row-major; n = 0 ends), solves each, checks its certificate
//     and answers one JSON line {"ms": solve wall time, "cpu_ms": solve thread CPU time,
//     "cost": total, "ok": certificate holds}.
#include <algorithm>
#include <chrono>
#include <cstdio>
#include <cstring>
#include <ctime>
#include <string>
#include <vector>

#include "bench/suite_registry.h"
#include "core/kernels/isa.h"
#include "core/parallel.h"
#include "core/rng.h"
#include "coupling/couple.h"
#include "coupling/lsap.h"

namespace {

using Clock = std::chrono::steady_clock;

double ms_since(Clock::time_point t0) {
  return std::chrono::duration<double, std::milli>(Clock::now() - t0).count();
}

// CPU time of the calling thread in ms (unaffected by other processes taking the core).
double thread_cpu_ms() {
  timespec ts;
  clock_gettime(CLOCK_THREAD_CPUTIME_ID, &ts);
  return 1e3 * static_cast<double>(ts.tv_sec) + 1e-6 * static_cast<double>(ts.tv_nsec);
}

double median(std::vector<double> v) {
  std::sort(v.begin(), v.end());
  const size_t h = v.size() / 2;
  return v.size() % 2 ? v[h] : 0.5 * (v[h - 1] + v[h]);
}

std::vector<int> parse_list(const std::string& s) {
  std::vector<int> out;
  size_t pos = 0;
  while (pos < s.size()) {
    size_t comma = s.find(',', pos);
    if (comma == std::string::npos) comma = s.size();
    out.push_back(std::stoi(s.substr(pos, comma - pos)));
    pos = comma + 1;
  }
  return out;
}

// Random normal features [k, d].
std::vector<float> normal_features(mf::Rng& rng, int64_t k, int64_t d) {
  std::vector<float> f(static_cast<size_t>(k * d));
  for (float& x : f) x = static_cast<float>(rng.normal());
  return f;
}

// One instance of a case: "uniform" (costs in [0, 1), 24 random bits) or "sqeuclid<d>".
std::vector<float> make_instance(const std::string& kind, int64_t n, uint64_t seed) {
  mf::Rng rng(seed);
  std::vector<float> cost(static_cast<size_t>(n * n));
  if (kind == "uniform") {
    for (float& c : cost) c = rng.uniform();
  } else {
    const int64_t d = std::stoi(kind.substr(8));
    const std::vector<float> a = normal_features(rng, n, d), b = normal_features(rng, n, d);
    mf::sqeuclidean_cost(a.data(), n, b.data(), n, d, cost.data());
  }
  return cost;
}

int serve() {
  for (;;) {
    int64_t dims[2];
    if (std::fread(dims, sizeof(int64_t), 2, stdin) != 2 || dims[0] <= 0) return 0;
    const int64_t n = dims[0], m = dims[1];
    std::vector<float> cost(static_cast<size_t>(n * m));
    if (std::fread(cost.data(), sizeof(float), cost.size(), stdin) != cost.size()) {
      std::fprintf(stderr, "moreflow-bench hungarian --serve: truncated instance [%lld, %lld]\n",
                   static_cast<long long>(n), static_cast<long long>(m));
      return 1;
    }
    const double cpu0 = thread_cpu_ms();
    const auto t0 = Clock::now();
    const mf::LsapResult r = mf::linear_sum_assignment(cost.data(), n, m);
    const double ms = ms_since(t0), cpu_ms = thread_cpu_ms() - cpu0;
    const bool ok = mf::check_lsap_certificate(cost.data(), n, m, r).ok(1e-9);
    std::printf("{\"ms\":%.6f,\"cpu_ms\":%.6f,\"cost\":%.17g,\"ok\":%s}\n", ms, cpu_ms, r.total_cost,
                ok ? "true" : "false");
    std::fflush(stdout);
  }
}

int run_hungarian(const mf::bench::Args& args) {
  for (const std::string& a : args.rest)
    if (a == "--serve") return serve();
  bool warm_start = true;
  for (const std::string& a : args.rest)
    if (a == "--no-warm-start") warm_start = false;
  const std::vector<int> sizes = parse_list(args.get("--sizes", "256,512,1024"));
  const int repeats = std::max(1, args.repeats);
  mf::LsapOptions options;
  options.warm_start = warm_start;
  mf::set_num_threads(1);
  if (!args.json)
    std::printf("hungarian: exact LSAP, %s kernels, warm start %s, %d repeats (median ms)\n",
                mf::isa_name(mf::active_isa()), warm_start ? "on" : "off", repeats);
  int failures = 0;
  const char* kinds[] = {"uniform", "sqeuclid6", "sqeuclid12"};
  for (const char* kind : kinds) {
    for (const int n : sizes) {
      std::vector<double> ms, cpu;
      double steps = 0, scans = 0;
      for (int rep = 0; rep <= repeats; ++rep) {  // rep 0: warm-up
        const uint64_t seed = 0x5EED0000ull + 1000ull * n + static_cast<uint64_t>(rep) + (kind[0] == 'u' ? 0 : 7777ull * kind[8]);
        const std::vector<float> cost = make_instance(kind, n, seed);
        const double cpu0 = thread_cpu_ms();
        const auto t0 = Clock::now();
        const mf::LsapResult r = mf::linear_sum_assignment(cost.data(), n, n, options);
        const double t = ms_since(t0), t_cpu = thread_cpu_ms() - cpu0;
        const mf::LsapCertificate cert = mf::check_lsap_certificate(cost.data(), n, n, r);
        if (!cert.ok(1e-9)) {
          std::fprintf(stderr, "hungarian %s-%d: certificate fails (%s, dual infeasibility %g)\n", kind, n,
                       cert.problem.c_str(), cert.dual_infeasibility);
          ++failures;
        }
        if (rep == 0) continue;
        ms.push_back(t);
        cpu.push_back(t_cpu);
        steps += static_cast<double>(r.path_steps) / repeats;
        scans += static_cast<double>(r.warm_start_scans) / repeats;
      }
      const double med = median(ms);
      const std::string name = std::string(kind) + "-" + std::to_string(n);
      if (args.json)
        std::printf("{\"suite\":\"hungarian\",\"case\":\"%s\",\"ours_ms\":%.4f,\"ours_cpu_ms\":%.4f,\"min_ms\":%.4f,"
                    "\"max_ms\":%.4f,\"repeats\":%d,\"warm_start\":%s,\"path_steps\":%.0f,\"warm_start_scans\":%.0f,"
                    "\"isa\":\"%s\"}\n",
                    name.c_str(), med, median(cpu), *std::min_element(ms.begin(), ms.end()),
                    *std::max_element(ms.begin(), ms.end()), repeats, warm_start ? "true" : "false", steps,
                    scans, mf::isa_name(mf::active_isa()));
      else
        std::printf("  %-16s %9.3f ms  (cpu %.3f ms; path steps %.0f, warm-start scans %.0f)\n", name.c_str(), med,
                    median(cpu), steps, scans);
      std::fflush(stdout);
    }
  }
  // The coupling step: features -> cost -> assignment / nearest neighbours.
  struct CoupleCase {
    const char* name;
    mf::CouplingMethod method;
    int64_t k;
  };
  const CoupleCase couple_cases[] = {{"couple-ot-256", mf::CouplingMethod::OptimalTransport, 256},
                                     {"couple-nn-512", mf::CouplingMethod::NearestNeighbour, 512}};
  constexpr int64_t d = 12;
  for (const CoupleCase& cc : couple_cases) {
    for (const int threads : args.threads) {
      mf::set_num_threads(threads);
      std::vector<double> ms;
      for (int rep = 0; rep <= repeats; ++rep) {
        mf::Rng rng(0xC0FFEEull + static_cast<uint64_t>(rep));
        const std::vector<float> src = normal_features(rng, cc.k, d), tgt = normal_features(rng, cc.k, d);
        const auto t0 = Clock::now();
        const std::vector<int32_t> pi = mf::couple(src.data(), cc.k, tgt.data(), cc.k, d, cc.method);
        const double t = ms_since(t0);
        if (static_cast<int64_t>(pi.size()) != cc.k) ++failures;
        if (rep > 0) ms.push_back(t);
      }
      if (args.json)
        std::printf("{\"suite\":\"hungarian\",\"case\":\"%s\",\"ours_ms\":%.4f,\"d\":%lld,\"threads\":%d,\"isa\":\"%s\"}\n",
                    cc.name, median(ms), static_cast<long long>(d), threads, mf::isa_name(mf::active_isa()));
      else
        std::printf("  %-16s %9.3f ms   (d = %lld, %d thread%s)\n", cc.name, median(ms), static_cast<long long>(d),
                    threads, threads == 1 ? "" : "s");
    }
  }
  return failures ? 1 : 0;
}

}  // namespace

MF_REGISTER_SUITE("hungarian", "exact assignment solver and the coupling step (--serve: scipy peer protocol)",
                  run_hungarian);
