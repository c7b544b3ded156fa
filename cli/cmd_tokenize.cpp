// `moreflow tokenize --tokenizer RUN_DIR --motion FILE [--json]`: prints a clip's tokens (one
// per 4 frames at down_t 2), from the tokenizer's latest checkpoint (vq/motion_io.h).
#include <cstdio>
#include <string>
#include <vector>

#include "cli/command_registry.h"
#include "vq/motion_io.h"

namespace {

void add_tokenize(CLI::App& app) {
  auto* cmd = app.add_subcommand("tokenize", "Print the tokens of a motion clip");
  static std::string run_dir, motion_path;
  static std::vector<std::string> roots;
  static bool json = false;
  cmd->add_option("--tokenizer", run_dir, "train-vq run directory or checkpoint file")->required();
  cmd->add_option("--motion", motion_path, "motion: .bvh for skeleton characters, qpos .csv for MJCF ones")->required();
  cmd->add_option("--models-root", roots, "folder to resolve the spec's model paths against (repeatable)");
  cmd->add_flag("--json", json, "print {\"tokens\": [...], ...} instead of one line of numbers");
  cmd->callback([] {
    const mf::vq::LoadedTokenizer tok = mf::vq::load_tokenizer(run_dir);
    const auto search = mf::kin::search_paths_with_env(std::vector<std::filesystem::path>(roots.begin(), roots.end()));
    const mf::kin::LoadedCharacter lc = mf::vq::load_tokenizer_character(tok, search);
    const mf::kin::Motion m = mf::vq::read_character_motion(lc, motion_path, mf::vq::tokenizer_fps(tok));
    const mf::IndexTensor codes = tok.model->encode(mf::vq::tokenizer_input(tok, lc, m, motion_path));
    std::string out;
    for (int64_t i = 0; i < codes.numel(); ++i) out += (i ? (json ? ", " : " ") : "") + std::to_string(codes.data()[i]);
    if (json)
      std::printf("{\"motion\": \"%s\", \"frames\": %zu, \"tokens_per_frame\": %.4f, \"tokens\": [%s]}\n", motion_path.c_str(),
                  m.frames.size(), 1.0 / double(tok.model->arch.downsample_factor()), out.c_str());
    else
      std::printf("%s\n", out.c_str());
  });
}

}  // namespace

MF_REGISTER_COMMAND(add_tokenize);
