// `moreflow reconstruct --tokenizer RUN_DIR --motion FILE --out FILE`: tokenizes a clip, decodes
// the tokens and writes the decoded motion (BVH for skeleton characters, qpos CSV for MJCF
// ones) so it can be compared with the input; prints the tokens' count and the clip's MPJPE.
#include <cstdio>
#include <memory>
#include <string>
#include <vector>

#include "cli/command_registry.h"
#include "vq/motion_io.h"

namespace {

struct ReconstructArgs {
  std::string run_dir;
  std::string motion_path;
  std::string out;
  std::vector<std::string> roots;
};

void run_reconstruct(const ReconstructArgs& a) {
  const mf::vq::LoadedTokenizer tok = mf::vq::load_tokenizer(a.run_dir);
  const auto search = mf::kin::search_paths_with_env(std::vector<std::filesystem::path>(a.roots.begin(), a.roots.end()));
  const mf::kin::LoadedCharacter lc = mf::vq::load_tokenizer_character(tok, search);
  const mf::kin::Motion m = mf::vq::read_character_motion(lc, a.motion_path, mf::vq::tokenizer_fps(tok));
  const mf::vq::Reconstruction r = mf::vq::reconstruct_motion(tok, lc, m, a.motion_path);
  mf::vq::write_character_motion(lc, r.motion, a.out);
  std::printf("%s: %zu frames -> %lld tokens -> %s (%zu frames), MPJPE %.2f mm\n", a.motion_path.c_str(), m.frames.size(),
              (long long)r.codes.numel(), a.out.c_str(), r.motion.frames.size(), r.mpjpe_mm);
}

void add_reconstruct(CLI::App& app) {
  auto [cmd, a] = mf::cli::add_command<ReconstructArgs>(
      app, "reconstruct", "Decode a clip's tokens back to motion (BVH or qpos CSV)", run_reconstruct);
  cmd->add_option("--tokenizer", a->run_dir, "train-vq run directory or checkpoint file")->required();
  cmd->add_option("--motion", a->motion_path, "motion: .bvh for skeleton characters, qpos .csv for MJCF ones")->required();
  cmd->add_option("--out", a->out, "decoded motion: .bvh (skeleton characters) or .csv (MJCF characters)")->required();
  cmd->add_option("--models-root", a->roots, "folder to resolve the spec's model paths against (repeatable)");
}

}  // namespace

MF_REGISTER_COMMAND(add_reconstruct);
