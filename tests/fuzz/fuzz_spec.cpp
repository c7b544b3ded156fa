// libFuzzer target: character spec JSON (kinematics/character/spec.h read_character_spec, then
// load_character, which builds the character from its BVH or MJCF source). The input is the
// spec file; relative source paths resolve against assets/characters, so the seeds' sources
// load. A bad spec must throw SpecError (or the source's BvhError / MjcfError, naming that
// file); anything else is a finding.
#include <cstdint>

#include "fuzz_support.h"
#include "kinematics/character/spec.h"
#include "kinematics/formats/bvh.h"
#include "kinematics/formats/mjcf_rewrite.h"

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  static const std::string path = mf::fuzz::scratch_path("fuzz_spec.json");
  static const mf::kin::SpecSearchPaths search{{mf::fuzz::source_path("assets/characters")}};
  mf::fuzz::write_file(path, data, size);
  try {
    const mf::kin::CharacterSpec spec = mf::kin::read_character_spec(path, search);
    mf::kin::load_character(spec);
  } catch (const mf::kin::SpecError&) {
  } catch (const mf::kin::BvhError&) {
  } catch (const mf::kin::MjcfError&) {
  }
  return 0;
}
