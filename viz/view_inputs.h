// What `moreflow view` reads: a motion file for a character (BVH for skeleton characters, qpos
// CSV for MJCF ones), and, when the user names no source character, a guess from the file:
// a .bvh is the built-in human; a .csv is the built-in robot whose qpos columns its header
// lists (small-humanoid, quadruped-arm, then t1 and spot when their models are found).
#pragma once
#include <string>

#include "kinematics/character/character.h"
#include "kinematics/character/spec.h"

namespace mf::viz {

// The motion in `path` for the loaded character. Throws std::runtime_error naming the file for
// a file kind the character cannot read (e.g. a .bvh for a robot), and passes on the readers'
// own errors (file and line).
kin::Motion read_view_motion(const kin::LoadedCharacter& lc, const std::string& path);

// The built-in character name for a motion file (see above). Throws std::runtime_error naming
// the file when the extension is neither .bvh nor .csv, or no built-in robot has the CSV's
// columns (then --source-character is needed).
std::string infer_motion_character(const std::string& path, const kin::SpecSearchPaths& search);

}  // namespace mf::viz
