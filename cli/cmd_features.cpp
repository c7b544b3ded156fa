// `moreflow features --character SPEC --motion FILE --condition NAME`: the windowed condition
// features Phi of a motion as CSV, one row per window, with a header naming every column:
//   window,start_frame,<columns of the condition>
// e.g. root-vel: window,start_frame,vx,vy,vz,wx,wy,wz (m/s and rad/s, root-aligned frame, x
// forward). The motion is a BVH clip for skeleton characters or a qpos CSV for MJCF ones; it is
// resampled to --fps (30 by default) first. Formulas: docs/kinematics.md.
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <iostream>
#include <memory>
#include <string>
#include <vector>

#include "cli/command_registry.h"
#include "kinematics/character/conditions.h"
#include "kinematics/dataset/resample.h"
#include "kinematics/character/spec.h"

namespace {

using namespace mf::kin;
namespace fs = std::filesystem;

struct FeaturesArgs {
  std::string character;
  std::string motion_path;
  std::string condition;
  std::string output;
  std::vector<std::string> roots;
  int window = 32;
  int stride = 1;
  double fps = 30.0;
};

void run_features(const FeaturesArgs& a) {
  const SpecSearchPaths search = search_paths_with_env(std::vector<fs::path>(a.roots.begin(), a.roots.end()));
  const LoadedCharacter lc = load_character_by_name(a.character, search);
  const ConditionTerm term = resolve_condition(lc, a.condition);
  Motion m = lc.character->read_motion_file(a.motion_path);
  if (a.fps < 0) throw std::runtime_error("--fps must be positive or 0");
  if (a.fps > 0 && std::fabs(a.fps - m.fps) > 1e-6 * a.fps) m = resample_motion(*lc.character, m, a.fps);
  if (a.window < 1 || a.stride < 1) throw std::runtime_error("--window and --stride must be at least 1");
  if (static_cast<int>(m.frames.size()) < a.window)
    throw std::runtime_error(a.motion_path + ": " + std::to_string(m.frames.size()) + " frames, fewer than one window of " +
                             std::to_string(a.window));
  const std::string out = condition_csv(*lc.character, m, term, a.window, a.stride);
  if (a.output.empty()) {
    std::fwrite(out.data(), 1, out.size(), stdout);
  } else {
    std::ofstream f(a.output, std::ios::binary);
    if (!f) throw std::runtime_error(a.output + ": cannot open for writing");
    f << out;
    if (!f) throw std::runtime_error(a.output + ": write error");
  }
}

void add_features(CLI::App& app) {
  auto [cmd, a] = mf::cli::add_command<FeaturesArgs>(
      app, "features", "Print the windowed condition features of a motion as CSV", run_features);
  cmd->add_option("--character", a->character, "character spec (.json) or built-in name (human, half-human, ...)")->required();
  cmd->add_option("--motion", a->motion_path, "motion file: .bvh for skeleton characters, qpos .csv for MJCF ones")->required();
  cmd->add_option("--condition", a->condition,
                  "condition name: root-vel, root-vel-planar, local-ee:<set>[><target set>], world-ee:<set>, world-xy, "
                  "world-z, null")
      ->required();
  cmd->add_option("--window", a->window, "frames per window")->default_val(32);
  cmd->add_option("--stride", a->stride, "frames between window starts")->default_val(1);
  cmd->add_option("--fps", a->fps, "resample the motion to this rate first (0: keep its own)")->default_val(30.0);
  cmd->add_option("--models-root", a->roots, "folder to resolve a spec's relative model paths against (repeatable)");
  cmd->add_option("-o,--output", a->output, "write the CSV here instead of stdout");
}

}  // namespace

MF_REGISTER_COMMAND(add_features);
