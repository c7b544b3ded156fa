// `moreflow tokenize --tokenizer RUN_DIR --motion FILE [--json]`: prints a clip's tokens (one
// per 4 frames at down_t 2), from the tokenizer's latest checkpoint (vq/motion_io.h).
#include <cstdio>
#include <memory>
#include <string>
#include <vector>

#include "cli/command_registry.h"
#include "vq/motion_io.h"

namespace {

struct TokenizeArgs {
  std::string run_dir;
  std::string motion_path;
  std::vector<std::string> roots;
  bool json = false;
};

void run_tokenize(const TokenizeArgs& a) {
  const mf::vq::LoadedTokenizer tok = mf::vq::load_tokenizer(a.run_dir);
  const auto search = mf::kin::search_paths_with_env(std::vector<std::filesystem::path>(a.roots.begin(), a.roots.end()));
  const mf::kin::LoadedCharacter lc = mf::vq::load_tokenizer_character(tok, search);
  const mf::kin::Motion m = mf::vq::read_character_motion(lc, a.motion_path, mf::vq::tokenizer_fps(tok));
  const mf::IndexTensor codes = tok.model->encode(mf::vq::tokenizer_input(tok, lc, m, a.motion_path));
  std::string out;
  for (int64_t i = 0; i < codes.numel(); ++i) out += (i ? (a.json ? ", " : " ") : "") + std::to_string(codes.data()[i]);
  if (a.json)
    std::printf("{\"motion\": \"%s\", \"frames\": %zu, \"tokens_per_frame\": %.4f, \"tokens\": [%s]}\n", a.motion_path.c_str(),
                m.frames.size(), 1.0 / double(tok.model->arch.downsample_factor()), out.c_str());
  else
    std::printf("%s\n", out.c_str());
}

void add_tokenize(CLI::App& app) {
  auto [cmd, a] = mf::cli::add_command<TokenizeArgs>(
      app, "tokenize", "Print the tokens of a motion clip", run_tokenize);
  cmd->add_option("--tokenizer", a->run_dir, "train-vq run directory or checkpoint file")->required();
  cmd->add_option("--motion", a->motion_path, "motion: .bvh for skeleton characters, qpos .csv for MJCF ones")->required();
  cmd->add_option("--models-root", a->roots, "folder to resolve the spec's model paths against (repeatable)");
  cmd->add_flag("--json", a->json, "print {\"tokens\": [...], ...} instead of one line of numbers");
}

}  // namespace

MF_REGISTER_COMMAND(add_tokenize);
