// The retargeting options `moreflow retarget` and `moreflow eval` both take (RetargetOptions,
// flow/retarget.h): --candidates K and --stitch with its modes. Each command words its own help
// (eval's apply to its flow rows) and sets --stitch's default itself (eval takes a list).
#pragma once
#include <string>
#include <vector>

#include <CLI/CLI.hpp>

namespace mf::cli {

// The --stitch modes, as parse_stitching (flow/retarget.h) reads them.
inline const std::vector<std::string> kStitchingNames = {"tokens", "tokens-one-pass", "crossfade"};

// --candidates K: token proposals decoded per window (>= 1, default 1).
inline CLI::Option* add_candidates_option(CLI::App* cmd, int& candidates, const std::string& help) {
  return cmd->add_option("--candidates", candidates, help)->default_val(1)->check(CLI::PositiveNumber);
}

// --stitch: one of kStitchingNames (a std::string, or a list of them with a delimiter).
template <class Stitching>
CLI::Option* add_stitch_option(CLI::App* cmd, Stitching& stitching, const std::string& help) {
  return cmd->add_option("--stitch", stitching, help)->check(CLI::IsMember(kStitchingNames));
}

}  // namespace mf::cli
