// libFuzzer target: BVH text (kinematics/formats/bvh.h parse_bvh). A malformed file must throw
// BvhError; anything else (another exception, a crash, a sanitizer report) is a finding. A file
// that parses is also formatted and parsed again (the writer's round trip) and run through
// forward kinematics on its first frame.
#include <cstdint>
#include <string_view>
#include <vector>

#include "kinematics/formats/bvh.h"

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  const std::string_view text(reinterpret_cast<const char*>(data), size);
  try {
    const mf::kin::Bvh b = mf::kin::parse_bvh(text, "fuzz.bvh");
    if (b.num_frames > 0) {
      std::vector<Eigen::Vector3d> pos;
      std::vector<Eigen::Quaterniond> rot;
      mf::kin::bvh_forward_kinematics(b, b.frame(0), pos, rot);
    }
    mf::kin::bvh_skeleton_extent(b);
    mf::kin::parse_bvh(mf::kin::format_bvh(b), "fuzz.bvh (formatted)");
  } catch (const mf::kin::BvhError&) {
  }
  return 0;
}
