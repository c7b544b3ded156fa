// `moreflow-bench ik`: IK retargeting speed (kinematics/ik/ik.h), frames per second per core.
//
//   moreflow-bench ik [--json] [--repeats N] [--seconds 6] [--shared-data DIR]
//     retargets a fixed set of synthesised human clips (walk, run, wave-both+walk, jump,
//     punch; kinematics/synth/synth.h, seed 11) from the built-in human to each target character,
//     one IkRetargeter on one thread, and reports the median over repeats of
//     frames / (thread CPU time) -- frames per second per core -- and of wall time. Targets:
//     small-humanoid and quadruped-arm (embedded), t1 and spot (real models; with
//     --shared-data, default ../shared/data, skipped with a message when absent); t1 also on
//     a real Bandai walk read through the bandai-human spec.
//     Each result is validated before its time counts: finite, no joint-limit violation,
//     end-effector p95 below 0.25 m.
// The target is 1,000 frames per second per core for small-humanoid and t1; the
// widely used Python IK retargeters run at about 35-70 (no Python MuJoCo here to run one as
// a peer, so the figure is reported against the target).
#include <algorithm>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <string>
#include <vector>

#include "bench/suite_registry.h"
#include "kinematics/ik/ik.h"
#include "kinematics/character/skeleton_character.h"
#include "kinematics/character/spec.h"
#include "kinematics/synth/synth.h"

namespace {

using namespace mf::kin;
namespace fs = std::filesystem;

double median(std::vector<double> v) {
  std::sort(v.begin(), v.end());
  const size_t h = v.size() / 2;
  return v.size() % 2 ? v[h] : 0.5 * (v[h - 1] + v[h]);
}

struct Case {
  std::string name;
  const LoadedCharacter* source = nullptr;
  const LoadedCharacter* target = nullptr;
  const std::vector<Motion>* clips = nullptr;
};

int run_ik(const mf::bench::Args& args) {
  const double seconds = std::stod(args.get("--seconds", "6"));
  // Default: ../shared/data next to the source tree (__FILE__ is this file's absolute path in a CMake build).
  const fs::path repo = fs::path(__FILE__).parent_path().parent_path();
  const fs::path shared = args.get("--shared-data", (repo / ".." / "shared" / "data").string());
  const int repeats = std::max(1, args.repeats);

  const LoadedCharacter human = load_character_by_name("human");
  const auto& hs = dynamic_cast<const SkeletonCharacter&>(*human.character);
  std::vector<Motion> synth;
  for (const char* kind : {"walk", "run", "wave-both", "jump", "punch"}) {
    const SynthWalking w = std::string(kind) == "wave-both" ? SynthWalking::Walk : SynthWalking::Random;
    synth.push_back(synthesize_motion(hs, draw_synth_params(parse_synth_kind(kind), w, 11, seconds, 30.0)));
  }

  std::vector<LoadedCharacter> targets;
  targets.reserve(8);
  std::vector<Case> cases;
  auto add = [&](const std::string& name, LoadedCharacter lc, const LoadedCharacter* src, const std::vector<Motion>* clips) {
    targets.push_back(std::move(lc));
    cases.push_back({name, src, &targets.back(), clips});
  };
  add("small-humanoid", load_character_by_name("small-humanoid"), &human, &synth);
  add("quadruped-arm", load_character_by_name("quadruped-arm"), &human, &synth);
  LoadedCharacter bandai;
  std::vector<Motion> real;
  if (fs::exists(shared / "models/booster_t1/t1.xml")) {
    const SpecSearchPaths roots{{shared, shared / "models"}};
    add("t1", load_character_by_name("t1", roots), &human, &synth);
    add("spot", load_character_by_name("spot", roots), &human, &synth);
    const fs::path walk = shared / "mocap/bandai_namco/locomotion/dataset-1_walk_normal_001.bvh";
    if (fs::exists(walk)) {
      bandai = load_character_by_name("bandai-human", roots);
      real.push_back(bandai.character->read_motion_file(walk.string()));
      add("t1-bandai-walk", load_character_by_name("t1", roots), &bandai, &real);
    }
  } else {
    std::fprintf(stderr, "ik: %s is absent; the t1 and spot cases are skipped\n", shared.string().c_str());
  }

  if (!args.json)
    std::printf("ik: human -> target, %d repeats, one thread (median frames per second per core; target 1000)\n", repeats);
  int failures = 0;
  for (const Case& c : cases) {
    IkRetargeter r(*c.source, *c.target);
    int64_t frames = 0;
    for (const Motion& m : *c.clips) frames += static_cast<int64_t>(m.frames.size());
    // Validate once (also the warm-up).
    double ee_mean = 0, ee_p95 = 0;
    int64_t hits = 0, joint_frames = 0;
    for (const Motion& m : *c.clips) {
      const IkResult res = r.retarget(m);
      bool finite = true;
      for (double q : res.qpos) finite = finite && std::isfinite(q);
      if (!finite || res.report.limit_violations > 0 || !(res.report.ee_error_p95 < 0.25)) {
        std::fprintf(stderr, "ik %s: validation failed (finite %d, violations %lld, ee p95 %.4f m)\n", c.name.c_str(),
                     finite, static_cast<long long>(res.report.limit_violations), res.report.ee_error_p95);
        ++failures;
      }
      ee_mean += res.report.ee_error_mean * m.frames.size();
      ee_p95 = std::max(ee_p95, res.report.ee_error_p95);
      hits += res.report.limit_hits;
      joint_frames += res.report.joint_frames;
    }
    ee_mean /= static_cast<double>(frames);
    std::vector<double> fps_cpu, fps_wall;
    for (int k = 0; k < repeats; ++k) {
      double cpu = 0, wall = 0;
      for (const Motion& m : *c.clips) {
        const IkReport rep = r.retarget(m).report;
        cpu += rep.cpu_seconds > 0 ? rep.cpu_seconds : rep.seconds;
        wall += rep.seconds;
      }
      fps_cpu.push_back(frames / cpu);
      fps_wall.push_back(frames / wall);
    }
    const double med_cpu = median(fps_cpu), med_wall = median(fps_wall);
    if (args.json)
      std::printf("{\"suite\":\"ik\",\"case\":\"%s\",\"frames\":%lld,\"fps_per_core\":%.1f,\"fps_wall\":%.1f,"
                  "\"min_fps_per_core\":%.1f,\"max_fps_per_core\":%.1f,\"ee_error_mean_m\":%.5f,\"ee_error_p95_m\":%.5f,"
                  "\"limit_hits\":%lld,\"joint_frames\":%lld,\"target_fps\":1000,\"repeats\":%d}\n",
                  c.name.c_str(), static_cast<long long>(frames), med_cpu, med_wall,
                  *std::min_element(fps_cpu.begin(), fps_cpu.end()), *std::max_element(fps_cpu.begin(), fps_cpu.end()),
                  ee_mean, ee_p95, static_cast<long long>(hits), static_cast<long long>(joint_frames), repeats);
    else
      std::printf("  %-16s %6lld frames  %8.0f fps/core  (wall %8.0f fps)  ee mean %.4f m, worst clip p95 %.4f m\n",
                  c.name.c_str(), static_cast<long long>(frames), med_cpu, med_wall, ee_mean, ee_p95);
  }
  return failures == 0 ? 0 : 1;
}

}  // namespace

MF_REGISTER_SUITE("ik", "IK retargeting frames per second per core (human -> robots)", run_ik);
