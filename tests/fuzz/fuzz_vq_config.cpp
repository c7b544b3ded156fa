// libFuzzer target: tokenizer (VQ-VAE) config JSON (vq/config.h load_vq_config) for the human
// character. A bad config must throw std::invalid_argument naming the file and field; anything
// else is a finding.
#include <cstdint>
#include <stdexcept>

#include "fuzz_support.h"
#include "vq/config.h"

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  static const std::string path = mf::fuzz::scratch_path("fuzz_vq.json");
  mf::fuzz::write_file(path, data, size);
  try {
    mf::vq::load_vq_config(path, "human");
  } catch (const std::invalid_argument&) {
  }
  return 0;
}
