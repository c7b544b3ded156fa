// The embeddable inference library (infer/moreflow.h).
//   embed [--configs cpu,paper] [--windows N] [--rss-retargets N] [--lib PATH]: per config (random weights of the
//     config's shapes, human -> small-humanoid, exported to a temporary .mfm: latency does not
//     depend on the weights), one JSON line each for
//       - the library on disk (libmoreflow_infer.so and the bundled static archive, next to this
//         binary's build tree unless --lib), the model file and the arena size;
//       - resident memory (VmRSS, /proc/self/statm) after mf_retargeter_open and its growth over
//         --rss-retargets (1,000) window retargets (must be 0);
//       - window latency (median / min of --windows calls, wall and thread CPU) of
//         mf_retarget_window at 1 and 2 threads, for the null condition (one posterior per step)
//         and root-vel with guidance 2 (two), and the graph path flow::retarget_windows on the
//         same run at 1 thread (what `moreflow-bench retarget` times).
// Results are validated first: the library's codes must equal the graph path's on the window.
#include <sys/stat.h>
#include <time.h>
#include <unistd.h>

#include <algorithm>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <sstream>
#include <string>
#include <vector>

#include "bench/suite_registry.h"
#include "bench/timing.h"
#include "core/autograd.h"
#include "core/parallel.h"
#include "flow/config.h"
#include "flow/retarget.h"
#include "infer/export_flow.h"
#include "infer/moreflow.h"
#include "kinematics/character/conditions.h"
#include "vq/config.h"

namespace {

using namespace mf;

int64_t rss_kb() {
  std::ifstream f("/proc/self/statm");
  int64_t size = 0, resident = 0;
  f >> size >> resident;
  return resident * (sysconf(_SC_PAGESIZE) / 1024);
}

int64_t file_size_or(const std::string& p) {
  std::error_code ec;
  const auto n = std::filesystem::file_size(p, ec);
  return ec ? -1 : static_cast<int64_t>(n);
}

double thread_cpu_ms() {
  timespec t{};
  clock_gettime(CLOCK_THREAD_CPUTIME_ID, &t);
  return t.tv_sec * 1e3 + t.tv_nsec * 1e-6;
}

void check(mf_status st, const char* what) {
  if (st != MF_OK) throw std::runtime_error(std::string("embed: ") + what + ": " + mf_last_error());
}

struct Latency {
  double median_ms, min_ms, cpu_ms;
};
template <class F>
Latency time_calls(int n, F&& f) {
  f();
  std::vector<double> wall, cpu;
  for (int i = 0; i < n; ++i) {
    const double c0 = thread_cpu_ms();
    const auto t0 = std::chrono::steady_clock::now();
    f();
    wall.push_back(std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - t0).count());
    cpu.push_back(thread_cpu_ms() - c0);
  }
  std::sort(wall.begin(), wall.end());
  std::sort(cpu.begin(), cpu.end());
  return {wall[wall.size() / 2], wall.front(), cpu[cpu.size() / 2]};
}

int run_embed(const bench::Args& a) {
  const std::string exe = std::filesystem::canonical("/proc/self/exe").string();
  const std::filesystem::path build = std::filesystem::path(exe).parent_path().parent_path();
  const std::string lib = a.get("--lib", (build / "infer" / "libmoreflow_infer.so").string());
  const std::string lib_real = std::filesystem::exists(lib) ? std::filesystem::canonical(lib).string() : lib;
  const std::string bundle = (build / "infer" / "bundle" / "libmoreflow_infer.a").string();
  const int windows = std::stoi(a.get("--windows", "200"));
  const int rss_calls = std::stoi(a.get("--rss-retargets", "1000"));
  std::stringstream cs(a.get("--configs", "cpu,paper"));
  for (std::string cfg; std::getline(cs, cfg, ',');) {
    const vq::VqArch vs = vq::load_vq_config(cfg, "human").arch, vt = vq::load_vq_config(cfg, "small-humanoid").arch;
    const flow::FlowArch fa = flow::load_flow_config(cfg).arch;
    flow::FlowRun run = infer::random_flow_run("human", "small-humanoid", vs, vt, fa, {"null", "root-vel"}, 11);
    const std::string path = (std::filesystem::temp_directory_path() / ("mf-bench-embed-" + cfg + "-" +
                                                                         std::to_string(::getpid()) + ".mfm")).string();
    infer::export_flow_run(run, path, true, {{"run", "random:" + cfg}});

    // a window of de-normalised frames around the stats, its phi, and the graph path's codes
    const int64_t W = run.pair.window, D = int64_t(run.pair.source_stats.mean.size());
    const int64_t Do = int64_t(run.pair.target_stats.mean.size());
    Tensor frames = Tensor::empty({W, D});
    Rng rng(5);
    for (int64_t i = 0; i < frames.numel(); ++i) frames.data()[i] = 0.3f * rng.uniform(-1, 1);
    const Tensor win = kin::normalize_features(frames, run.pair.source_stats).transpose_last2().contiguous().reshape({1, D, W});
    Tensor phi;
    {
      NoGradGuard ng;
      phi = kin::condition_features(win.transpose_last2().contiguous(), run.pair.source_stats, *run.pair.source_lc.character,
                                    run.pair.conditions[1].source, run.pair.fps);
    }
    flow::RetargetOptions ro;
    ro.condition = "root-vel";
    ro.guidance = 2.0;
    set_num_threads(1);
    const flow::WindowResult ref = flow::retarget_windows(run, win, ro);

    mf_retarget_options guided = mf_retarget_options_default();
    guided.condition = "root-vel";
    guided.phi = phi.data();
    guided.phi_dim = int32_t(phi.size(1));
    guided.guidance = 2.0f;
    const mf_retarget_options plain = mf_retarget_options_default();
    std::vector<float> out(size_t(W * Do));
    std::vector<int32_t> co(size_t(ref.output_codes.numel()));

    const int64_t rss0 = rss_kb();
    mf_retargeter* r = nullptr;
    check(mf_retargeter_open(path.c_str(), 1, 0, &r), "open");
    const int64_t rss_loaded = rss_kb();
    check(mf_retarget_window(r, &guided, frames.data(), int32_t(W), int32_t(D), out.data(), int64_t(out.size()), nullptr, co.data()),
          "retarget");
    for (size_t l = 0; l < co.size(); ++l)
      if (co[l] != ref.output_codes.data()[l]) throw std::runtime_error("embed: the library's codes differ from the graph path's");
    int64_t wb = 0, ab = 0, fb = 0;
    mf_retargeter_memory(r, &wb, &ab, &fb);
    const int64_t rss_before = rss_kb();
    for (int i = 0; i < rss_calls; ++i)
      check(mf_retarget_window(r, i % 2 ? &guided : &plain, frames.data(), int32_t(W), int32_t(D), out.data(),
                               int64_t(out.size()), nullptr, nullptr), "retarget");
    const int64_t rss_growth = rss_kb() - rss_before;
    if (a.json)
      std::printf("{\"suite\":\"embed\",\"config\":\"%s\",\"library\":\"%s\",\"library_bytes\":%lld,\"static_bytes\":%lld,"
                  "\"model_bytes\":%lld,\"weight_bytes\":%lld,\"arena_bytes\":%lld,\"rss_after_load_kb\":%lld,"
                  "\"rss_load_delta_kb\":%lld,\"rss_growth_kb\":%lld,\"rss_retargets\":%d}\n",
                  cfg.c_str(), lib_real.c_str(), (long long)file_size_or(lib_real), (long long)file_size_or(bundle),
                  (long long)fb, (long long)wb, (long long)ab, (long long)rss_loaded, (long long)(rss_loaded - rss0),
                  (long long)rss_growth, rss_calls);
    else
      std::printf("embed %s: library %lld bytes (static %lld), model %lld bytes, arena %lld bytes; RSS %lld kB after load "
                  "(+%lld kB), growth over %d retargets %lld kB\n",
                  cfg.c_str(), (long long)file_size_or(lib_real), (long long)file_size_or(bundle), (long long)fb,
                  (long long)ab, (long long)rss_loaded, (long long)(rss_loaded - rss0), rss_calls, (long long)rss_growth);
    mf_retargeter_close(r);

    const int n = cfg == "paper" ? std::max(5, windows / 10) : windows;
    for (int threads : a.threads) {
      check(mf_retargeter_open(path.c_str(), threads, 0, &r), "open");
      for (const mf_retarget_options* o : {&plain, static_cast<const mf_retarget_options*>(&guided)}) {
        const Latency t = time_calls(n, [&] {
          mf_retarget_window(r, o, frames.data(), int32_t(W), int32_t(D), out.data(), int64_t(out.size()), nullptr, nullptr);
        });
        const char* cond = o == &plain ? "null" : "root-vel g=2";
        if (a.json)
          std::printf("{\"suite\":\"embed\",\"config\":\"%s\",\"path\":\"library\",\"threads\":%d,\"condition\":\"%s\","
                      "\"window_ms\":%.3f,\"window_min_ms\":%.3f,\"window_cpu_ms\":%.3f,\"windows\":%d}\n",
                      cfg.c_str(), threads, cond, t.median_ms, t.min_ms, t.cpu_ms, n);
        else
          std::printf("embed %s library, %d thread(s), %s: window %.3f ms (min %.3f, thread CPU %.3f)\n", cfg.c_str(), threads,
                      cond, t.median_ms, t.min_ms, t.cpu_ms);
      }
      mf_retargeter_close(r);
    }
    set_num_threads(1);
    const Latency g = time_calls(std::max(3, n / 4), [&] { flow::retarget_windows(run, win, ro); });
    if (a.json)
      std::printf("{\"suite\":\"embed\",\"config\":\"%s\",\"path\":\"graph\",\"threads\":1,\"condition\":\"root-vel g=2\","
                  "\"window_ms\":%.3f,\"window_min_ms\":%.3f,\"window_cpu_ms\":%.3f}\n",
                  cfg.c_str(), g.median_ms, g.min_ms, g.cpu_ms);
    else
      std::printf("embed %s graph path (flow::retarget_windows), 1 thread, root-vel g=2: window %.3f ms (min %.3f, CPU %.3f)\n",
                  cfg.c_str(), g.median_ms, g.min_ms, g.cpu_ms);
    std::filesystem::remove(path);
  }
  return 0;
}

}  // namespace

MF_REGISTER_SUITE("embed", "C inference library: size, RSS after load and growth, window latency (cpu, paper; 1 and 2 threads)",
                  run_embed);
