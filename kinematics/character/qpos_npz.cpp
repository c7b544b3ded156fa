// write_qpos_npz: a robot motion as the .npz of qpos_npz.h.
#include "kinematics/character/qpos_npz.h"

#include <algorithm>
#include <stdexcept>
#include <vector>

#include "kinematics/character/qpos_csv.h"
#include "kinematics/formats/npz.h"

namespace mf::kin {

namespace {

// d x / dt of x [T, n] row-major: (x[t+1] - x[t-1]) / 2 dt inside, one-sided differences at the ends.
std::vector<double> time_derivative(const std::vector<double>& x, int T, int n, double fps) {
  std::vector<double> d(x.size(), 0.0);
  if (T < 2) return d;
  for (int t = 0; t < T; ++t) {
    const int a = t == 0 ? 0 : t - 1, b = t == T - 1 ? T - 1 : t + 1;
    const double scale = fps / (b - a);
    for (int k = 0; k < n; ++k) d[size_t(t) * n + k] = (x[size_t(b) * n + k] - x[size_t(a) * n + k]) * scale;
  }
  return d;
}

// Axis-angle vector of q (the shortest rotation: w >= 0).
Eigen::Vector3d rotation_vector(Eigen::Quaterniond q) {
  if (q.w() < 0) q.coeffs() = -q.coeffs();
  const Eigen::AngleAxisd aa(q.normalized());
  return aa.axis() * aa.angle();
}

}  // namespace

void require_free_root_and_hinges(const MjcfCharacter& character, const std::string& who, const std::string& path) {
  const std::vector<std::string> qpos_names = qpos_column_names(character.model());
  const int nq = character.model().nq();
  const char* root_names[7] = {"root_x", "root_y", "root_z", "root_qw", "root_qx", "root_qy", "root_qz"};
  bool free_root = nq >= 7;
  for (int k = 0; free_root && k < 7; ++k) free_root = qpos_names[k] == root_names[k];
  int hinges = 0;
  for (const JointInfo& j : character.joints()) hinges += j.kind != JointKind::Ball;
  if (!free_root || hinges != nq - 7 || int(character.joints().size()) != hinges)
    throw std::invalid_argument(who + ": " + path + ": " + character.name() +
                                "'s qpos is not a free root followed by hinge and slide joints");
}

void write_qpos_npz(const std::string& path, const MjcfCharacter& character, const Motion& motion) {
  const MjcfModel& model = character.model();
  const std::vector<std::string> qpos_names = qpos_column_names(model);
  const int nq = model.nq(), T = static_cast<int>(motion.frames.size()), B = character.num_bodies();
  require_free_root_and_hinges(character, "write_qpos_npz", path);
  if (T == 0) throw std::invalid_argument("write_qpos_npz: " + path + ": the motion has no frames");
  const int J = nq - 7;
  const double fps = motion.fps;

  std::vector<double> qpos(size_t(T) * nq), root_pos(size_t(T) * 3), root_quat(size_t(T) * 4), joint_pos(size_t(T) * J);
  std::vector<double> body_pos(size_t(T) * B * 3), body_quat(size_t(T) * B * 4);
  std::vector<Eigen::Quaterniond> body_rot(size_t(T) * B);
  BodyFrames frames;
  for (int t = 0; t < T; ++t) {
    double* q = qpos.data() + size_t(t) * nq;
    character.pose_to_qpos(motion.frames[t], q);
    for (int k = 0; k < 3; ++k) root_pos[size_t(t) * 3 + k] = q[k];
    for (int k = 0; k < 4; ++k) root_quat[size_t(t) * 4 + k] = q[3 + k];
    for (int k = 0; k < J; ++k) joint_pos[size_t(t) * J + k] = q[7 + k];
    character.forward_kinematics_qpos(q, frames);
    for (int b = 0; b < B; ++b) {
      const size_t i = size_t(t) * B + b;
      const Eigen::Quaterniond& r = frames.rotation[b];
      for (int k = 0; k < 3; ++k) body_pos[i * 3 + k] = frames.position[b][k];
      body_quat[i * 4 + 0] = r.w(), body_quat[i * 4 + 1] = r.x(), body_quat[i * 4 + 2] = r.y(), body_quat[i * 4 + 3] = r.z();
      body_rot[i] = r;
    }
  }
  // angular velocity: omega_t = log(q[t+1] q[t-1]^-1) / (2 dt), ends repeating their neighbours
  std::vector<double> body_ang_vel(size_t(T) * B * 3, 0.0);
  for (int t = 1; t + 1 < T; ++t)
    for (int b = 0; b < B; ++b) {
      const Eigen::Vector3d w = rotation_vector(body_rot[size_t(t + 1) * B + b] * body_rot[size_t(t - 1) * B + b].conjugate()) * (fps / 2);
      for (int k = 0; k < 3; ++k) body_ang_vel[(size_t(t) * B + b) * 3 + k] = w[k];
    }
  if (T >= 3) {
    std::copy_n(body_ang_vel.begin() + size_t(B) * 3, size_t(B) * 3, body_ang_vel.begin());
    std::copy_n(body_ang_vel.begin() + size_t(T - 2) * B * 3, size_t(B) * 3, body_ang_vel.begin() + size_t(T - 1) * B * 3);
  }
  const std::vector<double> joint_vel = time_derivative(joint_pos, T, J, fps);
  const std::vector<double> body_lin_vel = time_derivative(body_pos, T, B * 3, fps);

  const int64_t T64 = T, B64 = B;
  NpzWriter w(path);
  w.add_string("schema", kQposNpzSchema);
  w.add("fps", &fps, {1});
  w.add("qpos", qpos.data(), {T64, nq});
  w.add_strings("qpos_names", qpos_names);
  w.add("root_pos", root_pos.data(), {T64, 3});
  w.add("root_quat", root_quat.data(), {T64, 4});
  w.add_string("root_quat_order", "wxyz");
  w.add_strings("joint_names", {qpos_names.begin() + 7, qpos_names.end()});
  w.add("joint_pos", joint_pos.data(), {T64, J});
  w.add("joint_vel", joint_vel.data(), {T64, J});
  w.add_strings("body_names", character.body_names());
  w.add("body_pos_w", body_pos.data(), {T64, B64, 3});
  w.add("body_quat_w", body_quat.data(), {T64, B64, 4});
  w.add("body_lin_vel_w", body_lin_vel.data(), {T64, B64, 3});
  w.add("body_ang_vel_w", body_ang_vel.data(), {T64, B64, 3});
  w.finish();
}

}  // namespace mf::kin
