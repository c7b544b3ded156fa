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
  static const std::string path = mf::fuzz::scratch_path("fuzz.ckpt");
  mf::fuzz::write_file(path, data, size);
  load(path);
  const std::string sealed = mf::fuzz::sealed_framed_file(data, size);
  mf::fuzz::write_file(path, sealed.data(), sealed.size());
  load(path);
  return 0;
}
