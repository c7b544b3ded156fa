// Motion features: layout, encode, decode, normalisation statistics, windows (see
// motion_features.h for the definitions).
#include "kinematics/character/motion_features.h"

#include <algorithm>
#include <cmath>
#include <cstring>
#include <fstream>
#include <stdexcept>

#include "kinematics/character/rotation.h"
#include "kinematics/formats/json_file.h"

namespace mf::kin {

FeatureLayout make_feature_layout(const Character& c) {
  FeatureLayout L;
  const auto& bodies = c.body_names();
  L.num_bodies = c.num_bodies();
  int o = 0;
  L.position_offset = o;
  for (int b = 1; b < L.num_bodies; ++b)
    for (const char* a : {"x", "y", "z"}) L.names.push_back("p." + bodies[b] + "." + a);
  o += 3 * (L.num_bodies - 1);
  L.rotation_offset = o;
  L.root_tilt_offset = o;
  for (int k = 0; k < 6; ++k) L.names.push_back("r.root_tilt." + std::to_string(k));
  o += 6;
  for (const JointInfo& j : c.joints()) {
    const int w = j.kind == JointKind::Ball ? 6 : 1;
    L.joint_offset.push_back(o);
    L.joint_width.push_back(w);
    if (w == 6) {
      for (int k = 0; k < 6; ++k) L.names.push_back("r." + j.name + "." + std::to_string(k));
    } else {
      L.names.push_back("r." + j.name);
    }
    o += w;
  }
  L.rotation_count = o - L.rotation_offset;
  L.root_velocity_offset = o;
  for (const char* n : {"v.vx", "v.vy", "v.vz"}) L.names.push_back(n);
  o += 3;
  L.yaw_rate_offset = o++;
  L.names.push_back("v.yaw_rate");
  L.root_height_offset = o++;
  L.names.push_back("v.root_height");
  L.contact_offset = o;
  L.contact_count = static_cast<int>(c.foot_bodies().size());
  for (int f : c.foot_bodies()) L.names.push_back("c." + bodies[f]);
  o += L.contact_count;
  L.dim = o;
  return L;
}

std::string feature_layout_summary(const Character& c, const FeatureLayout& L) {
  const auto& bodies = c.body_names();
  std::string s = "D = " + std::to_string(L.dim) + ".\n\n- p (x y z each):";
  for (int b = 1; b < L.num_bodies; ++b)
    s += std::string(b > 1 ? ", " : " ") + std::to_string(L.position_index(b, 0)) + " " + bodies[b];
  s += "\n- r: " + std::to_string(L.root_tilt_offset) + " root_tilt(6)";
  for (size_t j = 0; j < c.joints().size(); ++j)
    s += ", " + std::to_string(L.joint_offset[j]) + " " + c.joints()[j].name + (L.joint_width[j] == 6 ? "(6)" : "");
  const int v = L.root_velocity_offset;
  s += "\n- v: " + std::to_string(v) + " vx, " + std::to_string(v + 1) + " vy, " + std::to_string(v + 2) + " vz, " +
       std::to_string(L.yaw_rate_offset) + " yaw_rate, " + std::to_string(L.root_height_offset) + " root_height\n";
  if (L.contact_count > 0) {
    s += "- c:";
    for (int i = 0; i < L.contact_count; ++i)
      s += std::string(i ? ", " : " ") + std::to_string(L.contact_offset + i) + " " + bodies[c.foot_bodies()[i]];
    s += "\n";
  }
  return s;
}

namespace {

void check_motion(const Character& c, const Motion& m, const char* fn) {
  if (m.frames.empty()) throw std::invalid_argument(std::string(fn) + "(" + c.name() + "): empty motion");
  if (!(m.fps > 0)) throw std::invalid_argument(std::string(fn) + "(" + c.name() + "): fps must be positive");
  for (size_t t = 0; t < m.frames.size(); ++t)
    if (static_cast<int>(m.frames[t].joint_values.size()) != c.num_joint_values())
      throw std::invalid_argument(std::string(fn) + "(" + c.name() + "): frame " + std::to_string(t) + " has " +
                                  std::to_string(m.frames[t].joint_values.size()) + " joint values, expected " +
                                  std::to_string(c.num_joint_values()));
}

// [T, D] row-major doubles.
std::vector<double> encode_values(const Character& c, const Motion& m, const ContactThresholds& contact) {
  check_motion(c, m, "encode_motion");
  const FeatureLayout L = make_feature_layout(c);
  const int T = static_cast<int>(m.frames.size());
  const int B = c.num_bodies();
  const double fps = m.fps;
  const Eigen::Quaterniond C = c.root_reference();
  std::vector<std::vector<Eigen::Vector3d>> pos(T);
  std::vector<double> yaw(T);
  std::vector<Eigen::Quaterniond> tilt(T);
  BodyFrames fr;
  for (int t = 0; t < T; ++t) {
    c.forward_kinematics(m.frames[t], fr);
    pos[t] = fr.position;
    const Eigen::Quaterniond ref = (m.frames[t].root_rotation.normalized() * C).normalized();
    yaw[t] = heading_yaw(ref);
    tilt[t] = (yaw_rotation(-yaw[t]) * ref).normalized();
  }
  std::vector<double> out(static_cast<size_t>(T) * L.dim, 0.0);
  const auto& feet = c.foot_bodies();
  for (int t = 0; t < T; ++t) {
    double* x = out.data() + static_cast<size_t>(t) * L.dim;
    const Eigen::Matrix3d Hinv = yaw_rotation(-yaw[t]).toRotationMatrix();
    // p
    for (int b = 1; b < B; ++b) {
      const Eigen::Vector3d p = Hinv * (pos[t][b] - pos[t][0]);
      for (int a = 0; a < 3; ++a) x[L.position_index(b, a)] = p[a];
    }
    // r
    rotation_to_6d(tilt[t], x + L.root_tilt_offset);
    const auto& joints = c.joints();
    const std::vector<double>& q = m.frames[t].joint_values;
    for (size_t j = 0; j < joints.size(); ++j) {
      const int vo = joints[j].value_offset;
      if (joints[j].kind == JointKind::Ball) {
        rotation_to_6d(Eigen::Quaterniond(q[vo], q[vo + 1], q[vo + 2], q[vo + 3]), x + L.joint_offset[j]);
      } else {
        x[L.joint_offset[j]] = q[vo];
      }
    }
    // v: forward differences; the last frame repeats the one before.
    const int t0 = T == 1 ? 0 : (t + 1 < T ? t : t - 1);
    const int t1 = T == 1 ? 0 : t0 + 1;
    const Eigen::Matrix3d H0inv = yaw_rotation(-yaw[t0]).toRotationMatrix();
    const Eigen::Vector3d v = H0inv * (pos[t1][0] - pos[t0][0]) * fps;
    for (int a = 0; a < 3; ++a) x[L.root_velocity_offset + a] = v[a];
    x[L.yaw_rate_offset] = wrap_angle(yaw[t1] - yaw[t0]) * fps;
    x[L.root_height_offset] = pos[t][0].z();
    // c
    for (size_t f = 0; f < feet.size(); ++f) {
      const int fb = feet[f];
      const double speed = (pos[t1][fb] - pos[t0][fb]).norm() * fps;
      x[L.contact_offset + static_cast<int>(f)] = (pos[t][fb].z() < contact.height && speed < contact.speed) ? 1.0 : 0.0;
    }
  }
  return out;
}

template <class T>
std::vector<double> to_double_rows(const BasicTensor<T>& f, const FeatureLayout& L, const char* fn) {
  if (f.ndim() != 2 || f.size(1) != L.dim)
    throw_shape_error(fn, "features must be [T, " + std::to_string(L.dim) + "]", f.shape());
  if (f.size(0) < 1) throw_shape_error(fn, "features must have at least one frame", f.shape());
  BasicTensor<T> c = f.contiguous();
  std::vector<double> v(static_cast<size_t>(c.numel()));
  for (int64_t i = 0; i < c.numel(); ++i) v[i] = static_cast<double>(c.data()[i]);
  return v;
}

// One frame of the root's Euler integration: the state after a frame with feature row r.
void advance_root(const double* r, const FeatureLayout& L, double fps, double& yaw, Eigen::Vector2d& xy) {
  const double c = std::cos(yaw), sn = std::sin(yaw);
  const double vx = r[L.root_velocity_offset], vy = r[L.root_velocity_offset + 1];
  xy += Eigen::Vector2d(c * vx - sn * vy, sn * vx + c * vy) / fps;
  yaw += r[L.yaw_rate_offset] / fps;
}

// The integrated root trajectory: yaw and xy per frame.
void integrate_root(const std::vector<double>& x, const FeatureLayout& L, int T, double fps, const TrajectoryStart& s,
                    std::vector<double>& yaw, std::vector<Eigen::Vector2d>& xy) {
  yaw.resize(T);
  xy.resize(T);
  yaw[0] = s.yaw;
  xy[0] = Eigen::Vector2d(s.x, s.y);
  for (int t = 0; t + 1 < T; ++t) {
    yaw[t + 1] = yaw[t];
    xy[t + 1] = xy[t];
    advance_root(x.data() + static_cast<size_t>(t) * L.dim, L, fps, yaw[t + 1], xy[t + 1]);
  }
}

Motion decode_values(const Character& c, const std::vector<double>& x, int T, double fps, const TrajectoryStart& s) {
  if (!(fps > 0)) throw std::invalid_argument("decode_motion(" + c.name() + "): fps must be positive");
  const FeatureLayout L = make_feature_layout(c);
  std::vector<double> yaw;
  std::vector<Eigen::Vector2d> xy;
  integrate_root(x, L, T, fps, s, yaw, xy);
  const Eigen::Quaterniond Cinv = c.root_reference().conjugate();
  Motion m;
  m.fps = fps;
  m.frames.resize(T);
  const auto& joints = c.joints();
  for (int t = 0; t < T; ++t) {
    const double* r = x.data() + static_cast<size_t>(t) * L.dim;
    Pose& p = m.frames[t];
    p.root_position = Eigen::Vector3d(xy[t].x(), xy[t].y(), r[L.root_height_offset]);
    const Eigen::Quaterniond tilt = rotation_from_6d(r + L.root_tilt_offset);
    p.root_rotation = (yaw_rotation(yaw[t]) * tilt * Cinv).normalized();
    p.joint_values.assign(static_cast<size_t>(c.num_joint_values()), 0.0);
    for (size_t j = 0; j < joints.size(); ++j) {
      const int vo = joints[j].value_offset;
      if (joints[j].kind == JointKind::Ball) {
        const Eigen::Quaterniond q = rotation_from_6d(r + L.joint_offset[j]);
        p.joint_values[vo] = q.w();
        p.joint_values[vo + 1] = q.x();
        p.joint_values[vo + 2] = q.y();
        p.joint_values[vo + 3] = q.z();
      } else {  // hinge or slide: within its limits (a decoder's output can overshoot them)
        const double v = r[L.joint_offset[j]];
        p.joint_values[vo] = joints[j].limited ? std::clamp(v, joints[j].lower, joints[j].upper) : v;
      }
    }
  }
  return m;
}

}  // namespace

TensorD encode_motion_double(const Character& c, const Motion& m, const ContactThresholds& contact) {
  const std::vector<double> v = encode_values(c, m, contact);
  const int64_t D = make_feature_layout(c).dim;
  return TensorD::from(Shape{static_cast<int64_t>(m.frames.size()), D}, v.data());
}

Tensor encode_motion(const Character& c, const Motion& m, const ContactThresholds& contact) {
  const std::vector<double> v = encode_values(c, m, contact);
  std::vector<float> f(v.begin(), v.end());
  const int64_t D = make_feature_layout(c).dim;
  return Tensor::from(Shape{static_cast<int64_t>(m.frames.size()), D}, f.data());
}

TrajectoryStart trajectory_start(const Character& c, const Motion& m) {
  if (m.frames.empty()) return {};
  const Pose& p = m.frames[0];
  TrajectoryStart s;
  s.x = p.root_position.x();
  s.y = p.root_position.y();
  s.yaw = heading_yaw(p.root_rotation.normalized() * c.root_reference());
  return s;
}

Motion decode_motion(const Character& c, const Tensor& f, double fps, const TrajectoryStart& s) {
  const FeatureLayout L = make_feature_layout(c);
  return decode_values(c, to_double_rows(f, L, "decode_motion"), static_cast<int>(f.size(0)), fps, s);
}
Motion decode_motion(const Character& c, const TensorD& f, double fps, const TrajectoryStart& s) {
  const FeatureLayout L = make_feature_layout(c);
  return decode_values(c, to_double_rows(f, L, "decode_motion"), static_cast<int>(f.size(0)), fps, s);
}

TrajectoryStart trajectory_after(const Character& c, const Tensor& f, double fps, const TrajectoryStart& s) {
  const FeatureLayout L = make_feature_layout(c);
  const std::vector<double> x = to_double_rows(f, L, "trajectory_after");
  double yaw = s.yaw;
  Eigen::Vector2d xy(s.x, s.y);
  for (int64_t t = 0; t < f.size(0); ++t) advance_root(x.data() + static_cast<size_t>(t) * L.dim, L, fps, yaw, xy);
  return TrajectoryStart{xy.x(), xy.y(), yaw};
}

std::vector<std::vector<Eigen::Vector3d>> decode_world_positions(const Character& c, const TensorD& f, double fps,
                                                                 const TrajectoryStart& s) {
  const FeatureLayout L = make_feature_layout(c);
  const std::vector<double> x = to_double_rows(f, L, "decode_world_positions");
  const int T = static_cast<int>(f.size(0));
  std::vector<double> yaw;
  std::vector<Eigen::Vector2d> xy;
  integrate_root(x, L, T, fps, s, yaw, xy);
  std::vector<std::vector<Eigen::Vector3d>> out(T, std::vector<Eigen::Vector3d>(L.num_bodies));
  for (int t = 0; t < T; ++t) {
    const double* r = x.data() + static_cast<size_t>(t) * L.dim;
    const Eigen::Vector3d root(xy[t].x(), xy[t].y(), r[L.root_height_offset]);
    const Eigen::Matrix3d H = yaw_rotation(yaw[t]).toRotationMatrix();
    out[t][0] = root;
    for (int b = 1; b < L.num_bodies; ++b) {
      const int i = L.position_index(b, 0);
      out[t][b] = root + H * Eigen::Vector3d(r[i], r[i + 1], r[i + 2]);
    }
  }
  return out;
}

// --- normalisation ---

FeatureStats compute_feature_stats(const std::vector<Tensor>& clips, double min_std) {
  if (clips.empty()) throw std::invalid_argument("compute_feature_stats: no clips");
  const int64_t D = clips[0].ndim() == 2 ? clips[0].size(1) : -1;
  std::vector<double> sum, sq;
  int64_t n = 0;
  for (size_t i = 0; i < clips.size(); ++i) {
    const Tensor& c = clips[i];
    if (c.ndim() != 2 || c.size(1) != D)
      throw_shape_error("compute_feature_stats", "every clip must be [T, " + std::to_string(D) + "]", c.shape());
    if (sum.empty()) {
      sum.assign(D, 0.0);
      sq.assign(D, 0.0);
    }
    Tensor cc = c.contiguous();
    for (int64_t t = 0; t < cc.size(0); ++t)
      for (int64_t d = 0; d < D; ++d) sum[d] += cc.data()[t * D + d];
    n += cc.size(0);
  }
  if (n == 0) throw std::invalid_argument("compute_feature_stats: the clips have no frames");
  FeatureStats s;
  s.mean.resize(D);
  s.std.resize(D);
  for (int64_t d = 0; d < D; ++d) s.mean[d] = sum[d] / static_cast<double>(n);
  // Second pass about the mean (numerically stable).
  for (const Tensor& c : clips) {
    Tensor cc = c.contiguous();
    for (int64_t t = 0; t < cc.size(0); ++t)
      for (int64_t d = 0; d < D; ++d) {
        const double e = cc.data()[t * D + d] - s.mean[d];
        sq[d] += e * e;
      }
  }
  for (int64_t d = 0; d < D; ++d) {
    const double sd = std::sqrt(sq[d] / static_cast<double>(n));
    s.std[d] = sd < min_std ? 1.0 : sd;
  }
  return s;
}

nlohmann::json FeatureStats::to_json(const FeatureLayout* layout) const {
  nlohmann::json j;
  j["format"] = "moreflow-feature-stats";
  j["version"] = 1;
  j["dim"] = mean.size();
  j["mean"] = mean;
  j["std"] = std;
  if (layout) j["names"] = layout->names;
  return j;
}

FeatureStats FeatureStats::from_json(const nlohmann::json& j, const std::string& origin) {
  auto fail = [&](const std::string& what) -> void { throw std::runtime_error(origin + ": " + what); };
  if (!j.is_object() || j.value("format", "") != "moreflow-feature-stats")
    fail("not a feature-stats document (field 'format' must be \"moreflow-feature-stats\")");
  if (j.value("version", 0) != 1) fail("field 'version': expected 1, found " + j.value("version", nlohmann::json()).dump());
  FeatureStats s;
  try {
    s.mean = j.at("mean").get<std::vector<double>>();
    s.std = j.at("std").get<std::vector<double>>();
  } catch (const nlohmann::json::exception& e) {
    fail(std::string("fields 'mean'/'std': ") + e.what());
  }
  if (s.mean.size() != s.std.size()) fail("field 'std': length differs from 'mean'");
  if (j.contains("dim") && j.at("dim").get<size_t>() != s.mean.size()) fail("field 'dim' does not match 'mean'");
  for (double v : s.std)
    if (!(v > 0)) fail("field 'std': every entry must be positive");
  return s;
}

void save_feature_stats(const FeatureStats& stats, const std::string& path, const FeatureLayout* layout) {
  std::ofstream out(path);
  if (!out) throw std::runtime_error(path + ": cannot open for writing");
  out << stats.to_json(layout).dump(1) << "\n";
  if (!out) throw std::runtime_error(path + ": write error");
}

FeatureStats load_feature_stats(const std::string& path) {
  return FeatureStats::from_json(read_json_file(path, "the feature stats"), path);
}

namespace {
Tensor affine_last_axis(const Tensor& x, const FeatureStats& s, bool forward, const char* fn) {
  const int64_t D = static_cast<int64_t>(s.mean.size());
  if (x.ndim() < 1 || x.size(x.ndim() - 1) != D)
    throw_shape_error(fn, "last dim must match the stats' " + std::to_string(D) + " channels", x.shape());
  Tensor c = x.contiguous();
  Tensor y = Tensor::empty(c.shape());
  const int64_t rows = D == 0 ? 0 : c.numel() / D;
  for (int64_t r = 0; r < rows; ++r)
    for (int64_t d = 0; d < D; ++d) {
      const double v = c.data()[r * D + d];
      y.data()[r * D + d] = static_cast<float>(forward ? (v - s.mean[d]) / s.std[d] : v * s.std[d] + s.mean[d]);
    }
  return y;
}
}  // namespace

Tensor normalize_features(const Tensor& x, const FeatureStats& s) { return affine_last_axis(x, s, true, "normalize_features"); }
Tensor denormalize_features(const Tensor& x, const FeatureStats& s) {
  return affine_last_axis(x, s, false, "denormalize_features");
}

// --- windows ---

std::vector<int> window_starts(int num_frames, int window, int stride) {
  if (window < 1 || stride < 1)
    throw std::invalid_argument("window_starts: window and stride must be >= 1 (got " + std::to_string(window) + ", " +
                                std::to_string(stride) + ")");
  std::vector<int> s;
  for (int start = 0; start + window <= num_frames; start += stride) s.push_back(start);
  return s;
}

namespace {
template <class T>
BasicTensor<T> windows_impl(const BasicTensor<T>& f, int window, int stride) {
  if (f.ndim() != 2) throw_shape_error("extract_windows", "features must be [T, D]", f.shape());
  const std::vector<int> starts = window_starts(static_cast<int>(f.size(0)), window, stride);
  const int64_t D = f.size(1);
  BasicTensor<T> c = f.contiguous();
  BasicTensor<T> out = BasicTensor<T>::empty(Shape{static_cast<int64_t>(starts.size()), window, D});
  for (size_t i = 0; i < starts.size(); ++i)
    std::memcpy(out.data() + i * window * D, c.data() + starts[i] * D, sizeof(T) * window * D);
  return out;
}
}  // namespace

Tensor extract_windows(const Tensor& f, int window, int stride) { return windows_impl(f, window, stride); }
TensorD extract_windows(const TensorD& f, int window, int stride) { return windows_impl(f, window, stride); }

}  // namespace mf::kin
