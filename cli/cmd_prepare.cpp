// `moreflow prepare`: builds one character's dataset file from human BVH clips
// (kinematics/dataset/dataset_prepare.h): the source character's own clips as they are, another
// skeleton by rotation copy (half-human), an MJCF robot by IK (t1, spot, small-humanoid).
//
//   moreflow prepare --source DIR_OR_LIST --character SPEC --out DATASET
//                    [--source-character SPEC] [--models-root DIR]... [--categories CSV]
//                    [--category-alias FROM=TO]... [--split TEXT] [--keep PARTS] [--fps 30]
//                    [--speeds 1[,S...]] [--threads 1] [--no-raw] [--quiet] [--report-json FILE]
//
// Prints a progress bar (stderr, when it is a terminal), one line per clip (frames, end-effector
// error mean / p95 in metres, joint-limit hits, IK frames per second per core) and the totals.
// docs/datasets.md has the commands that built the shipped datasets.
#include <unistd.h>

#include <cstdio>
#include <filesystem>
#include <fstream>
#include <map>
#include <memory>
#include <string>
#include <vector>

#include "cli/command_registry.h"
#include "kinematics/character/skeleton_character.h"
#include "kinematics/dataset/dataset_prepare.h"

namespace {

using namespace mf::kin;
namespace fs = std::filesystem;

struct PrepareArgs {
  std::string source, character, out;
  std::string source_character = "human";
  std::vector<std::string> roots;
  std::string categories;
  std::vector<std::string> aliases;
  std::string default_category;
  bool require_category = false;
  std::string split, keep = "all";
  double fps = 30;
  std::vector<double> speeds = {1.0};
  int threads = 1;
  bool no_raw = false, quiet = false;
  std::string report_json;
};

void draw_bar(int done, int total, const std::string& clip) {
  const int width = 30;
  const int fill = total > 0 ? done * width / total : width;
  std::fprintf(stderr, "\r[%s%s] %d/%d %-40.40s", std::string(fill, '#').c_str(), std::string(width - fill, ' ').c_str(),
               done, total, clip.c_str());
  std::fflush(stderr);
}

nlohmann::json clip_json(const PrepareClipReport& c) {
  return {{"name", c.name},
          {"category", c.category},
          {"split", split_part_name(c.part)},
          {"frames", c.frames},
          {"seconds", c.seconds},
          {"speed", c.speed},
          {"ee_error_mean_m", c.ik.ee_error_mean},
          {"ee_error_p95_m", c.ik.ee_error_p95},
          {"ee_error_max_m", c.ik.ee_error_max},
          {"limit_hits", c.ik.limit_hits},
          {"limit_violations", c.ik.limit_violations},
          {"frames_with_penetration", c.ik.frames_with_penetration},
          {"max_stance_gap_m", c.ik.max_stance_gap},
          {"jerk_p99_m_s3", c.jerk_p99},
          {"jerk_frames_over", c.jerk_frames_over},
          {"jitter_ratio", c.ik.jitter_ratio},
          {"ik_fps_per_core", c.ik.frames_per_second()}};
}

void run_prepare(const PrepareArgs& a) {
  const SpecSearchPaths search = search_paths_with_env(std::vector<fs::path>(a.roots.begin(), a.roots.end()));
  const LoadedCharacter source = load_character_by_name(a.source_character, search);
  const LoadedCharacter target = load_character_by_name(a.character, search);
  for (const LoadedCharacter* lc : {&source, &target})  // the BVH conventions not declared in a spec
    if (const auto* sc = dynamic_cast<const SkeletonCharacter*>(lc->character.get()); sc && !sc->inference_note().empty())
      std::fprintf(stderr, "prepare: %s: inferred %s\n", lc->spec.origin().c_str(), sc->inference_note().c_str());
  const std::vector<std::string> files = collect_motion_files(a.source, ".bvh");

  PrepareOptions opt;
  opt.fps = a.fps;
  opt.speeds = a.speeds;
  opt.threads = a.threads;
  opt.keep_raw = !a.no_raw;
  opt.default_category = a.default_category;
  opt.require_category = a.require_category;
  std::map<std::string, std::string> alias{{"actions", "upper-body"}};
  for (const std::string& s : a.aliases) {
    const size_t eq = s.find('=');
    if (eq == std::string::npos || eq == 0 || eq + 1 == s.size())
      throw std::invalid_argument("--category-alias '" + s + "': expected FROM=TO");
    alias[s.substr(0, eq)] = s.substr(eq + 1);
  }
  std::string categories = a.categories;
  if (categories.empty() && fs::is_directory(a.source) && fs::exists(fs::path(a.source) / "clips.csv"))
    categories = (fs::path(a.source) / "clips.csv").string();  // a `moreflow synth` folder
  if (!categories.empty()) opt.categories = read_category_csv(categories, alias);
  if (!a.split.empty()) opt.split = parse_split_option(a.split);
  opt.keep = parse_split_parts(a.keep);
  const bool tty = isatty(fileno(stderr)) && !a.quiet;
  opt.progress = [&](int done, int total, const PrepareClipReport& c) {
    if (tty) std::fprintf(stderr, "\r%*s\r", 80, "");
    if (!a.quiet) {
      std::printf("%4d/%-4d %-44s %-10s %-6s %5d fr", done, total, c.name.c_str(), c.category.c_str(),
                  split_part_name(c.part), c.frames);
      if (c.ik.frames > 0)
        std::printf("  ee %.4f / %.4f m  hits %lld/%lld  %6.0f fps", c.ik.ee_error_mean, c.ik.ee_error_p95,
                    static_cast<long long>(c.ik.limit_hits), static_cast<long long>(c.ik.joint_frames),
                    c.ik.frames_per_second());
      std::printf("  jerk p99 %5.0f, %d fr > %g\n", c.jerk_p99, c.jerk_frames_over, opt.jerk_threshold);
      std::fflush(stdout);
    }
    if (tty) draw_bar(done, total, c.name);
  };

  std::printf("prepare: %zu clips from %s, source '%s' -> target '%s' (%s)\n", files.size(), a.source.c_str(),
              source.character->name().c_str(), target.character->name().c_str(),
              prepare_route_name(choose_prepare_route(source, target)));
  PrepareReport rep;
  const Dataset d = prepare_dataset(source, target, files, opt, &rep);
  if (tty) std::fprintf(stderr, "\r%*s\r", 80, "");
  d.save(a.out);

  std::printf("kept %zu clips (%d skipped by --keep %s): %lld frames, %.1f s of motion at %g fps\n", rep.clips.size(),
              rep.skipped_clips, a.keep.c_str(), static_cast<long long>(rep.frames), rep.seconds, a.fps);
  if (a.speeds != std::vector<double>{1.0}) {
    std::printf("  speeds:");
    for (double v : a.speeds) {
      double secs = 0;
      int n = 0;
      for (const PrepareClipReport& c : rep.clips)
        if (c.speed == v) ++n, secs += c.seconds;
      std::printf(" %gx (%d clips, %.1f s)", v, n, secs);
    }
    std::printf("\n");
  }
  std::map<std::string, std::pair<int, double>> per_category;  // tag -> clips, seconds
  for (const PrepareClipReport& c : rep.clips) {
    auto& [n, s] = per_category[c.category];
    ++n;
    s += c.seconds;
  }
  for (const auto& [cat, ns] : per_category)
    std::printf("  category %-12s %4d clips %8.1f s\n", cat.empty() ? "(untagged)" : cat.c_str(), ns.first, ns.second);
  if (rep.route != PrepareRoute::Same) {
    const double hit_pct = rep.joint_frames > 0 ? 100.0 * rep.limit_hits / rep.joint_frames : 0.0;
    std::printf("end-effector error: mean %.4f m, p95 %.4f m, max %.4f m\n", rep.ee_error_mean, rep.ee_error_p95,
                rep.ee_error_max);
    if (rep.route == PrepareRoute::Ik)
      std::printf("joint limits: %lld hits of %lld joint-frames (%.2f %%), %lld violations; self-penetration frames %d; "
                  "worst stance-foot gap %.4f m\n",
                  static_cast<long long>(rep.limit_hits), static_cast<long long>(rep.joint_frames), hit_pct,
                  static_cast<long long>(rep.limit_violations), rep.frames_with_penetration, rep.max_stance_gap);
    std::printf("retargeting: %.0f frames per second per core (%.1f s CPU)\n", rep.ik_frames_per_second(),
                rep.ik_cpu_seconds);
  }
  std::printf("jerk (largest body jerk per frame, every body): %.1f %% of %lld frames over %g m/s^3, p50 / p99 "
              "%.0f / %.0f m/s^3 (real capture at 30 fps: p50 about 220, p99 about 2,000)\n",
              rep.jerk_frames ? 100.0 * double(rep.jerk_frames_over) / double(rep.jerk_frames) : 0.0,
              static_cast<long long>(rep.jerk_frames), opt.jerk_threshold, rep.jerk_p50, rep.jerk_p99);
  std::printf("wrote %s in %.1f s\n", a.out.c_str(), rep.wall_seconds);

  if (!a.report_json.empty()) {
    nlohmann::json j = {{"dataset", a.out},
                        {"source", a.source},
                        {"source_character", source.character->name()},
                        {"character", target.character->name()},
                        {"route", prepare_route_name(rep.route)},
                        {"clips", rep.clips.size()},
                        {"skipped_clips", rep.skipped_clips},
                        {"frames", rep.frames},
                        {"seconds", rep.seconds},
                        {"ee_error_mean_m", rep.ee_error_mean},
                        {"ee_error_p95_m", rep.ee_error_p95},
                        {"ee_error_max_m", rep.ee_error_max},
                        {"limit_hits", rep.limit_hits},
                        {"joint_frames", rep.joint_frames},
                        {"limit_violations", rep.limit_violations},
                        {"frames_with_penetration", rep.frames_with_penetration},
                        {"max_stance_gap_m", rep.max_stance_gap},
                        {"ik_cpu_seconds", rep.ik_cpu_seconds},
                        {"ik_fps_per_core", rep.ik_frames_per_second()},
                        {"jerk_threshold_m_s3", opt.jerk_threshold},
                        {"jerk_frames", rep.jerk_frames},
                        {"jerk_frames_over", rep.jerk_frames_over},
                        {"jerk_p50_m_s3", rep.jerk_p50},
                        {"jerk_p99_m_s3", rep.jerk_p99},
                        {"wall_seconds", rep.wall_seconds},
                        {"threads", a.threads}};
    nlohmann::json per = nlohmann::json::array();
    for (const PrepareClipReport& c : rep.clips) per.push_back(clip_json(c));
    j["per_clip"] = per;
    std::ofstream f(a.report_json);
    if (!f) throw std::runtime_error(a.report_json + ": cannot write the report");
    f << j.dump(1) << "\n";
    if (!f) throw std::runtime_error(a.report_json + ": write failed");
  }
}

void add_prepare(CLI::App& app) {
  auto [cmd, a] = mf::cli::add_command<PrepareArgs>(
      app, "prepare", "Build a character's dataset from human BVH clips (IK for robots)", run_prepare);
  cmd->add_option("--source", a->source, "folder of BVH files (searched recursively), a list file, or one BVH")->required();
  cmd->add_option("--character", a->character, "target character: a built-in name or a spec .json")->required();
  cmd->add_option("--out", a->out, "dataset file to write (atomically)")->required();
  cmd->add_option("--source-character", a->source_character,
                "the skeleton the source clips are on (e.g. bandai-human for the Bandai Namco capture)")
      ->capture_default_str();
  cmd->add_option("--models-root", a->roots, "folder to resolve a spec's relative paths against (repeatable)");
  cmd->add_option("--categories", a->categories,
                "category CSV (INDEX.csv or a synth clips.csv; default: clips.csv in the --source folder)");
  cmd->add_option("--category-alias", a->aliases, "rename a tag, FROM=TO (repeatable; actions=upper-body is built in)");
  cmd->add_option("--default-category", a->default_category, "tag for clips the category list lacks");
  cmd->add_flag("--require-category", a->require_category, "fail on a clip the category list lacks");
  cmd->add_option("--split", a->split,
                "ratio=S:T:E[,seed=N][,stratify=0|1] or source=FILE[,target=FILE][,eval=FILE]; made over every input clip");
  cmd->add_option("--keep", a->keep, "split parts whose clips the dataset holds: all, source, target, eval, train, unassigned "
                                   "(comma-separated)")
      ->capture_default_str();
  cmd->add_option("--fps", a->fps, "resample every clip to this rate (0: keep each clip's own)")->capture_default_str();
  cmd->add_option("--speeds", a->speeds,
                  "playback speeds: each kept clip once per speed, e.g. 1,1.25,1.5 (copies named CLIP@1.25x, "
                  "in the original's split part; widens a target domain)")
      ->delimiter(',')
      ->capture_default_str();
  cmd->add_option("--threads", a->threads, "clips retargeted in parallel (the result does not depend on it)")
      ->capture_default_str();
  cmd->add_flag("--no-raw", a->no_raw, "do not store the raw pose track (BVH channels / qpos) of each clip");
  cmd->add_flag("--quiet", a->quiet, "no per-clip lines and no progress bar");
  cmd->add_option("--report-json", a->report_json, "also write the per-clip and overall report as JSON");
}

}  // namespace

MF_REGISTER_COMMAND(add_prepare);
