// libFuzzer target: qpos CSV motions (kinematics/character/qpos_csv.h read_qpos_csv) for the
// small humanoid model (assets/models/small_humanoid.xml, loaded once). A bad file must throw
// MjcfError naming the file and line; anything else is a finding.
#include <cstdint>
#include <sstream>
#include <string>

#include "fuzz_support.h"
#include "kinematics/character/qpos_csv.h"

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  static const mf::kin::MjcfModel model = [] {
    mf::kin::MjcfLoadOptions o;
    o.print_warnings = false;
    return mf::kin::MjcfModel::load_file(mf::fuzz::source_path("assets/models/small_humanoid.xml"), o);
  }();
  std::istringstream in(std::string(reinterpret_cast<const char*>(data), size));
  try {
    mf::kin::read_qpos_csv(in, "fuzz.csv", model);
  } catch (const mf::kin::MjcfError&) {
  }
  return 0;
}
