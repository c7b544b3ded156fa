// `moreflow export DATASET --npz OUT`: a dataset file (kinematics/dataset/dataset.h) as NumPy .npz for
// looking at the data in Python: one float32 [T, D] array per clip ("clips/<name>", not
// normalised), the raw pose tracks ("raw/<name>"), the layout's channel names, the
// normalisation stats, per-clip metadata and the split. docs/datasets.md lists every array.
// `--motions DIR` (instead of or with --npz) writes every selected clip as a motion file of the
// dataset's character, rebuilt from its raw track: DIR/<clip>.bvh (skeleton characters) or
// DIR/<clip>.csv (qpos CSV, MJCF characters) -- e.g. IK results to retarget or view; with
// --motions-npz, MJCF clips as DIR/<clip>.npz (the qpos .npz of kinematics/character/qpos_npz.h);
// --layout gmr|beyondmimic: the layouts of kinematics/character/robot_layouts.h (.pkl / .csv).
#include <cstdio>
#include <filesystem>
#include <memory>
#include <string>

#include "cli/command_registry.h"
#include "kinematics/character/robot_layouts.h"
#include "kinematics/dataset/dataset.h"
#include "vq/motion_io.h"

namespace {

using namespace mf::kin;

struct ExportArgs {
  std::string dataset;
  std::string npz;
  std::string motions_dir;
  std::string part = "all";
  std::string category;
  std::string layout;  // --layout for --motions of MJCF datasets (kinematics/character/robot_layouts.h)
  std::vector<std::string> roots;
  bool stored = false;
  bool no_raw = false;
  bool motions_npz = false;
};

void run_export(const ExportArgs& a) {
  if (a.npz.empty() && a.motions_dir.empty()) throw std::invalid_argument("give --npz OUT and/or --motions DIR");
  const Dataset d = Dataset::load(a.dataset);
  if (!a.motions_dir.empty()) {
    const LoadedCharacter lc = load_character_by_name(d.character(), search_paths_with_env({a.roots.begin(), a.roots.end()}));
    const MotionFileFormat format = lc.character->motion_file_format();
    if (a.motions_npz && format != MotionFileFormat::QposCsv)
      throw std::invalid_argument("--motions-npz: " + d.character() + " is not an MJCF character (its clips are BVH)");
    std::string extension = a.motions_npz ? ".npz" : motion_file_extension(format);
    if (!a.layout.empty() && parse_robot_layout(a.layout) == RobotLayout::Gmr && !a.motions_npz) extension = ".pkl";
    std::filesystem::create_directories(a.motions_dir);
    int written = 0;
    for (int i : d.clip_indices(parse_split_part(a.part), a.category)) {
      const std::string path = (std::filesystem::path(a.motions_dir) / (d.clips()[i].name + extension)).string();
      mf::vq::write_character_motion(lc, motion_from_raw_track(*lc.character, d, i), path, a.layout);
      ++written;
    }
    const std::string what = !a.layout.empty() ? a.layout + " " + extension
                             : a.motions_npz   ? std::string("qpos .npz")
                                               : std::string(motion_file_format_name(format));
    std::printf("wrote %d %s motion files of %s to %s\n", written, what.c_str(), d.character().c_str(), a.motions_dir.c_str());
    if (a.npz.empty()) return;
  }
  NpzExportOptions opt;
  opt.compress = !a.stored;
  opt.include_raw = !a.no_raw;
  opt.part = parse_split_part(a.part);
  opt.category = a.category;
  const int n = export_dataset_npz(d, a.npz, opt);
  std::printf("wrote %s: %d clips of %s (%d channels per frame)%s\n", a.npz.c_str(), n, d.character().c_str(),
              d.layout().dim, n == 0 ? " -- no clip matched the filters" : "");
}

void add_export(CLI::App& app) {
  auto [cmd, a] = mf::cli::add_command<ExportArgs>(
      app, "export", "Write a dataset file as NumPy .npz (one array per clip plus layout and stats)", run_export);
  cmd->add_option("DATASET", a->dataset, "dataset file (moreflow prepare / build_skeleton_dataset)")->required();
  cmd->add_option("--npz", a->npz, "output .npz path (written atomically)");
  cmd->add_option("--motions", a->motions_dir, "folder to write each clip as .bvh (skeletons) or qpos .csv (MJCF)");
  cmd->add_option("--models-root", a->roots, "folder to resolve the character spec's relative paths against (repeatable)");
  cmd->add_option("--split", a->part, "only clips of this split part: all, source, target, eval, train, unassigned")
      ->default_val("all");
  cmd->add_option("--category", a->category, "only clips with this category tag (e.g. locomotion, upper-body)");
  cmd->add_flag("--store", a->stored, "do not compress the members (np.savez instead of np.savez_compressed)");
  cmd->add_flag("--no-raw", a->no_raw, "leave out the raw pose tracks");
  cmd->add_flag("--motions-npz", a->motions_npz,
                "--motions of an MJCF dataset: qpos .npz files (fps, root_pos, root_quat wxyz, joint_names, joint_pos, "
                "body poses; README \"Python\") instead of qpos .csv");
  cmd->add_option("--layout", a->layout,
                  "--motions of an MJCF dataset in this layout: moreflow (default), gmr (.pkl; .npz with --motions-npz) "
                  "or beyondmimic (.csv for csv_to_npz; .npz with --motions-npz)");
}

}  // namespace

MF_REGISTER_COMMAND(add_export);
