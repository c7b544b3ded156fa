// Robot motions in the moreflow, GMR and BeyondMimic layouts (see robot_layouts.h).
#include "kinematics/character/robot_layouts.h"

#include <charconv>
#include <cmath>
#include <fstream>
#include <stdexcept>
#include <vector>

#include "core/binary_io.h"
#include "kinematics/character/qpos_csv.h"
#include "kinematics/character/qpos_npz.h"
#include "kinematics/formats/npz.h"
#include "kinematics/formats/pickle.h"

namespace mf::kin {

namespace {

bool ends_with(const std::string& s, const std::string& suffix) {
  return s.size() >= suffix.size() && s.compare(s.size() - suffix.size(), suffix.size(), suffix) == 0;
}

[[noreturn]] void no_file(const std::string& path, RobotLayout layout, const char* which) {
  throw std::invalid_argument(path + ": the " + std::string(robot_layout_name(layout)) + " layout writes " + which +
                              " files (docs/kinematics.md \"Robot motion layouts\")");
}

// The GMR arrays of a motion: root_pos [T, 3], root_rot [T, 4] x y z w, dof_pos [T, J],
// local_body_pos [T, B, 3] = R_root^T (p_b - p_root).
struct GmrArrays {
  int T = 0, J = 0, B = 0;
  std::vector<double> root_pos, root_rot, dof_pos, local_body_pos;
};

GmrArrays gmr_arrays(const MjcfCharacter& character, const Motion& motion, const std::string& path) {
  require_free_root_and_hinges(character, "write_robot_motion(gmr)", path);
  GmrArrays g;
  const int nq = character.model().nq();
  g.T = static_cast<int>(motion.frames.size());
  g.J = nq - 7;
  g.B = character.num_bodies();
  if (g.T == 0) throw std::invalid_argument("write_robot_motion(gmr): " + path + ": the motion has no frames");
  g.root_pos.resize(size_t(g.T) * 3);
  g.root_rot.resize(size_t(g.T) * 4);
  g.dof_pos.resize(size_t(g.T) * g.J);
  g.local_body_pos.resize(size_t(g.T) * g.B * 3);
  std::vector<double> q(nq);
  BodyFrames frames;
  for (int t = 0; t < g.T; ++t) {
    character.pose_to_qpos(motion.frames[t], q.data());
    for (int k = 0; k < 3; ++k) g.root_pos[size_t(t) * 3 + k] = q[k];
    // qpos w x y z -> x y z w
    for (int k = 0; k < 4; ++k) g.root_rot[size_t(t) * 4 + k] = q[3 + (k + 1) % 4];
    for (int k = 0; k < g.J; ++k) g.dof_pos[size_t(t) * g.J + k] = q[7 + k];
    character.forward_kinematics_qpos(q.data(), frames);
    const Eigen::Matrix3d Rt = frames.rotation[0].normalized().toRotationMatrix().transpose();
    for (int b = 0; b < g.B; ++b) {
      const Eigen::Vector3d local = Rt * (frames.position[b] - frames.position[0]);
      for (int k = 0; k < 3; ++k) g.local_body_pos[(size_t(t) * g.B + b) * 3 + k] = local[k];
    }
  }
  return g;
}

void write_gmr_pickle(const std::string& path, const MjcfCharacter& character, const Motion& motion) {
  const GmrArrays g = gmr_arrays(character, motion, path);
  PickleDict d;
  // GMR writes its --motion_fps int; a rate that is not a whole number stays a float
  if (motion.fps == std::round(motion.fps) && std::fabs(motion.fps) < 1e9)
    d.add_int("fps", static_cast<int64_t>(motion.fps));
  else
    d.add_float("fps", motion.fps);
  d.add_array("root_pos", g.root_pos.data(), {g.T, 3});
  d.add_array("root_rot", g.root_rot.data(), {g.T, 4});
  d.add_array("dof_pos", g.dof_pos.data(), {g.T, g.J});
  d.add_array("local_body_pos", g.local_body_pos.data(), {g.T, g.B, 3});
  d.add_strings("link_body_list", character.body_names());
  write_pickle(path, d);
}

void write_gmr_npz(const std::string& path, const MjcfCharacter& character, const Motion& motion) {
  const GmrArrays g = gmr_arrays(character, motion, path);
  NpzWriter w(path);
  w.add("fps", &motion.fps, {});
  w.add("root_pos", g.root_pos.data(), {g.T, 3});
  w.add("root_rot", g.root_rot.data(), {g.T, 4});
  w.add("dof_pos", g.dof_pos.data(), {g.T, g.J});
  w.add("local_body_pos", g.local_body_pos.data(), {g.T, g.B, 3});
  w.add_strings("link_body_list", character.body_names());
  w.finish();
}

void append_number(std::string& s, double v) {
  char buf[32];
  const auto r = std::to_chars(buf, buf + sizeof(buf), v);  // shortest round-trip form
  s.append(buf, r.ptr);
}

// x y z qx qy qz qw joints..., one line per frame, no header.
void write_beyondmimic_csv(const std::string& path, const MjcfCharacter& character, const Motion& motion) {
  require_free_root_and_hinges(character, "write_robot_motion(beyondmimic)", path);
  const int nq = character.model().nq();
  std::vector<double> q(nq);
  std::string text;
  for (const Pose& pose : motion.frames) {
    character.pose_to_qpos(pose, q.data());
    for (int c = 0; c < nq; ++c) {
      // columns 3..6: qpos w x y z -> x y z w
      const int k = c >= 3 && c < 7 ? 3 + (c - 3 + 1) % 4 : c;
      if (c) text += ',';
      append_number(text, q[k]);
    }
    text += '\n';
  }
  io::AtomicFileWriter w(path);
  w.write(text.data(), text.size());
  w.commit();
}

}  // namespace

RobotLayout parse_robot_layout(const std::string& name) {
  if (name == "moreflow") return RobotLayout::Moreflow;
  if (name == "gmr") return RobotLayout::Gmr;
  if (name == "beyondmimic" || name == "beyond-mimic") return RobotLayout::BeyondMimic;
  throw std::invalid_argument("unknown motion layout '" + name + "' (expected moreflow, gmr or beyondmimic)");
}

const char* robot_layout_name(RobotLayout layout) {
  switch (layout) {
    case RobotLayout::Moreflow: return "moreflow";
    case RobotLayout::Gmr: return "gmr";
    case RobotLayout::BeyondMimic: return "beyondmimic";
  }
  return "?";
}

RobotLayout default_robot_layout(const std::string& path) {
  return ends_with(path, ".pkl") ? RobotLayout::Gmr : RobotLayout::Moreflow;
}

void write_robot_motion(const std::string& path, const MjcfCharacter& character, const Motion& motion, RobotLayout layout) {
  const bool npz = ends_with(path, ".npz"), csv = ends_with(path, ".csv"), pkl = ends_with(path, ".pkl");
  switch (layout) {
    case RobotLayout::Moreflow:
      if (npz) return write_qpos_npz(path, character, motion);
      if (csv) return write_motion_qpos_csv(path, character, motion);
      no_file(path, layout, ".npz or .csv");
    case RobotLayout::Gmr:
      if (pkl) return write_gmr_pickle(path, character, motion);
      if (npz) return write_gmr_npz(path, character, motion);
      no_file(path, layout, ".pkl or .npz");
    case RobotLayout::BeyondMimic:
      if (csv) return write_beyondmimic_csv(path, character, motion);
      if (npz) return write_qpos_npz(path, character, motion);
      no_file(path, layout, ".csv or .npz");
  }
}

Motion read_beyondmimic_csv(const std::string& path, const MjcfCharacter& character, double fps) {
  require_free_root_and_hinges(character, "read_beyondmimic_csv", path);
  if (!(fps > 0)) throw std::invalid_argument("read_beyondmimic_csv: " + path + ": fps must be positive");
  std::ifstream in(path, std::ios::binary);
  if (!in) throw std::invalid_argument("read_beyondmimic_csv: cannot open " + path);
  const int nq = character.model().nq();
  Motion m;
  m.fps = fps;
  std::vector<double> row(nq), q(nq);
  std::string line;
  for (int lineno = 1; std::getline(in, line); ++lineno) {
    if (!line.empty() && line.back() == '\r') line.pop_back();
    if (line.find_first_not_of(" \t") == std::string::npos) continue;
    const char* p = line.data();
    const char* end = p + line.size();
    int n = 0;
    for (;; ++n) {
      while (p < end && (*p == ' ' || *p == '\t')) ++p;
      double v = 0;
      const auto r = std::from_chars(p, end, v);
      if (r.ec != std::errc() || n >= nq)
        throw std::invalid_argument("read_beyondmimic_csv: " + path + " line " + std::to_string(lineno) +
                                    (n >= nq ? ": more than " + std::to_string(nq) + " fields"
                                             : ": field " + std::to_string(n + 1) + " is not a number"));
      row[n] = v;
      p = r.ptr;
      while (p < end && (*p == ' ' || *p == '\t')) ++p;
      if (p == end) break;
      if (*p != ',')
        throw std::invalid_argument("read_beyondmimic_csv: " + path + " line " + std::to_string(lineno) + ": field " +
                                    std::to_string(n + 1) + " is not a number");
      ++p;
    }
    if (n + 1 != nq)
      throw std::invalid_argument("read_beyondmimic_csv: " + path + " line " + std::to_string(lineno) + ": " +
                                  std::to_string(n + 1) + " fields, " + character.name() + " needs " + std::to_string(nq) +
                                  " (x y z qx qy qz qw and " + std::to_string(nq - 7) + " joints)");
    for (int c = 0; c < nq; ++c) q[c] = row[c];
    for (int k = 0; k < 4; ++k) q[3 + (k + 1) % 4] = row[3 + k];  // x y z w -> qpos w x y z
    m.frames.push_back(character.qpos_to_pose(q.data()));
  }
  return m;
}

}  // namespace mf::kin
