// libFuzzer target: MJCF text through the 2.2.2 rewrite (kinematics/formats/mjcf_rewrite.h) and
// MuJoCo's compiler (kinematics/character/mjcf_model.h MjcfModel::load_text). Relative asset
// and include paths resolve against assets/models. A malformed model must throw MjcfError;
// anything else is a finding. A model that loads also runs forward kinematics once.
#include <cstdint>
#include <string_view>

#include "fuzz_support.h"
#include "kinematics/character/mjcf_model.h"

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  static const std::string base = mf::fuzz::source_path("assets/models");
  const std::string_view xml(reinterpret_cast<const char*>(data), size);
  mf::kin::MjcfLoadOptions options;
  options.print_warnings = false;
  try {
    const mf::kin::MjcfModel m = mf::kin::MjcfModel::load_text(xml, "fuzz.xml", base, options);
    mf::kin::MjcfData d(m);
    mf::kin::mjcf_kinematics(m, d);
  } catch (const mf::kin::MjcfError&) {
  }
  return 0;
}
