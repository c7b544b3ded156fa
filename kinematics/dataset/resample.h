// Resampling a motion to another frame rate (30 fps by default): linear interpolation for
// positions and hinge/slide values, slerp for the root rotation and ball joints. Output frame k
// sits at time k / target_fps and the clip keeps its duration (the last output frame is the
// last one at or before the input's end).
#pragma once
#include "kinematics/character/character.h"

namespace mf::kin {

// Throws std::invalid_argument for a non-positive fps or poses with the wrong number of values.
Motion resample_motion(const Character& character, const Motion& motion, double target_fps = 30.0);

// One pose between two others: a at alpha = 0, b at alpha = 1.
Pose interpolate_pose(const Character& character, const Pose& a, const Pose& b, double alpha);

}  // namespace mf::kin
