// A motion sampled as world positions for drawing: per frame, the world position of every body
// of the character (BVH joints of a skeleton character through its own FK; MJCF bodies, and
// the sites a spec turns into bodies, through MuJoCo's FK), and the bones to draw between them
// (each non-root body to its parent body), plus, for an MJCF character, the body rotations and
// the robot's own geometry (robot_geometry.h) so that the page can draw the robot itself
// instead of its sticks. This is what the viewer page plays; it knows nothing of HTML.
//
// Conventions: the character's world frame (Z up, X forward, metres); positions are float, the
// viewer's precision (well below a millimetre at the sizes involved).
#pragma once
#include <optional>
#include <string>
#include <vector>

#include "kinematics/character/character.h"
#include "viz/robot_geometry.h"

namespace mf::viz {

struct StickFigure {
  std::string label;                // "source", "target", ...
  std::string character;            // the character's name
  std::string file;                 // the motion file's name (shown on the page; may be empty)
  std::vector<std::string> bodies;  // [num_bodies] body names, body 0 is the root
  std::vector<int> parent;          // [num_bodies] parent body, -1 for the root: bones are parent -> body
  std::vector<std::string> side;    // [num_bodies] "left", "right" or "centre" (colour on the page)
  double fps = 30.0;
  int frames = 0;
  std::vector<float> positions;     // [frames, num_bodies, 3] world x, y, z in metres, row-major
  std::vector<float> rotations;     // [frames, num_bodies, 4] world rotation (w, x, y, z), row-major
  std::optional<RobotGeometry> geometry;  // set by attach_robot_geometry: draw these, not sticks

  int num_bodies() const { return static_cast<int>(bodies.size()); }
  const float* at(int frame, int body) const { return positions.data() + (static_cast<size_t>(frame) * bodies.size() + body) * 3; }
};

// Forward kinematics of every frame of `motion` (no resampling). Throws std::invalid_argument
// when the motion is empty or a pose has the wrong number of joint values for the character.
StickFigure sample_stick_figure(const kin::Character& character, const kin::Motion& motion, const std::string& label,
                                const std::string& file = "");

// For an MJCF character: sets fig.geometry from the compiled model (robot_geometry.h) and
// returns true; for any other character (a BVH skeleton) leaves the figure as sticks and
// returns false.
bool attach_robot_geometry(StickFigure& fig, const kin::Character& character, const RobotGeometryOptions& options = {});

// Which side a body is on, from its name: "left" for names such as Hand_L, left_hip, l_knee,
// LeftArm, fl_hip (front left), "right" likewise, "centre" otherwise.
std::string body_side(const std::string& name);

}  // namespace mf::viz
