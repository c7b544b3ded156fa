// `moreflow export DATASET --npz OUT`: a dataset file (kinematics/dataset.h) as NumPy .npz for
// looking at the data in Python: one float32 [T, D] array per clip ("clips/<name>", not
// normalised), the raw pose tracks ("raw/<name>"), the layout's channel names, the
// normalisation stats, per-clip metadata and the split. docs/datasets.md lists every array.
#include <cstdio>
#include <string>

#include "cli/command_registry.h"
#include "kinematics/dataset.h"

namespace {

using namespace mf::kin;

void add_export(CLI::App& app) {
  auto* cmd = app.add_subcommand("export", "Write a dataset file as NumPy .npz (one array per clip plus layout and stats)");
  static std::string dataset, npz, part = "all", category;
  static bool stored = false, no_raw = false;
  cmd->add_option("DATASET", dataset, "dataset file (moreflow prepare / build_skeleton_dataset)")->required();
  cmd->add_option("--npz", npz, "output .npz path (written atomically)")->required();
  cmd->add_option("--split", part, "only clips of this split part: all, source, target, eval, train, unassigned")
      ->default_val("all");
  cmd->add_option("--category", category, "only clips with this category tag (e.g. locomotion, upper-body)");
  cmd->add_flag("--store", stored, "do not compress the members (np.savez instead of np.savez_compressed)");
  cmd->add_flag("--no-raw", no_raw, "leave out the raw pose tracks");
  cmd->callback([] {
    const Dataset d = Dataset::load(dataset);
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
