// `moreflow synth`: procedural human motion on the built-in human skeleton (kinematics/synth/synth.h).
//
//   moreflow synth --clips 40 --seed 7 --out data/synth [--kinds walk,run,wave-left+walk]
//                  [--seconds 6] [--fps 30] [--report]
//
// Writes <out>/<name>.bvh per clip and <out>/clips.csv (name, category, kind, speed, duration,
// seed, frames, file), then prints a summary per kind: clips, seconds, and the measured
// quality (mean root speed vs planned, largest planted-foot slide, lowest foot, jerk
// percentiles). --report adds one line per clip.
#include <algorithm>
#include <chrono>
#include <cstdio>
#include <map>
#include <memory>
#include <string>

#include "cli/command_registry.h"
#include "kinematics/character/spec.h"
#include "kinematics/synth/synth.h"

namespace {

struct SynthArgs {
  int clips = 20;
  uint64_t seed = 0;
  std::string out;
  std::string kinds = "all";
  double seconds = 6.0;
  double fps = 30.0;
  bool report = false;
};

void run_synth(const SynthArgs& o) {
  using namespace mf::kin;
  const std::vector<SynthRequest> kinds = parse_synth_kinds(o.kinds);
  if (o.clips < 1) throw SynthError("--clips must be at least 1, got " + std::to_string(o.clips));
  if (o.out.empty()) throw SynthError("--out is required");
  LoadedCharacter human = load_character_by_name("human");
  const auto* skel = dynamic_cast<const SkeletonCharacter*>(human.character.get());
  if (!skel) throw SynthError("the built-in 'human' character is not a BVH skeleton");

  const auto t0 = std::chrono::steady_clock::now();
  const std::vector<SynthClip> clips = synthesize_clips(*skel, o.clips, o.seed, kinds, o.seconds, o.fps);
  write_synth_clips(*skel, clips, o.out);
  const double elapsed = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();

  struct Row {
    int clips = 0;
    double seconds = 0, speed_err = 0, slide = 0, min_foot = 1e9;
    std::vector<double> jerk;
  };
  std::map<std::string, Row> rows;
  Row all;
  if (o.report) std::printf("%-36s %-10s %6s %6s %7s %7s %6s %6s %6s\n", "clip", "category", "speed", "meas", "slide", "minfoot", "j50", "j90", "j99");
  for (const SynthClip& c : clips) {
    const MotionQuality q = measure_motion_quality(*skel, c.motion);
    const double planned = synth_planned_speed(c.params);
    if (o.report)
      std::printf("%-36s %-10s %6.2f %6.2f %7.3f %7.3f %6.0f %6.0f %6.0f\n", c.name.c_str(), synth_category_name(c.category),
                  planned, q.mean_root_speed, q.max_contact_slide, q.min_foot_height, q.jerk_p50, q.jerk_p90, q.jerk_p99);
    for (Row* r : {&rows[synth_kind_name(c.params.kind)], &all}) {
      ++r->clips;
      r->seconds += c.motion.duration();
      if (planned > 0) r->speed_err = std::max(r->speed_err, std::fabs(q.mean_root_speed - planned) / planned);
      r->slide = std::max(r->slide, q.max_contact_slide);
      r->min_foot = std::min(r->min_foot, q.min_foot_height);
      r->jerk.insert(r->jerk.end(), q.frame_jerk.begin(), q.frame_jerk.end());
    }
  }
  auto pct = [](std::vector<double> v, double p) {
    if (v.empty()) return 0.0;
    std::sort(v.begin(), v.end());
    return v[static_cast<size_t>(p * (v.size() - 1))];
  };
  std::printf("%-12s %5s %8s %9s %9s %8s %6s %6s %6s\n", "kind", "clips", "seconds", "speed err", "max slide", "min foot",
              "j50", "j90", "j99");
  auto print = [&](const std::string& name, const Row& r) {
    std::printf("%-12s %5d %8.1f %8.1f%% %7.3f/s %7.3fm %6.0f %6.0f %6.0f\n", name.c_str(), r.clips, r.seconds,
                100 * r.speed_err, r.slide, r.min_foot, pct(r.jerk, 0.5), pct(r.jerk, 0.9), pct(r.jerk, 0.99));
  };
  for (const auto& [name, r] : rows) print(name, r);
  print("all", all);
  std::printf("wrote %d clips (%.1f s of motion) and clips.csv to %s in %.2f s\n", all.clips, all.seconds, o.out.c_str(),
              elapsed);
}

void add_synth(CLI::App& app) {
  auto [cmd, a] = mf::cli::add_command<SynthArgs>(
      app, "synth", "Synthesise procedural human motion clips (BVH + clips.csv) on the built-in human", run_synth);
  cmd->add_option("--clips", a->clips, "number of clips")->capture_default_str();
  cmd->add_option("--seed", a->seed, "random seed (same seed, same clips)")->capture_default_str();
  cmd->add_option("--out", a->out, "output folder")->required();
  cmd->add_option("--kinds", a->kinds,
                "comma-separated kinds cycled in order: walk, run, turn, side-step, backward, jump, crouch-walk, "
                "wave-left, wave-right, wave-both, reach, punch, lift-box, clap (a gesture may end in +walk or +stand); "
                "groups all, locomotion, upper-body")
      ->capture_default_str();
  cmd->add_option("--seconds", a->seconds, "seconds per clip (2-600)")->capture_default_str();
  cmd->add_option("--fps", a->fps, "frames per second (10-240)")->capture_default_str();
  cmd->add_flag("--report", a->report, "print the quality measures of every clip");
}

}  // namespace

MF_REGISTER_COMMAND(add_synth);
