// MjcfCharacter and the MJCF factories (see mjcf_character.h).
#include "kinematics/character/mjcf_character.h"

#include <algorithm>
#include <cmath>
#include <filesystem>

#include "kinematics/formats/embedded_assets.h"
#include "kinematics/character/qpos_csv.h"
#include "kinematics/character/spec.h"

namespace mf::kin {
namespace {

namespace fs = std::filesystem;

constexpr std::string_view kEmbeddedPrefix = "embedded:";

// Built-in robot names -> embedded asset.
std::string builtin_asset(std::string_view name) {
  if (name == "small-humanoid") return "models/small_humanoid.xml";
  if (name == "quadruped-arm") return "models/quadruped_arm.xml";
  if (name.substr(0, kEmbeddedPrefix.size()) == kEmbeddedPrefix) return std::string(name.substr(kEmbeddedPrefix.size()));
  return std::string(name);
}

// Reference frame from forward (X) and up (Z) axes given in the root body's frame.
Eigen::Quaterniond reference_from_axes(const Eigen::Vector3d& forward, const Eigen::Vector3d& up, const std::string& who) {
  const Eigen::Vector3d z = up.normalized();
  Eigen::Vector3d x = forward - forward.dot(z) * z;
  if (!(up.norm() > 1e-9) || !(x.norm() > 1e-9))
    throw MjcfError(who + ": root_forward and root_up must be non-zero and not parallel");
  x.normalize();
  Eigen::Matrix3d R;
  R.col(0) = x;
  R.col(1) = z.cross(x);
  R.col(2) = z;
  return Eigen::Quaterniond(R);
}

}  // namespace

// ------------------------------------------------------------------------------------------------

MjcfCharacter::MjcfCharacter(MjcfModel model, const MjcfCharacterOptions& options) : model_(std::move(model)) {
  const std::string who = "MjcfCharacter(" + model_.label() + ")";
  name_ = options.name.empty() ? fs::path(model_.label()).stem().string() : options.name;
  int root = model_.first_body_below_world();
  if (!options.root_body.empty()) {
    root = model_.body_id(options.root_body);
    if (root <= 0) throw MjcfError(who + ": root body '" + options.root_body + "' is not a body of the model");
  }
  if (root <= 0) throw MjcfError(who + ": the model has no body below the world");
  map_ = mjcf_pose_map(model_, root);
  root_reference_ = reference_from_axes(options.root_forward, options.root_up, who);

  // Bodies of the root's subtree, MuJoCo order (parents before children).
  std::vector<int> index(model_.nbody(), -1);
  for (int b = root; b < model_.nbody(); ++b) {
    const int p = b == root ? -1 : model_.body_parent(b);
    if (b != root && (p < 0 || index[p] < 0)) continue;
    index[b] = static_cast<int>(mujoco_body_.size());
    mujoco_body_.push_back(b);
    std::string n = model_.body_name(b);
    body_names_.push_back(n.empty() ? "body" + std::to_string(b) : n);
    body_parent_.push_back(b == root ? -1 : index[p]);
    mujoco_site_.push_back(-1);
  }
  for (const std::string& site : options.sites) {
    const int sid = model_.site_id(site);
    if (sid < 0) throw MjcfError(who + ": no site named '" + site + "'");
    const int b = model_.site_body(sid);
    if (b < 0 || index[b] < 0) throw MjcfError(who + ": site '" + site + "' is not on a body below the root");
    if (std::find(body_names_.begin(), body_names_.end(), site) != body_names_.end())
      throw MjcfError(who + ": site '" + site + "' has the name of a body (or is listed twice)");
    body_names_.push_back(site);
    body_parent_.push_back(index[b]);
    mujoco_body_.push_back(b);
    mujoco_site_.push_back(sid);
  }

  // The pose's joints.
  int offset = 0;
  for (int jid : map_.joints) {
    const MjcfJoint& mj = model_.joints()[jid];
    JointInfo j;
    j.name = mj.name.empty() ? "joint" + std::to_string(jid) : mj.name;
    j.kind = mj.type == MjcfJointType::Ball ? JointKind::Ball : mj.type == MjcfJointType::Slide ? JointKind::Slide : JointKind::Hinge;
    j.body = index[mj.body];
    j.value_offset = offset;
    j.limited = mj.limited && j.kind != JointKind::Ball;
    j.lower = mj.lower;
    j.upper = mj.upper;
    j.axis = mj.axis;
    offset += j.kind == JointKind::Ball ? 4 : 1;
    joints_.push_back(std::move(j));
  }

  // Rest pose: keyframe or clamped qpos0, then stood on the ground.
  std::vector<double> qpos(model_.qpos0(), model_.qpos0() + model_.nq());
  if (!options.rest_keyframe.empty()) {
    const int key = model_.keyframe_id(options.rest_keyframe);
    if (key < 0) throw MjcfError(who + ": no keyframe named '" + options.rest_keyframe + "'");
    std::copy(model_.keyframe_qpos(key), model_.keyframe_qpos(key) + model_.nq(), qpos.begin());
  } else {
    mjcf_clamp_to_limits(model_, qpos.data());
  }
  rest_pose_ = Pose{};
  mf::kin::qpos_to_pose(map_, qpos.data(), rest_pose_);
  if (map_.root_qpos >= 0) {
    rest_pose_.root_position.x() = 0;
    rest_pose_.root_position.y() = 0;
    mf::kin::pose_to_qpos(map_, rest_pose_, qpos.data());
    MjcfData d(model_);
    std::copy(qpos.begin(), qpos.end(), d.qpos());
    mjcf_kinematics(model_, d);
    const double lowest = mjcf_lowest_z(model_, d, root);
    if (std::isfinite(lowest)) rest_pose_.root_position.z() -= lowest;
  }
  standing_root_height_ = rest_pose_.root_position.z();
  leg_length_ = standing_root_height_;
}

int MjcfCharacter::character_body(int mujoco_body) const {
  auto it = std::find(mujoco_body_.begin(), mujoco_body_.end(), mujoco_body);
  return it == mujoco_body_.end() ? -1 : static_cast<int>(it - mujoco_body_.begin());
}

Pose MjcfCharacter::qpos_to_pose(const double* qpos) const {
  Pose p;
  mf::kin::qpos_to_pose(map_, qpos, p);
  return p;
}

Motion MjcfCharacter::read_motion_file(const std::string& path) const { return read_motion_qpos_csv(path, *this); }

void MjcfCharacter::write_motion_file(const Motion& motion, const std::string& path) const {
  write_motion_qpos_csv(path, *this, motion);
}

std::vector<std::string> MjcfCharacter::motion_row_columns() const { return qpos_column_names(model_); }

std::vector<double> MjcfCharacter::motion_to_rows(const Motion& motion, MotionRows) const {
  const size_t nq = static_cast<size_t>(model_.nq());
  std::vector<double> rows(motion.frames.size() * nq);
  for (size_t f = 0; f < motion.frames.size(); ++f) pose_to_qpos(motion.frames[f], rows.data() + f * nq);
  return rows;
}

Motion MjcfCharacter::motion_from_rows(const double* rows, int frames, double fps, MotionRows, const std::string&) const {
  const size_t nq = static_cast<size_t>(model_.nq());
  Motion m;
  m.fps = fps;
  m.frames.reserve(static_cast<size_t>(frames));
  for (int f = 0; f < frames; ++f) m.frames.push_back(qpos_to_pose(rows + static_cast<size_t>(f) * nq));
  return m;
}

std::unique_ptr<MjcfData> MjcfCharacter::take_data() const {
  {
    std::lock_guard<std::mutex> lock(pool_mutex_);
    if (!pool_.empty()) {
      auto d = std::move(pool_.back());
      pool_.pop_back();
      return d;
    }
  }
  return std::make_unique<MjcfData>(model_);
}
void MjcfCharacter::give_data(std::unique_ptr<MjcfData> d) const {
  std::lock_guard<std::mutex> lock(pool_mutex_);
  pool_.push_back(std::move(d));
}

void MjcfCharacter::fill_frames(const MjcfData& d, BodyFrames& out) const {
  const size_t n = mujoco_body_.size();
  out.position.resize(n);
  out.rotation.resize(n);
  for (size_t i = 0; i < n; ++i) {
    if (mujoco_site_[i] < 0) {
      out.position[i] = mjcf_body_position(model_, d, mujoco_body_[i]);
      out.rotation[i] = mjcf_body_rotation(model_, d, mujoco_body_[i]);
    } else {
      out.position[i] = mjcf_site_position(model_, d, mujoco_site_[i]);
      out.rotation[i] = Eigen::Quaterniond(mjcf_site_rotation(model_, d, mujoco_site_[i]));
    }
  }
}

void MjcfCharacter::jacobian(const MjcfData& data, int body, double* jacp, double* jacr) const {
  if (body < 0 || body >= num_bodies())
    throw MjcfError("MjcfCharacter::jacobian: body " + std::to_string(body) + " out of range [0, " +
                    std::to_string(num_bodies()) + ")");
  if (mujoco_site_[body] < 0)
    mjcf_jacobian_body(model_, data, mujoco_body_[body], jacp, jacr);
  else
    mjcf_jacobian_site(model_, data, mujoco_site_[body], jacp, jacr);
}

Eigen::Vector3d MjcfCharacter::position(const MjcfData& data, int body) const {
  if (body < 0 || body >= num_bodies())
    throw MjcfError("MjcfCharacter::position: body " + std::to_string(body) + " out of range [0, " +
                    std::to_string(num_bodies()) + ")");
  return mujoco_site_[body] < 0 ? mjcf_body_position(model_, data, mujoco_body_[body])
                                : mjcf_site_position(model_, data, mujoco_site_[body]);
}

void MjcfCharacter::forward_kinematics(const Pose& pose, BodyFrames& out) const {
  auto d = take_data();
  try {
    mf::kin::pose_to_qpos(map_, pose, d->qpos());
  } catch (...) {
    give_data(std::move(d));
    throw;
  }
  mjcf_frames(model_, *d);
  fill_frames(*d, out);
  give_data(std::move(d));
}

void MjcfCharacter::forward_kinematics_qpos(const double* qpos, BodyFrames& out) const {
  auto d = take_data();
  std::copy(qpos, qpos + model_.nq(), d->qpos());
  mjcf_frames(model_, *d);
  fill_frames(*d, out);
  give_data(std::move(d));
}

// ------------------------------------------------------------------------------------------------

MjcfModel load_mjcf_model(const std::string& path_or_name, const MjcfLoadOptions& options) {
  const bool embedded_form = path_or_name.rfind(kEmbeddedPrefix, 0) == 0;
  std::error_code ec;
  if (!embedded_form && fs::is_regular_file(path_or_name, ec)) return MjcfModel::load_file(path_or_name, options);
  const std::string asset = builtin_asset(path_or_name);
  const std::string_view text = embedded_asset(asset);
  if (text.empty()) {
    std::string builtins;
    for (std::string_view n : embedded_asset_names())
      if (n.substr(0, 7) == "models/") builtins += (builtins.empty() ? "" : ", ") + std::string(n);
    throw MjcfError("load_mjcf_model: '" + path_or_name +
                    "' is neither an MJCF file nor a built-in robot (small-humanoid, quadruped-arm; embedded: " +
                    (builtins.empty() ? "none" : builtins) + ")");
  }
  return MjcfModel::load_text(text, fs::path(asset).filename().string() + " (embedded)", "", options);
}

std::unique_ptr<MjcfCharacter> load_mjcf_character(const std::string& path_or_name, const MjcfCharacterOptions& options,
                                                   const std::vector<MjcfEndEffectorSpec>& end_effectors,
                                                   const std::vector<std::string>& feet, const MjcfLoadOptions& load) {
  auto c = std::make_unique<MjcfCharacter>(load_mjcf_model(path_or_name, load), options);
  const std::string who = "load_mjcf_character(" + c->model().label() + ")";
  auto body = [&](const std::string& n, const std::string& what) {
    const int b = c->body_index(n);
    if (b < 0) throw MjcfError(who + ": " + what + " '" + n + "' is not a body below the root '" + c->body_names()[0] + "'");
    return b;
  };
  std::vector<EndEffector> ees;
  for (const auto& s : end_effectors) {
    EndEffector e;
    e.name = s.name;
    e.body = body(s.body, "end-effector body");
    e.anchor_body = body(s.anchor, "end-effector anchor");
    e.limb_length = s.limb_length > 0 ? s.limb_length : chain_length(*c, e.anchor_body, e.body);
    ees.push_back(e);
  }
  std::vector<int> foot_ids;
  for (const auto& f : feet) foot_ids.push_back(body(f, "foot body"));
  if (!foot_ids.empty()) {
    double leg = 0;
    for (int f : foot_ids) leg = std::max(leg, chain_length(*c, 0, f));
    c->set_leg_length(leg);
  }
  c->set_end_effectors(std::move(ees));
  c->set_foot_bodies(std::move(foot_ids));
  return c;
}

std::unique_ptr<Character> load_mjcf_character(const CharacterSpec& spec) {
  MjcfCharacterOptions opt;
  opt.name = spec.name;
  opt.root_body = spec.root_body;
  const nlohmann::json& doc = spec.document;
  if (doc.is_object() && doc.contains("rest_keyframe")) {
    if (!doc.at("rest_keyframe").is_string())
      spec.fail("rest_keyframe", std::string("expected a keyframe name, found ") + doc.at("rest_keyframe").type_name());
    opt.rest_keyframe = doc.at("rest_keyframe").get<std::string>();
  }
  // Only an explicit root_forward / root_up applies to MJCF (the spec's defaults are BVH's).
  if (doc.is_object() && doc.contains("root_forward")) opt.root_forward = spec.root_forward;
  if (doc.is_object() && doc.contains("root_up")) opt.root_up = spec.root_up;

  // "sites": [{"name": n, "body": b, "pos": [x, y, z]} | {"name": n}] — added or existing sites
  // that become leaf bodies.
  MjcfLoadOptions load;
  if (doc.is_object() && doc.contains("sites")) {
    const nlohmann::json& sites = doc.at("sites");
    if (!sites.is_array()) spec.fail("sites", std::string("expected an array, found ") + sites.type_name());
    for (size_t i = 0; i < sites.size(); ++i) {
      const std::string f = "sites[" + std::to_string(i) + "]";
      const nlohmann::json& e = sites[i];
      if (!e.is_object()) spec.fail(f, std::string("expected an object, found ") + e.type_name());
      for (auto it = e.begin(); it != e.end(); ++it)
        if (it.key() != "name" && it.key() != "body" && it.key() != "pos")
          spec.fail(f + "." + it.key(), "unknown field (expected one of: name, body, pos)");
      if (!e.contains("name") || !e.at("name").is_string()) spec.fail(f + ".name", "expected a site name");
      const std::string name = e.at("name").get<std::string>();
      opt.sites.push_back(name);
      if (!e.contains("body")) {
        if (e.contains("pos")) spec.fail(f + ".pos", "a pos needs a body (the site is added to it)");
        continue;  // an existing site of the model
      }
      if (!e.at("body").is_string()) spec.fail(f + ".body", "expected a body name");
      MjcfExtraSite es;
      es.name = name;
      es.body = e.at("body").get<std::string>();
      if (e.contains("pos")) {
        const nlohmann::json& p = e.at("pos");
        if (!p.is_array() || p.size() != 3 || !p[0].is_number() || !p[1].is_number() || !p[2].is_number())
          spec.fail(f + ".pos", "expected an array of 3 numbers, found " + p.dump());
        for (int k = 0; k < 3; ++k) es.pos[k] = p[k].get<double>();
      }
      load.extra_sites.push_back(es);
    }
  }

  const std::string src = spec.resolved_source.string();
  std::unique_ptr<MjcfCharacter> c;
  try {
    MjcfModel model = src.rfind(kEmbeddedPrefix, 0) == 0 ? load_mjcf_model(src, load) : MjcfModel::load_file(src, load);
    if (!opt.root_body.empty() && model.body_id(opt.root_body) <= 0)
      spec.fail("root_body", "expected a body of " + model.label() + ", found '" + opt.root_body + "'");
    if (!opt.rest_keyframe.empty() && model.keyframe_id(opt.rest_keyframe) < 0)
      spec.fail("rest_keyframe", "expected a keyframe of " + model.label() + ", found '" + opt.rest_keyframe + "'");
    c = std::make_unique<MjcfCharacter>(std::move(model), opt);
  } catch (const MjcfError& e) {
    spec.fail("source.mjcf", e.what());
  }
  c->set_end_effectors(resolve_end_effectors(spec, *c));
  const std::vector<int> feet = resolve_feet(spec, *c);
  c->set_foot_bodies(feet);
  if (spec.leg_length) {
    c->set_leg_length(*spec.leg_length);
  } else if (!feet.empty()) {
    double leg = 0;
    for (int f : feet) leg = std::max(leg, chain_length(*c, 0, f));
    c->set_leg_length(leg);
  }
  if (spec.standing_root_height) c->set_standing_root_height(*spec.standing_root_height);
  return c;
}

}  // namespace mf::kin
