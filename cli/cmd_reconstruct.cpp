// `moreflow reconstruct --tokenizer RUN_DIR --motion FILE --out FILE`: tokenizes a clip, decodes
// the tokens and writes the decoded motion (BVH for skeleton characters, qpos CSV for MJCF
// ones) so it can be compared with the input; prints the tokens' count and the clip's MPJPE.
#include <cstdio>
#include <string>
#include <vector>

#include "cli/command_registry.h"
#include "vq/motion_io.h"

namespace {

void add_reconstruct(CLI::App& app) {
  auto* cmd = app.add_subcommand("reconstruct", "Decode a clip's tokens back to motion (BVH or qpos CSV)");
  static std::string run_dir, motion_path, out;
  static std::vector<std::string> roots;
  cmd->add_option("--tokenizer", run_dir, "train-vq run directory or checkpoint file")->required();
  cmd->add_option("--motion", motion_path, "motion: .bvh for skeleton characters, qpos .csv for MJCF ones")->required();
  cmd->add_option("--out", out, "decoded motion: .bvh (skeleton characters) or .csv (MJCF characters)")->required();
  cmd->add_option("--models-root", roots, "folder to resolve the spec's model paths against (repeatable)");
  cmd->callback([] {
    const mf::vq::LoadedTokenizer tok = mf::vq::load_tokenizer(run_dir);
    const auto search = mf::kin::search_paths_with_env(std::vector<std::filesystem::path>(roots.begin(), roots.end()));
    const mf::kin::LoadedCharacter lc = mf::vq::load_tokenizer_character(tok, search);
    const mf::kin::Motion m = mf::vq::read_character_motion(lc, motion_path, mf::vq::tokenizer_fps(tok));
    const mf::vq::Reconstruction r = mf::vq::reconstruct_motion(tok, lc, m, motion_path);
    mf::vq::write_character_motion(lc, r.motion, out);
    std::printf("%s: %zu frames -> %lld tokens -> %s (%zu frames), MPJPE %.2f mm\n", motion_path.c_str(), m.frames.size(),
                (long long)r.codes.numel(), out.c_str(), r.motion.frames.size(), r.mpjpe_mm);
  });
}

}  // namespace

MF_REGISTER_COMMAND(add_reconstruct);
