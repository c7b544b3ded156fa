// Condition features Phi: names and pair resolution, the plain form on motions and the
// differentiable form on normalised feature tensors (definitions in conditions.h).
#include "kinematics/character/conditions.h"

#include <algorithm>
#include <charconv>
#include <cmath>
#include <stdexcept>

#include "core/autograd.h"
#include "core/ops/elementwise.h"
#include "core/ops/nn.h"
#include "core/ops/reduce.h"
#include "kinematics/character/rotation.h"

namespace mf::kin {

// --- names ---

const char* condition_family_name(ConditionFamily f) {
  switch (f) {
    case ConditionFamily::Null: return "null";
    case ConditionFamily::RootVel: return "root-vel";
    case ConditionFamily::RootVelPlanar: return "root-vel-planar";
    case ConditionFamily::LocalEE: return "local-ee";
    case ConditionFamily::WorldEE: return "world-ee";
    case ConditionFamily::WorldXY: return "world-xy";
    case ConditionFamily::WorldZ: return "world-z";
  }
  return "?";
}

int ConditionTerm::dim() const {
  switch (family) {
    case ConditionFamily::Null: return 0;
    case ConditionFamily::RootVel: return 6;
    case ConditionFamily::RootVelPlanar: return 3;
    case ConditionFamily::LocalEE:
    case ConditionFamily::WorldEE: return 3 * static_cast<int>(end_effectors.size());
    case ConditionFamily::WorldXY: return 2;
    case ConditionFamily::WorldZ: return 1;
  }
  return 0;
}

std::vector<std::string> ConditionTerm::column_names(const Character& c) const {
  switch (family) {
    case ConditionFamily::Null: return {};
    case ConditionFamily::RootVel: return {"vx", "vy", "vz", "wx", "wy", "wz"};
    case ConditionFamily::RootVelPlanar: return {"vx", "vy", "wz"};
    case ConditionFamily::WorldXY: return {"x", "y"};
    case ConditionFamily::WorldZ: return {"z"};
    case ConditionFamily::LocalEE:
    case ConditionFamily::WorldEE: {
      std::vector<std::string> n;
      for (int e : end_effectors)
        for (const char* a : {".x", ".y", ".z"}) n.push_back(c.end_effectors()[e].name + a);
      return n;
    }
  }
  return {};
}

ConditionName parse_condition_name(const std::string& name) {
  ConditionName cn;
  const size_t colon = name.find(':');
  const std::string fam = name.substr(0, colon);
  const std::string rest = colon == std::string::npos ? "" : name.substr(colon + 1);
  bool needs_set = false;
  if (fam == "null") cn.family = ConditionFamily::Null;
  else if (fam == "root-vel") cn.family = ConditionFamily::RootVel;
  else if (fam == "root-vel-planar") cn.family = ConditionFamily::RootVelPlanar;
  else if (fam == "world-xy") cn.family = ConditionFamily::WorldXY;
  else if (fam == "world-z") cn.family = ConditionFamily::WorldZ;
  else if (fam == "local-ee") cn.family = ConditionFamily::LocalEE, needs_set = true;
  else if (fam == "world-ee") cn.family = ConditionFamily::WorldEE, needs_set = true;
  else
    throw std::invalid_argument("condition '" + name + "': unknown family '" + fam +
                                "' (expected null, root-vel, root-vel-planar, local-ee:<set>, world-ee:<set>, world-xy, world-z)");
  if (!needs_set) {
    if (colon != std::string::npos) throw std::invalid_argument("condition '" + name + "': '" + fam + "' takes no ':<set>'");
    return cn;
  }
  if (rest.empty()) throw std::invalid_argument("condition '" + name + "': expected '" + fam + ":<limb or end-effector>'");
  const size_t gt = rest.find('>');
  cn.set = rest.substr(0, gt);
  if (gt != std::string::npos) {
    cn.target_set = rest.substr(gt + 1);
    if (cn.target_set.empty() || cn.target_set.find('>') != std::string::npos)
      throw std::invalid_argument("condition '" + name + "': expected '<set>><target set>' with one '>'");
  }
  if (cn.set.empty()) throw std::invalid_argument("condition '" + name + "': empty set name");
  return cn;
}

std::vector<std::string> spec_set_members(const CharacterSpec& spec, const std::string& set) {
  if (const auto* limb = spec.find_limb(set)) return *limb;
  if (spec.find_end_effector(set) >= 0) return {set};
  return {};
}

namespace {

const std::string* find_correspondence(const CharacterSpec& s, const std::string& key) {
  for (const auto& [k, v] : s.correspondence)
    if (k == key) return &v;
  return nullptr;
}

std::vector<int> ee_indices(const LoadedCharacter& lc, const std::vector<std::string>& names) {
  std::vector<int> idx;
  const auto& ees = lc.character->end_effectors();
  for (const auto& n : names) {
    int found = -1;
    for (size_t i = 0; i < ees.size(); ++i)
      if (ees[i].name == n) found = static_cast<int>(i);
    if (found < 0) lc.spec.fail("end_effectors", "no end-effector named '" + n + "'");
    idx.push_back(found);
  }
  return idx;
}

// Target-side members for `set` of the source (source_members, possibly empty when the source is
// not known), following the rules in conditions.h.
std::vector<std::string> target_members(const LoadedCharacter& target, const std::string& cond_name, const ConditionName& cn,
                                        const std::vector<std::string>& source_members) {
  const CharacterSpec& ts = target.spec;
  const std::string field = "conditions (" + cond_name + ")";
  if (!cn.target_set.empty()) {
    auto m = spec_set_members(ts, cn.target_set);
    if (m.empty()) ts.fail(field, "no limb or end-effector named '" + cn.target_set + "'");
    return m;
  }
  if (const std::string* mapped = find_correspondence(ts, cn.set)) {
    auto m = spec_set_members(ts, *mapped);
    if (m.empty()) ts.fail("correspondence." + cn.set, "no limb or end-effector named '" + *mapped + "'");
    return m;
  }
  auto same = spec_set_members(ts, cn.set);
  if (!same.empty()) return same;
  // Member by member through the correspondence (or the same name).
  std::vector<std::string> out;
  for (const auto& e : source_members) {
    if (const std::string* mapped = find_correspondence(ts, e)) {
      auto m = spec_set_members(ts, *mapped);
      if (m.size() != 1)
        ts.fail("correspondence." + e, "must name one end-effector to map '" + e + "' of " + cond_name);
      out.push_back(m[0]);
    } else if (ts.find_end_effector(e) >= 0) {
      out.push_back(e);
    } else {
      ts.fail("correspondence", "no entry for '" + cn.set + "' (or its end-effector '" + e + "'), needed by condition '" +
                                    cond_name + "'");
    }
  }
  if (out.empty()) ts.fail("correspondence", "no entry for '" + cn.set + "', needed by condition '" + cond_name + "'");
  return out;
}

}  // namespace

std::vector<PairCondition> build_condition_set(const LoadedCharacter& source, const LoadedCharacter& target,
                                               const std::vector<std::string>& names_in) {
  std::vector<std::string> names = names_in;
  if (names.empty()) names = target.spec.conditions;
  if (names.empty()) names = {"null", "root-vel", "root-vel-planar", "world-xy", "world-z"};
  bool has_null = false;
  for (const auto& n : names) has_null |= n == "null";
  if (!has_null) names.insert(names.begin(), "null");
  std::vector<PairCondition> out;
  for (const auto& n : names) {
    ConditionName cn;
    try {
      cn = parse_condition_name(n);
    } catch (const std::invalid_argument& e) {
      target.spec.fail("conditions", e.what());
    }
    PairCondition pc;
    pc.name = n;
    pc.source.family = pc.target.family = cn.family;
    if (!cn.set.empty()) {
      const auto src = spec_set_members(source.spec, cn.set);
      if (src.empty())
        source.spec.fail("limbs", "no limb or end-effector named '" + cn.set + "', needed by condition '" + n + "'");
      const auto tgt = target_members(target, n, cn, src);
      if (tgt.size() != src.size())
        target.spec.fail("conditions (" + n + ")", "source set '" + cn.set + "' has " + std::to_string(src.size()) +
                                                       " end-effectors, the target's has " + std::to_string(tgt.size()));
      pc.source.end_effectors = ee_indices(source, src);
      pc.target.end_effectors = ee_indices(target, tgt);
    }
    out.push_back(pc);
  }
  return out;
}

ConditionTerm resolve_condition(const LoadedCharacter& lc, const std::string& name) {
  ConditionName cn = parse_condition_name(name);
  ConditionTerm t;
  t.family = cn.family;
  if (!cn.set.empty()) t.end_effectors = ee_indices(lc, target_members(lc, name, cn, {}));
  return t;
}

// --- plain form ---

namespace {

// Per-frame kinematics of a motion for the plain Phi.
struct FrameKinematics {
  std::vector<std::vector<Eigen::Vector3d>> pos;  // [T][B] world
  std::vector<double> yaw, roll, pitch;           // [T]
};

FrameKinematics frame_kinematics(const Character& c, const Motion& m) {
  const int T = static_cast<int>(m.frames.size());
  FrameKinematics k;
  k.pos.resize(T);
  k.yaw.resize(T);
  k.roll.resize(T);
  k.pitch.resize(T);
  BodyFrames fr;
  const Eigen::Quaterniond C = c.root_reference();
  for (int t = 0; t < T; ++t) {
    c.forward_kinematics(m.frames[t], fr);
    k.pos[t] = fr.position;
    const Eigen::Quaterniond ref = (m.frames[t].root_rotation.normalized() * C).normalized();
    k.yaw[t] = heading_yaw(ref);
    const Eigen::Vector3d u = (yaw_rotation(-k.yaw[t]) * ref).toRotationMatrix().col(2);
    k.roll[t] = std::atan2(-u.y(), u.z());
    k.pitch[t] = std::atan2(u.x(), u.z());
  }
  return k;
}

void window_phi(const Character& c, const FrameKinematics& k, double fps, const ConditionTerm& term, int s, int W,
                double* out) {
  const int T = static_cast<int>(k.pos.size());
  const auto& ees = c.end_effectors();
  // Accumulates straight into out[dim] (no allocation per window).
  const int dim = term.dim();
  double* acc = out;
  std::fill(acc, acc + dim, 0.0);
  const Eigen::Matrix3d Hs_inv = yaw_rotation(-k.yaw[s]).toRotationMatrix();
  const Eigen::Vector3d origin(k.pos[s][0].x(), k.pos[s][0].y(), 0.0);
  for (int t = s; t < s + W; ++t) {
    const Eigen::Matrix3d Hinv = yaw_rotation(-k.yaw[t]).toRotationMatrix();
    // Forward difference inside the motion; its last frame repeats the one before.
    const int t0 = T == 1 ? 0 : (t + 1 < T ? t : t - 1);
    const int t1 = T == 1 ? 0 : t0 + 1;
    switch (term.family) {
      case ConditionFamily::Null: break;
      case ConditionFamily::RootVel:
      case ConditionFamily::RootVelPlanar: {
        const Eigen::Vector3d v = yaw_rotation(-k.yaw[t0]).toRotationMatrix() * (k.pos[t1][0] - k.pos[t0][0]) * fps;
        const double wz = wrap_angle(k.yaw[t1] - k.yaw[t0]) * fps;
        if (term.family == ConditionFamily::RootVel) {
          acc[0] += v.x(), acc[1] += v.y(), acc[2] += v.z(), acc[5] += wz;
        } else {
          acc[0] += v.x(), acc[1] += v.y(), acc[2] += wz;
        }
        break;
      }
      case ConditionFamily::LocalEE:
        for (size_t i = 0; i < term.end_effectors.size(); ++i) {
          const EndEffector& e = ees[term.end_effectors[i]];
          const Eigen::Vector3d d = Hinv * (k.pos[t][e.body] - k.pos[t][e.anchor_body]) / e.limb_length;
          for (int a = 0; a < 3; ++a) acc[3 * i + a] += d[a];
        }
        break;
      case ConditionFamily::WorldEE:
        for (size_t i = 0; i < term.end_effectors.size(); ++i) {
          const EndEffector& e = ees[term.end_effectors[i]];
          const Eigen::Vector3d d = Hs_inv * (k.pos[t][e.body] - origin);
          for (int a = 0; a < 3; ++a) acc[3 * i + a] += d[a];
        }
        break;
      case ConditionFamily::WorldXY: {
        const Eigen::Vector3d d = Hs_inv * (k.pos[t][0] - k.pos[s][0]);
        acc[0] += d.x(), acc[1] += d.y();
        break;
      }
      case ConditionFamily::WorldZ: acc[0] += k.pos[t][0].z(); break;
    }
  }
  for (int i = 0; i < dim; ++i) acc[i] /= W;
  if (term.family == ConditionFamily::RootVel) {
    acc[3] = W > 1 ? wrap_angle(k.roll[s + W - 1] - k.roll[s]) * fps / (W - 1) : 0.0;
    acc[4] = W > 1 ? wrap_angle(k.pitch[s + W - 1] - k.pitch[s]) * fps / (W - 1) : 0.0;
  }
}

void check_term(const Character& c, const ConditionTerm& term, const char* fn) {
  for (int e : term.end_effectors)
    if (e < 0 || e >= static_cast<int>(c.end_effectors().size()))
      throw std::invalid_argument(std::string(fn) + "(" + c.name() + "): end-effector index " + std::to_string(e) +
                                  " out of range (the character has " + std::to_string(c.end_effectors().size()) + ")");
}

}  // namespace

TensorD condition_windows(const Character& c, const Motion& m, const ConditionTerm& term, int window, int stride) {
  check_term(c, term, "condition_windows");
  if (!(m.fps > 0)) throw std::invalid_argument("condition_windows(" + c.name() + "): fps must be positive");
  const std::vector<int> starts = window_starts(static_cast<int>(m.frames.size()), window, stride);
  const int dim = term.dim();
  TensorD out = TensorD::zeros(Shape{static_cast<int64_t>(starts.size()), dim});
  if (starts.empty()) return out;
  const FrameKinematics k = frame_kinematics(c, m);
  for (size_t i = 0; i < starts.size(); ++i) window_phi(c, k, m.fps, term, starts[i], window, out.data() + i * dim);
  return out;
}

std::vector<double> condition_window(const Character& c, const Motion& m, const ConditionTerm& term, int start, int window) {
  check_term(c, term, "condition_window");
  if (start < 0 || window < 1 || start + window > static_cast<int>(m.frames.size()))
    throw std::invalid_argument("condition_window(" + c.name() + "): window [" + std::to_string(start) + ", " +
                                std::to_string(start + window) + ") outside the motion's " +
                                std::to_string(m.frames.size()) + " frames");
  const FrameKinematics k = frame_kinematics(c, m);
  std::vector<double> out(static_cast<size_t>(term.dim()));
  window_phi(c, k, m.fps, term, start, window, out.data());
  return out;
}

// --- CSV (moreflow features) ---

namespace {
void append_shortest(std::string& out, double v) {
  char buf[64];
  const auto res = std::to_chars(buf, buf + sizeof(buf), v == 0 ? 0.0 : v);  // -0 prints as 0
  out.append(buf, res.ptr);
}
}  // namespace

std::string condition_csv(const Character& c, const Motion& m, const ConditionTerm& term, int window, int stride) {
  if (window < 1 || stride < 1)
    throw std::invalid_argument("condition_csv(" + c.name() + "): window and stride must be at least 1, found " +
                                std::to_string(window) + " and " + std::to_string(stride));
  if (static_cast<int>(m.frames.size()) < window)
    throw std::invalid_argument("condition_csv(" + c.name() + "): the motion has " + std::to_string(m.frames.size()) +
                                " frames, fewer than one window of " + std::to_string(window));
  const TensorD phi = condition_windows(c, m, term, window, stride);
  const std::vector<int> starts = window_starts(static_cast<int>(m.frames.size()), window, stride);
  const int dim = term.dim();
  std::string out = "window,start_frame";
  for (const auto& n : term.column_names(c)) out += "," + n;
  out += "\n";
  for (size_t w = 0; w < starts.size(); ++w) {
    out += std::to_string(w) + "," + std::to_string(starts[w]);
    for (int k = 0; k < dim; ++k) {
      out += ",";
      append_shortest(out, phi.data()[w * dim + k]);
    }
    out += "\n";
  }
  return out;
}

// --- differentiable form ---

namespace {

// z = atan2(y, x) elementwise (same shapes).
template <class T>
void atan2_forward(T* z, const T* y, const T* x, int64_t n) {
  for (int64_t i = 0; i < n; ++i) z[i] = std::atan2(y[i], x[i]);
}
// dz/dy = x / (x^2 + y^2), dz/dx = -y / (x^2 + y^2); accumulates into dy, dx (either may be null).
template <class T>
void atan2_backward(T* dy, T* dx, const T* dz, const T* y, const T* x, int64_t n) {
  for (int64_t i = 0; i < n; ++i) {
    const T r2 = x[i] * x[i] + y[i] * y[i];
    if (r2 == T(0)) continue;  // undefined at the origin: no gradient
    if (dy) dy[i] += dz[i] * x[i] / r2;
    if (dx) dx[i] -= dz[i] * y[i] / r2;
  }
}
template <class T>
BasicTensor<T> atan2_op(const BasicTensor<T>& y_in, const BasicTensor<T>& x_in) {
  if (y_in.shape() != x_in.shape()) throw_shape_error("atan2", "y and x must have the same shape", y_in.shape(), x_in.shape());
  BasicTensor<T> y = y_in.contiguous(), x = x_in.contiguous();
  BasicTensor<T> z = BasicTensor<T>::empty(y.shape());
  atan2_forward(z.data(), y.data(), x.data(), y.numel());
  if (needs_grad(y, x)) {
    attach_grad_fn(z, "atan2", {y, x}, [y, x](const BasicTensor<T>& dz) {
      atan2_backward(grad_buffer(y), grad_buffer(x), dz.data(), y.data(), x.data(), y.numel());
    });
  }
  return z;
}

// Channel c of the de-normalised features: [B, W, 1].
template <class T>
struct Channels {
  std::vector<BasicTensor<T>> ch;
  const BasicTensor<T>& operator[](int c) const { return ch[c]; }
};

// Exclusive cumulative sum over time (axis 1): y_t = sum_{k < t} x_k.
template <class T>
BasicTensor<T> exclusive_cumsum_time(const BasicTensor<T>& x) {
  return sub(cumsum(x, 1), x);
}

// wrap(d) for angle differences: d - k with the constant k = d - wrap_angle(d) (a multiple of
// 2 pi, no gradient), so the gradient passes through unchanged.
template <class T>
BasicTensor<T> wrap_angle_op(const BasicTensor<T>& d_in) {
  BasicTensor<T> d = d_in.contiguous();
  BasicTensor<T> k = BasicTensor<T>::empty(d.shape());
  for (int64_t i = 0; i < d.numel(); ++i) {
    const double v = static_cast<double>(d.data()[i]);
    k.data()[i] = static_cast<T>(v - wrap_angle(v));
  }
  return sub(d, k);
}

// Frames 0 and W-1 of [B, W, 1] (W >= 2).
template <class T>
void first_last(const BasicTensor<T>& x, BasicTensor<T>& first, BasicTensor<T>& last) {
  const int64_t W = x.size(1);
  auto parts = split(x, {1, W - 2, 1}, 1);
  first = parts[0];
  last = parts[2];
}

}  // namespace

template <class T>
BasicTensor<T> condition_features(const BasicTensor<T>& normalized, const FeatureStats& stats, const Character& c,
                                  const ConditionTerm& term, double fps) {
  check_term(c, term, "condition_features");
  const FeatureLayout L = make_feature_layout(c);
  if (normalized.ndim() != 3 || normalized.size(2) != L.dim)
    throw_shape_error("condition_features", "features must be [B, W, " + std::to_string(L.dim) + "] for " + c.name(),
                      normalized.shape());
  if (static_cast<int>(stats.mean.size()) != L.dim || static_cast<int>(stats.std.size()) != L.dim)
    throw std::invalid_argument("condition_features(" + c.name() + "): stats have " + std::to_string(stats.mean.size()) +
                                " channels, the layout " + std::to_string(L.dim));
  if (!(fps > 0)) throw std::invalid_argument("condition_features: fps must be positive");
  const int64_t B = normalized.size(0), W = normalized.size(1);
  if (W < 1) throw_shape_error("condition_features", "window must have at least one frame", normalized.shape());
  if (term.family == ConditionFamily::Null) return BasicTensor<T>::zeros(Shape{B, 0});

  // x = x_n * std + mean, then one [B, W, 1] piece per channel.
  std::vector<T> m(L.dim), s(L.dim);
  for (int d = 0; d < L.dim; ++d) m[d] = static_cast<T>(stats.mean[d]), s[d] = static_cast<T>(stats.std[d]);
  const BasicTensor<T> mean_t = BasicTensor<T>::from(Shape{L.dim}, m.data());
  const BasicTensor<T> std_t = BasicTensor<T>::from(Shape{L.dim}, s.data());
  const BasicTensor<T> x = add(mul(normalized, std_t), mean_t);
  Channels<T> ch;
  ch.ch = split(x, std::vector<int64_t>(static_cast<size_t>(L.dim), 1), 2);
  const T inv_fps = static_cast<T>(1.0 / fps);

  auto time_mean = [](const BasicTensor<T>& v) { return mean(v, 1); };  // [B, W, 1] -> [B, 1]
  std::vector<BasicTensor<T>> cols;
  auto vx = [&] { return ch[L.root_velocity_offset]; };
  auto vy = [&] { return ch[L.root_velocity_offset + 1]; };
  auto yaw_rate = [&] { return ch[L.yaw_rate_offset]; };
  auto body_pos = [&](int body, int axis) -> BasicTensor<T> {
    const int i = L.position_index(body, axis);
    return i < 0 ? mul_scalar(ch[L.root_height_offset], T(0)) : ch[i];  // the root is the origin of p
  };

  switch (term.family) {
    case ConditionFamily::Null: break;
    case ConditionFamily::RootVel:
    case ConditionFamily::RootVelPlanar: {
      cols.push_back(time_mean(vx()));
      cols.push_back(time_mean(vy()));
      if (term.family == ConditionFamily::RootVel) {
        cols.push_back(time_mean(ch[L.root_velocity_offset + 2]));
        // Tilt up axis u = a x b from the 6-D columns a, b; roll = atan2(-u_y, u_z), pitch = atan2(u_x, u_z).
        const int o = L.root_tilt_offset;
        const auto &ax = ch[o], &ay = ch[o + 1], &az = ch[o + 2], &bx = ch[o + 3], &by = ch[o + 4], &bz = ch[o + 5];
        const BasicTensor<T> ux = sub(mul(ay, bz), mul(az, by));
        const BasicTensor<T> uy = sub(mul(az, bx), mul(ax, bz));
        const BasicTensor<T> uz = sub(mul(ax, by), mul(ay, bx));
        const BasicTensor<T> roll = atan2_op(neg(uy), uz), pitch = atan2_op(ux, uz);
        for (const BasicTensor<T>* angle : {&roll, &pitch}) {
          if (W < 2) {
            cols.push_back(mul_scalar(time_mean(*angle), T(0)));
          } else {
            BasicTensor<T> first, last;
            first_last(*angle, first, last);
            cols.push_back(mul_scalar(wrap_angle_op(sub(last, first)), static_cast<T>(fps / static_cast<double>(W - 1)))
                               .reshape(Shape{B, 1}));
          }
        }
      }
      cols.push_back(time_mean(yaw_rate()));
      break;
    }
    case ConditionFamily::LocalEE:
      for (int ei : term.end_effectors) {
        const EndEffector& e = c.end_effectors()[ei];
        const T inv_len = static_cast<T>(1.0 / e.limb_length);
        for (int a = 0; a < 3; ++a)
          cols.push_back(time_mean(mul_scalar(sub(body_pos(e.body, a), body_pos(e.anchor_body, a)), inv_len)));
      }
      break;
    case ConditionFamily::WorldEE:
    case ConditionFamily::WorldXY:
    case ConditionFamily::WorldZ: {
      const BasicTensor<T>& height = ch[L.root_height_offset];
      if (term.family == ConditionFamily::WorldZ) {
        cols.push_back(time_mean(height));
        break;
      }
      // yaw_t - yaw_s and the root's xy in the window-start frame, by exclusive cumsums.
      const BasicTensor<T> yaw = mul_scalar(exclusive_cumsum_time(yaw_rate()), inv_fps);
      const BasicTensor<T> cy = cos(yaw), sy = sin(yaw);
      const BasicTensor<T> wx = sub(mul(cy, vx()), mul(sy, vy()));
      const BasicTensor<T> wy = add(mul(sy, vx()), mul(cy, vy()));
      const BasicTensor<T> rx = mul_scalar(exclusive_cumsum_time(wx), inv_fps);
      const BasicTensor<T> ry = mul_scalar(exclusive_cumsum_time(wy), inv_fps);
      if (term.family == ConditionFamily::WorldXY) {
        cols.push_back(time_mean(rx));
        cols.push_back(time_mean(ry));
        break;
      }
      for (int ei : term.end_effectors) {
        const EndEffector& e = c.end_effectors()[ei];
        const BasicTensor<T> px = body_pos(e.body, 0), py = body_pos(e.body, 1), pz = body_pos(e.body, 2);
        cols.push_back(time_mean(add(rx, sub(mul(cy, px), mul(sy, py)))));
        cols.push_back(time_mean(add(ry, add(mul(sy, px), mul(cy, py)))));
        cols.push_back(time_mean(add(height, pz)));
      }
      break;
    }
  }
  return concat(cols, 1);  // [B, dim]
}

template Tensor condition_features<float>(const Tensor&, const FeatureStats&, const Character&, const ConditionTerm&, double);
template TensorD condition_features<double>(const TensorD&, const FeatureStats&, const Character&, const ConditionTerm&,
                                            double);

}  // namespace mf::kin
