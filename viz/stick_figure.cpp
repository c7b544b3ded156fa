// Motion -> world positions of every body (stick_figure.h).
#include "viz/stick_figure.h"

#include <cctype>
#include <stdexcept>

#include "kinematics/character/mjcf_character.h"

namespace mf::viz {

namespace {

std::string lower(const std::string& s) {
  std::string out = s;
  for (char& c : out) c = static_cast<char>(std::tolower(static_cast<unsigned char>(c)));
  return out;
}

// True when `name` (lower case) holds `letter` ('l' or 'r') as a whole token: separated by
// '_', '-', '.', ' ' or a digit, or as the second letter of a two-letter leg token (fl, hl, rl).
bool has_side_token(const std::string& name, char letter) {
  const auto sep = [](char c) { return c == '_' || c == '-' || c == '.' || c == ' ' || std::isdigit(static_cast<unsigned char>(c)); };
  size_t i = 0;
  while (i < name.size()) {
    while (i < name.size() && sep(name[i])) ++i;
    size_t j = i;
    while (j < name.size() && !sep(name[j])) ++j;
    const std::string tok = name.substr(i, j - i);
    if (tok.size() == 1 && tok[0] == letter) return true;
    // Quadruped legs: fl/fr (front), hl/hr (hind), rl/rr (rear: the second letter is the side).
    if (tok.size() == 2 && (tok[0] == 'f' || tok[0] == 'h' || tok[0] == 'r' || tok[0] == 'b') && tok[1] == letter) return true;
    i = j;
  }
  return false;
}

}  // namespace

std::string body_side(const std::string& name) {
  const std::string n = lower(name);
  const bool left = n.find("left") != std::string::npos || has_side_token(n, 'l');
  const bool right = n.find("right") != std::string::npos || has_side_token(n, 'r');
  if (left && !right) return "left";
  if (right && !left) return "right";
  return "centre";
}

StickFigure sample_stick_figure(const kin::Character& character, const kin::Motion& motion, const std::string& label,
                                const std::string& file) {
  if (motion.frames.empty()) throw std::invalid_argument("sample_stick_figure: " + label + " motion has no frames");
  StickFigure fig;
  fig.label = label;
  fig.character = character.name();
  fig.file = file;
  fig.bodies = character.body_names();
  fig.parent = character.body_parent();
  for (const std::string& b : fig.bodies) fig.side.push_back(body_side(b));
  fig.fps = motion.fps;
  fig.frames = static_cast<int>(motion.frames.size());
  const int nb = character.num_bodies();
  fig.positions.resize(static_cast<size_t>(fig.frames) * nb * 3);
  fig.rotations.resize(static_cast<size_t>(fig.frames) * nb * 4);
  kin::BodyFrames frames;
  for (int f = 0; f < fig.frames; ++f) {
    const kin::Pose& pose = motion.frames[f];
    if (static_cast<int>(pose.joint_values.size()) != character.num_joint_values())
      throw std::invalid_argument("sample_stick_figure: " + label + " frame " + std::to_string(f) + " has " +
                                  std::to_string(pose.joint_values.size()) + " joint values, character '" +
                                  character.name() + "' expects " + std::to_string(character.num_joint_values()));
    character.forward_kinematics(pose, frames);
    float* out = fig.positions.data() + static_cast<size_t>(f) * nb * 3;
    for (int b = 0; b < nb; ++b)
      for (int k = 0; k < 3; ++k) out[3 * b + k] = static_cast<float>(frames.position[b][k]);
    float* rot = fig.rotations.data() + static_cast<size_t>(f) * nb * 4;
    for (int b = 0; b < nb; ++b) {
      const Eigen::Quaterniond q = frames.rotation[b].normalized();
      rot[4 * b] = static_cast<float>(q.w());
      rot[4 * b + 1] = static_cast<float>(q.x());
      rot[4 * b + 2] = static_cast<float>(q.y());
      rot[4 * b + 3] = static_cast<float>(q.z());
    }
  }
  return fig;
}

bool attach_robot_geometry(StickFigure& fig, const kin::Character& character, const RobotGeometryOptions& options) {
  const auto* mjcf = dynamic_cast<const kin::MjcfCharacter*>(&character);
  if (!mjcf) return false;
  fig.geometry = robot_geometry(*mjcf, options);
  return true;
}

}  // namespace mf::viz
