#include "kinematics/character/character.h"

namespace mf::kin {
int Character::body_index(const std::string& name) const {
  const auto& names = body_names();
  for (size_t i = 0; i < names.size(); ++i)
    if (names[i] == name) return static_cast<int>(i);
  return -1;
}

const char* motion_file_extension(MotionFileFormat format) {
  return format == MotionFileFormat::Bvh ? ".bvh" : ".csv";
}

const char* motion_file_format_name(MotionFileFormat format) {
  return format == MotionFileFormat::Bvh ? "BVH" : "qpos CSV";
}

}  // namespace mf::kin
