// libFuzzer target: dataset files (kinematics/dataset/dataset.h Dataset::load), the input as
// given and re-sealed (fuzz_support.h: length and checksums fixed, so mutations reach the META
// JSON and CLIP sections). A bad file must throw DatasetError naming the file; anything else is
// a finding. A file that loads is also summarised (print_dataset_summary).
#include <cstdint>
#include <cstdio>

#include "fuzz_support.h"
#include "kinematics/dataset/dataset.h"

namespace {
void load(const std::string& path) {
  try {
    const mf::kin::Dataset d = mf::kin::Dataset::load(path);
    static std::FILE* devnull = std::fopen("/dev/null", "w");
    mf::kin::print_dataset_summary(d, devnull, true);
  } catch (const mf::kin::DatasetError&) {
  }
}
}  // namespace

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  mf::fuzz::read_as_given_and_sealed("fuzz.mfds", data, size, mf::fuzz::sealed_framed_file, load);
  return 0;
}
