// libFuzzer target: `moreflow retarget --stream` input lines (flow/stream_input.h, the parser
// the CLI calls). The first byte picks the input character (even: human, a BVH skeleton; odd:
// small-humanoid, an MJCF model); the rest is stdin, split into lines like std::getline. A bad
// frame line must throw std::runtime_error naming "stdin line N"; anything else is a finding.
#include <cstdint>
#include <sstream>
#include <stdexcept>
#include <string>

#include "flow/stream_input.h"
#include "fuzz_support.h"

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  static const mf::kin::LoadedCharacter human =
      mf::kin::load_character(mf::fuzz::source_path("assets/characters/human.json"));
  static const mf::kin::LoadedCharacter robot =
      mf::kin::load_character(mf::fuzz::source_path("assets/characters/small-humanoid.json"));
  if (size == 0) return 0;
  const mf::kin::LoadedCharacter& lc = data[0] % 2 ? robot : human;
  std::istringstream in(std::string(reinterpret_cast<const char*>(data) + 1, size - 1));
  std::string line;
  int64_t lineno = 0;
  while (std::getline(in, line)) {
    ++lineno;
    if (!mf::flow::is_stream_frame_line(line)) continue;
    try {
      mf::flow::parse_stream_frame_line(lc, line, lineno);
    } catch (const std::runtime_error&) {
    }
  }
  return 0;
}
