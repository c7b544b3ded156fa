// `moreflow export DATASET --npz OUT`: a dataset file (kinematics/dataset/dataset.h) as NumPy .npz for
// looking at the data in Python: one float32 [T, D] array per clip ("clips/<name>", not
// normalised), the raw pose tracks ("raw/<name>"), the layout's channel names, the
// normalisation stats, per-clip metadata and the split. docs/datasets.md lists every array.
// `--motions DIR` (instead of or with --npz) writes every selected clip as a motion file of the
// dataset's character, rebuilt from its raw track: DIR/<clip>.bvh (skeleton characters) or
// DIR/<clip>.csv (qpos CSV, MJCF characters) -- e.g. IK results to retarget or view.
#include <cstdio>
#include <filesystem>
#include <string>

#include "cli/command_registry.h"
#include "kinematics/dataset/dataset.h"
#include "kinematics/character/skeleton_character.h"
#include "vq/motion_io.h"

namespace {

using namespace mf::kin;

void add_export(CLI::App& app) {
  auto* cmd = app.add_subcommand("export", "Write a dataset file as NumPy .npz (one array per clip plus layout and stats)");
  static std::string dataset, npz, motions_dir, part = "all", category;
  static std::vector<std::string> roots;
  static bool stored = false, no_raw = false;
  cmd->add_option("DATASET", dataset, "dataset file (moreflow prepare / build_skeleton_dataset)")->required();
  cmd->add_option("--npz", npz, "output .npz path (written atomically)");
  cmd->add_option("--motions", motions_dir, "folder to write each clip as .bvh (skeletons) or qpos .csv (MJCF)");
  cmd->add_option("--models-root", roots, "folder to resolve the character spec's relative paths against (repeatable)");
  cmd->add_option("--split", part, "only clips of this split part: all, source, target, eval, train, unassigned")
      ->default_val("all");
  cmd->add_option("--category", category, "only clips with this category tag (e.g. locomotion, upper-body)");
  cmd->add_flag("--store", stored, "do not compress the members (np.savez instead of np.savez_compressed)");
  cmd->add_flag("--no-raw", no_raw, "leave out the raw pose tracks");
  cmd->callback([] {
    if (npz.empty() && motions_dir.empty()) throw std::invalid_argument("give --npz OUT and/or --motions DIR");
    const Dataset d = Dataset::load(dataset);
    if (!motions_dir.empty()) {
      const LoadedCharacter lc = load_character_by_name(d.character(), search_paths_with_env({roots.begin(), roots.end()}));
      const bool skeleton = dynamic_cast<const SkeletonCharacter*>(lc.character.get()) != nullptr;
      std::filesystem::create_directories(motions_dir);
      int written = 0;
      for (int i : d.clip_indices(parse_split_part(part), category)) {
        const std::string path = (std::filesystem::path(motions_dir) / (d.clips()[i].name + (skeleton ? ".bvh" : ".csv"))).string();
        mf::vq::write_character_motion(lc, motion_from_raw_track(*lc.character, d, i), path);
        ++written;
      }
      std::printf("wrote %d %s motion files of %s to %s\n", written, skeleton ? "BVH" : "qpos CSV", d.character().c_str(),
                  motions_dir.c_str());
      if (npz.empty()) return;
    }
    NpzExportOptions opt;
    opt.compress = !stored;
    opt.include_raw = !no_raw;
    opt.part = parse_split_part(part);
    opt.category = category;
    const int n = export_dataset_npz(d, npz, opt);
    std::printf("wrote %s: %d clips of %s (%d channels per frame)%s\n", npz.c_str(), n, d.character().c_str(),
                d.layout().dim, n == 0 ? " -- no clip matched the filters" : "");
  });
}

}  // namespace

MF_REGISTER_COMMAND(add_export);
