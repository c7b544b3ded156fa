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
#include <string>
#include <vector>

#include "cli/command_registry.h"
#include "kinematics/formats/bvh.h"
#include "kinematics/character/conditions.h"
#include "kinematics/dataset/resample.h"
#include "kinematics/character/skeleton_character.h"
#include "kinematics/character/spec.h"

#if __has_include("kinematics/character/qpos_csv.h") && __has_include("kinematics/character/mjcf_character.h")
#include "kinematics/character/mjcf_character.h"
#include "kinematics/character/qpos_csv.h"
#define MF_FEATURES_MJCF 1
#else
#define MF_FEATURES_MJCF 0
#endif

namespace {

using namespace mf::kin;
namespace fs = std::filesystem;

Motion load_motion(const LoadedCharacter& lc, const std::string& path) {
  if (const auto* sc = dynamic_cast<const SkeletonCharacter*>(lc.character.get())) return sc->motion_from_bvh(read_bvh(path));
#if MF_FEATURES_MJCF
  if (const auto* mc = dynamic_cast<const MjcfCharacter*>(lc.character.get())) return read_motion_qpos_csv(path, *mc);
#endif
  throw std::runtime_error(path + ": cannot read motions for character '" + lc.character->name() + "'");
}

void add_features(CLI::App& app) {
  auto* cmd = app.add_subcommand("features", "Print the windowed condition features of a motion as CSV");
  static std::string character, motion_path, condition, output;
  static std::vector<std::string> roots;
  static int window = 32, stride = 1;
  static double fps = 30.0;
  cmd->add_option("--character", character, "character spec (.json) or built-in name (human, half-human, ...)")->required();
  cmd->add_option("--motion", motion_path, "motion file: .bvh for skeleton characters, qpos .csv for MJCF ones")->required();
  cmd->add_option("--condition", condition,
                  "condition name: root-vel, root-vel-planar, local-ee:<set>[><target set>], world-ee:<set>, world-xy, "
                  "world-z, null")
      ->required();
  cmd->add_option("--window", window, "frames per window")->default_val(32);
  cmd->add_option("--stride", stride, "frames between window starts")->default_val(1);
  cmd->add_option("--fps", fps, "resample the motion to this rate first (0: keep its own)")->default_val(30.0);
  cmd->add_option("--models-root", roots, "folder to resolve a spec's relative model paths against (repeatable)");
  cmd->add_option("-o,--output", output, "write the CSV here instead of stdout");
  cmd->callback([] {
    const SpecSearchPaths search = search_paths_with_env(std::vector<fs::path>(roots.begin(), roots.end()));
    const LoadedCharacter lc = load_character_by_name(character, search);
    const ConditionTerm term = resolve_condition(lc, condition);
    Motion m = load_motion(lc, motion_path);
    if (fps < 0) throw std::runtime_error("--fps must be positive or 0");
    if (fps > 0 && std::fabs(fps - m.fps) > 1e-6 * fps) m = resample_motion(*lc.character, m, fps);
    if (window < 1 || stride < 1) throw std::runtime_error("--window and --stride must be at least 1");
    if (static_cast<int>(m.frames.size()) < window)
      throw std::runtime_error(motion_path + ": " + std::to_string(m.frames.size()) + " frames, fewer than one window of " +
                               std::to_string(window));
    const std::string out = condition_csv(*lc.character, m, term, window, stride);
    if (output.empty()) {
      std::fwrite(out.data(), 1, out.size(), stdout);
    } else {
      std::ofstream f(output, std::ios::binary);
      if (!f) throw std::runtime_error(output + ": cannot open for writing");
      f << out;
      if (!f) throw std::runtime_error(output + ": write error");
    }
  });
}

}  // namespace

MF_REGISTER_COMMAND(add_features);
