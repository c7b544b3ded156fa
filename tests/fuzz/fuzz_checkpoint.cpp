// libFuzzer target: checkpoints (nn/checkpoint.h load_checkpoint), the input as given and
// re-sealed (fuzz_support.h), so mutations reach the sections. A bad file must throw
// CheckpointError naming the file; anything else is a finding.
#include <cstdint>

#include "fuzz_support.h"
#include "nn/checkpoint.h"

namespace {
void load(const std::string& path) {
  try {
    mf::load_checkpoint(path);
  } catch (const mf::CheckpointError&) {
  }
}
}  // namespace

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  mf::fuzz::read_as_given_and_sealed("fuzz.ckpt", data, size, mf::fuzz::sealed_framed_file, load);
  return 0;
}
