// libFuzzer target: flow config JSON (flow/config.h load_flow_config). A bad config must throw
// std::invalid_argument naming the file and field; anything else is a finding.
#include <cstdint>
#include <stdexcept>

#include "flow/config.h"
#include "fuzz_support.h"

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  static const std::string path = mf::fuzz::scratch_path("fuzz_flow.json");
  mf::fuzz::write_file(path, data, size);
  try {
    mf::flow::load_flow_config(path);
  } catch (const std::invalid_argument&) {
  }
  return 0;
}
