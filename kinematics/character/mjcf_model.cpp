// MuJoCo wrapper (see mjcf_model.h). The only file besides mjcf_rewrite.cpp that includes
// MuJoCo's headers.
#include "kinematics/character/mjcf_model.h"

#include <mujoco/mujoco.h>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <iostream>
#include <limits>
#include <mutex>

namespace mf::kin {
namespace {

// MuJoCo's defaults write MUJOCO_LOG.TXT and, on error, wait for Enter and exit. Ours print to
// stderr; an error inside MuJoCo is an internal bug here (ids are checked before every call),
// so it aborts with the message rather than unwinding through C frames.
void mujoco_warning(const char* msg) { std::fprintf(stderr, "moreflow: MuJoCo warning: %s\n", msg); }
void mujoco_error(const char* msg) {
  std::fprintf(stderr, "moreflow: MuJoCo error: %s\n", msg);
  std::abort();
}
void install_mujoco_handlers() {
  static std::once_flag once;
  std::call_once(once, [] {
    if (!mju_user_warning) mju_user_warning = mujoco_warning;
    if (!mju_user_error) mju_user_error = mujoco_error;
  });
}

std::mutex& load_mutex() {  // mj_loadXML keeps a global "last model"; serialise loads
  static std::mutex m;
  return m;
}

void check_id(const char* fn, const char* what, int id, int n) {
  if (id < 0 || id >= n)
    throw MjcfError(std::string(fn) + ": " + what + " id " + std::to_string(id) + " out of range [0, " +
                    std::to_string(n) + ")");
}

std::string name_of(const mjModel* m, int type, int id) {
  const char* s = mj_id2name(m, type, id);
  return s ? s : "";
}

}  // namespace

// ------------------------------------------------------------------------------------------------
// Loading.

MjcfModel MjcfModel::compile(MjcfRewrite rw, const MjcfLoadOptions& options) {
  install_mujoco_handlers();
  std::ostream& warn = options.warnings ? *options.warnings : std::cerr;
  if (options.print_warnings)
    for (const auto& n : rw.notes) warn << n.message << "\n";

  // Hand MuJoCo the rewritten text through its virtual file system (no temp file). The VFS
  // struct holds 2000 file names of 1000 bytes: heap, not stack. Asset paths in the text are
  // absolute, so MuJoCo reads meshes from disk.
  auto vfs = std::make_unique<mjVFS>();
  mj_defaultVFS(vfs.get());
  const std::string vname = "moreflow_rewritten.xml";
  if (mj_makeEmptyFileVFS(vfs.get(), vname.c_str(), static_cast<int>(rw.xml.size())) != 0)
    throw MjcfError("MjcfModel::load: " + rw.label + ": cannot create MuJoCo's virtual file");
  const int idx = mj_findFileVFS(vfs.get(), vname.c_str());
  std::memcpy(vfs->filedata[idx], rw.xml.data(), rw.xml.size());

  char error[4096] = {0};
  mjModel* m = nullptr;
  {
    std::lock_guard<std::mutex> lock(load_mutex());
    m = mj_loadXML(vname.c_str(), vfs.get(), error, sizeof(error));
    mj_freeLastXML();
  }
  mj_deleteVFS(vfs.get());
  if (!m)
    throw MjcfError("MjcfModel::load: " + rw.label + ": MuJoCo " + mj_versionString() + " rejected the model: " +
                    rw.translate_error(error));
  if (error[0] && options.print_warnings)
    warn << "moreflow: " << rw.label << ": MuJoCo: " << rw.translate_error(error) << "\n";

  MjcfModel out;
  out.m_ = m;
  out.label_ = rw.label;
  out.path_ = rw.path;
  out.notes_ = std::move(rw.notes);
  out.index_joints();
  return out;
}

MjcfModel MjcfModel::load_text(std::string_view xml, const std::string& label, const std::string& base_dir,
                               const MjcfLoadOptions& options) {
  return compile(rewrite_mjcf_text(xml, label, base_dir, options.extra_sites), options);
}

MjcfModel MjcfModel::load_file(const std::string& path, const MjcfLoadOptions& options) {
  return compile(rewrite_mjcf_file(path, options.extra_sites), options);
}

MjcfModel::MjcfModel(MjcfModel&& o) noexcept
    : m_(o.m_), label_(std::move(o.label_)), path_(std::move(o.path_)), notes_(std::move(o.notes_)),
      joints_(std::move(o.joints_)) {
  o.m_ = nullptr;
}
MjcfModel& MjcfModel::operator=(MjcfModel&& o) noexcept {
  if (this != &o) {
    if (m_) mj_deleteModel(m_);
    m_ = o.m_;
    o.m_ = nullptr;
    label_ = std::move(o.label_);
    path_ = std::move(o.path_);
    notes_ = std::move(o.notes_);
    joints_ = std::move(o.joints_);
  }
  return *this;
}
MjcfModel::~MjcfModel() {
  if (m_) mj_deleteModel(m_);
}

void MjcfModel::index_joints() {
  joints_.clear();
  for (int j = 0; j < m_->njnt; ++j) {
    MjcfJoint J;
    J.name = name_of(m_, mjOBJ_JOINT, j);
    J.type = static_cast<MjcfJointType>(m_->jnt_type[j]);
    J.body = m_->jnt_bodyid[j];
    J.qpos_adr = m_->jnt_qposadr[j];
    J.dof_adr = m_->jnt_dofadr[j];
    J.limited = m_->jnt_limited[j] != 0;
    J.lower = m_->jnt_range[2 * j];
    J.upper = m_->jnt_range[2 * j + 1];
    J.axis = Eigen::Vector3d(m_->jnt_axis[3 * j], m_->jnt_axis[3 * j + 1], m_->jnt_axis[3 * j + 2]);
    joints_.push_back(std::move(J));
  }
}

int MjcfModel::nq() const { return m_->nq; }
int MjcfModel::nv() const { return m_->nv; }
int MjcfModel::nbody() const { return m_->nbody; }
int MjcfModel::nsite() const { return m_->nsite; }
int MjcfModel::ngeom() const { return m_->ngeom; }
int MjcfModel::count_joints(MjcfJointType type) const {
  return static_cast<int>(std::count_if(joints_.begin(), joints_.end(), [&](const MjcfJoint& j) { return j.type == type; }));
}
int MjcfModel::body_id(std::string_view n) const { return mj_name2id(m_, mjOBJ_BODY, std::string(n).c_str()); }
int MjcfModel::site_id(std::string_view n) const { return mj_name2id(m_, mjOBJ_SITE, std::string(n).c_str()); }
int MjcfModel::joint_id(std::string_view n) const { return mj_name2id(m_, mjOBJ_JOINT, std::string(n).c_str()); }
int MjcfModel::geom_id(std::string_view n) const { return mj_name2id(m_, mjOBJ_GEOM, std::string(n).c_str()); }
int MjcfModel::keyframe_id(std::string_view n) const { return mj_name2id(m_, mjOBJ_KEY, std::string(n).c_str()); }
std::string MjcfModel::body_name(int b) const {
  check_id("MjcfModel::body_name", "body", b, m_->nbody);
  return name_of(m_, mjOBJ_BODY, b);
}
std::string MjcfModel::site_name(int s) const {
  check_id("MjcfModel::site_name", "site", s, m_->nsite);
  return name_of(m_, mjOBJ_SITE, s);
}
std::string MjcfModel::geom_name(int g) const {
  check_id("MjcfModel::geom_name", "geom", g, m_->ngeom);
  return name_of(m_, mjOBJ_GEOM, g);
}
int MjcfModel::body_parent(int b) const {
  check_id("MjcfModel::body_parent", "body", b, m_->nbody);
  return b == 0 ? -1 : m_->body_parentid[b];
}
int MjcfModel::site_body(int s) const {
  check_id("MjcfModel::site_body", "site", s, m_->nsite);
  return m_->site_bodyid[s];
}
int MjcfModel::geom_body(int g) const {
  check_id("MjcfModel::geom_body", "geom", g, m_->ngeom);
  return m_->geom_bodyid[g];
}
int MjcfModel::first_body_below_world() const { return m_->nbody > 1 ? 1 : -1; }
const double* MjcfModel::qpos0() const { return m_->qpos0; }
const double* MjcfModel::keyframe_qpos(int key) const {
  check_id("MjcfModel::keyframe_qpos", "keyframe", key, m_->nkey);
  return m_->key_qpos + static_cast<size_t>(key) * m_->nq;
}

// ------------------------------------------------------------------------------------------------
// Data.

MjcfData::MjcfData(const MjcfModel& model) {
  d_ = mj_makeData(model.raw());
  if (!d_) throw MjcfError("MjcfData: " + model.label() + ": MuJoCo could not allocate mjData");
}
MjcfData::MjcfData(MjcfData&& o) noexcept : d_(o.d_) { o.d_ = nullptr; }
MjcfData& MjcfData::operator=(MjcfData&& o) noexcept {
  if (this != &o) {
    if (d_) mj_deleteData(d_);
    d_ = o.d_;
    o.d_ = nullptr;
  }
  return *this;
}
MjcfData::~MjcfData() {
  if (d_) mj_deleteData(d_);
}
double* MjcfData::qpos() { return d_->qpos; }
const double* MjcfData::qpos() const { return d_->qpos; }

// ------------------------------------------------------------------------------------------------
// Kinematics.

void mjcf_kinematics(const MjcfModel& model, MjcfData& data) {
  mj_kinematics(model.raw(), data.raw());
  mj_comPos(model.raw(), data.raw());
}
void mjcf_frames(const MjcfModel& model, MjcfData& data) { mj_kinematics(model.raw(), data.raw()); }

Eigen::Vector3d mjcf_body_position(const MjcfModel& model, const MjcfData& data, int body) {
  check_id("mjcf_body_position", "body", body, model.nbody());
  return Eigen::Map<const Eigen::Vector3d>(data.raw()->xpos + 3 * body);
}
Eigen::Quaterniond mjcf_body_rotation(const MjcfModel& model, const MjcfData& data, int body) {
  check_id("mjcf_body_rotation", "body", body, model.nbody());
  const double* q = data.raw()->xquat + 4 * body;
  return Eigen::Quaterniond(q[0], q[1], q[2], q[3]);
}
Eigen::Vector3d mjcf_site_position(const MjcfModel& model, const MjcfData& data, int site) {
  check_id("mjcf_site_position", "site", site, model.nsite());
  return Eigen::Map<const Eigen::Vector3d>(data.raw()->site_xpos + 3 * site);
}
Eigen::Matrix3d mjcf_site_rotation(const MjcfModel& model, const MjcfData& data, int site) {
  check_id("mjcf_site_rotation", "site", site, model.nsite());
  // MuJoCo's xmat is row-major; Eigen's Map of a row-major 3x3.
  return Eigen::Map<const Eigen::Matrix<double, 3, 3, Eigen::RowMajor>>(data.raw()->site_xmat + 9 * site);
}

void mjcf_jacobian_body(const MjcfModel& model, const MjcfData& data, int body, double* jacp, double* jacr) {
  check_id("mjcf_jacobian_body", "body", body, model.nbody());
  mj_jacBody(model.raw(), data.raw(), jacp, jacr, body);
}
void mjcf_jacobian_site(const MjcfModel& model, const MjcfData& data, int site, double* jacp, double* jacr) {
  check_id("mjcf_jacobian_site", "site", site, model.nsite());
  mj_jacSite(model.raw(), data.raw(), jacp, jacr, site);
}

void mjcf_integrate(const MjcfModel& model, double* qpos, const double* dq, double scale) {
  mj_integratePos(model.raw(), qpos, dq, scale);
}

void mjcf_clamp_to_limits(const MjcfModel& model, double* qpos) {
  for (const MjcfJoint& j : model.joints())
    if (j.limited && (j.type == MjcfJointType::Hinge || j.type == MjcfJointType::Slide))
      qpos[j.qpos_adr] = std::clamp(qpos[j.qpos_adr], j.lower, j.upper);
}

int mjcf_self_contacts(const MjcfModel& model, MjcfData& data, std::vector<MjcfContact>& out) {
  const mjModel* m = model.raw();
  mjData* d = data.raw();
  mj_collision(m, d);
  out.clear();
  for (int i = 0; i < d->ncon; ++i) {
    const mjContact& c = d->contact[i];
    const int b1 = m->geom_bodyid[c.geom1], b2 = m->geom_bodyid[c.geom2];
    if (b1 == 0 || b2 == 0 || m->body_rootid[b1] != m->body_rootid[b2]) continue;
    MjcfContact k;
    k.geom1 = c.geom1;
    k.geom2 = c.geom2;
    k.body1 = b1;
    k.body2 = b2;
    k.distance = c.dist;
    k.position = Eigen::Vector3d(c.pos[0], c.pos[1], c.pos[2]);
    k.normal = Eigen::Vector3d(c.frame[0], c.frame[1], c.frame[2]);
    out.push_back(k);
  }
  return static_cast<int>(out.size());
}

double mjcf_geom_lowest_z(const MjcfModel& model, const MjcfData& data, int geom) {
  check_id("mjcf_geom_lowest_z", "geom", geom, model.ngeom());
  const mjModel* m = model.raw();
  const double* p = data.raw()->geom_xpos + 3 * geom;
  const double* R = data.raw()->geom_xmat + 9 * geom;  // row-major; row 2 = world z of the local axes
  const double* s = m->geom_size + 3 * geom;
  const double rx = std::fabs(R[6]), ry = std::fabs(R[7]), rz = std::fabs(R[8]);
  switch (m->geom_type[geom]) {
    case mjGEOM_SPHERE: return p[2] - s[0];
    case mjGEOM_CAPSULE: return p[2] - rz * s[1] - s[0];
    case mjGEOM_CYLINDER: return p[2] - rz * s[1] - s[0] * std::sqrt(std::max(0.0, 1 - rz * rz));
    case mjGEOM_BOX: return p[2] - rx * s[0] - ry * s[1] - rz * s[2];
    case mjGEOM_ELLIPSOID:
      return p[2] - std::sqrt(R[6] * R[6] * s[0] * s[0] + R[7] * R[7] * s[1] * s[1] + R[8] * R[8] * s[2] * s[2]);
    case mjGEOM_MESH: {
      const int mesh = m->geom_dataid[geom];
      if (mesh < 0) return std::numeric_limits<double>::infinity();
      const float* v = m->mesh_vert + 3 * static_cast<size_t>(m->mesh_vertadr[mesh]);
      double lo = std::numeric_limits<double>::infinity();
      for (int i = 0; i < m->mesh_vertnum[mesh]; ++i)
        lo = std::min(lo, p[2] + R[6] * v[3 * i] + R[7] * v[3 * i + 1] + R[8] * v[3 * i + 2]);
      return lo;
    }
    default: return std::numeric_limits<double>::infinity();
  }
}

double mjcf_lowest_z(const MjcfModel& model, const MjcfData& data, int root_body) {
  check_id("mjcf_lowest_z", "body", root_body, model.nbody());
  const mjModel* m = model.raw();
  auto in_subtree = [&](int b) {
    for (; b > 0; b = m->body_parentid[b])
      if (b == root_body) return true;
    return root_body == 0;
  };
  // the colliding geoms first; the others (visual meshes: many vertices) only when none collides
  double lo_collide = std::numeric_limits<double>::infinity(), lo_all = lo_collide;
  for (int g = 0; g < m->ngeom; ++g)
    if ((m->geom_contype[g] || m->geom_conaffinity[g]) && in_subtree(m->geom_bodyid[g]))
      lo_collide = std::min(lo_collide, mjcf_geom_lowest_z(model, data, g));
  if (std::isfinite(lo_collide)) return lo_collide;
  for (int g = 0; g < m->ngeom; ++g)
    if (in_subtree(m->geom_bodyid[g])) lo_all = std::min(lo_all, mjcf_geom_lowest_z(model, data, g));
  return lo_all;
}

// ------------------------------------------------------------------------------------------------
// Pose <-> qpos.

MjcfPoseMap mjcf_pose_map(const MjcfModel& model, int root_body) {
  const mjModel* m = model.raw();
  if (root_body <= 0 || root_body >= m->nbody)
    throw MjcfError("mjcf_pose_map: " + model.label() + ": root body id " + std::to_string(root_body) +
                    " is not a body below the world (model has " + std::to_string(m->nbody - 1) + ")");
  MjcfPoseMap map;
  map.root_body = root_body;
  map.qpos0.assign(m->qpos0, m->qpos0 + m->nq);
  const std::string root_name = model.body_name(root_body);
  for (int b = m->body_parentid[root_body]; b > 0; b = m->body_parentid[b])
    if (m->body_jntnum[b] > 0)
      throw MjcfError("mjcf_pose_map: " + model.label() + ": body '" + model.body_name(b) + "' above the root '" +
                      root_name + "' has joints; the root must be the top moving body");
  auto in_subtree = [&](int b) {
    for (; b > 0; b = m->body_parentid[b])
      if (b == root_body) return true;
    return false;
  };
  for (const MjcfJoint& j : model.joints()) {
    if (!in_subtree(j.body)) continue;
    if (j.type == MjcfJointType::Free) {
      if (j.body != root_body)
        throw MjcfError("mjcf_pose_map: " + model.label() + ": free joint '" + j.name + "' on body '" +
                        model.body_name(j.body) + "' below the root '" + root_name + "' is not supported");
      map.root_qpos = j.qpos_adr;
      continue;
    }
    const int width = j.type == MjcfJointType::Ball ? 4 : 1;
    map.joints.push_back(static_cast<int>(&j - model.joints().data()));
    for (int k = 0; k < width; ++k) map.value_qpos.push_back(j.qpos_adr + k);
  }
  if (map.root_qpos < 0) {  // fixed base: the root's frame relative to the world at qpos0
    MjcfData d(model);
    mjcf_kinematics(model, d);
    map.fixed_root_position = mjcf_body_position(model, d, root_body);
    map.fixed_root_rotation = mjcf_body_rotation(model, d, root_body);
  }
  return map;
}

void pose_to_qpos(const MjcfPoseMap& map, const Pose& pose, double* qpos) {
  if (pose.joint_values.size() != map.value_qpos.size())
    throw MjcfError("pose_to_qpos: expected " + std::to_string(map.value_qpos.size()) + " joint values, got " +
                    std::to_string(pose.joint_values.size()));
  std::copy(map.qpos0.begin(), map.qpos0.end(), qpos);
  if (map.root_qpos >= 0) {
    double* r = qpos + map.root_qpos;
    r[0] = pose.root_position.x();
    r[1] = pose.root_position.y();
    r[2] = pose.root_position.z();
    r[3] = pose.root_rotation.w();
    r[4] = pose.root_rotation.x();
    r[5] = pose.root_rotation.y();
    r[6] = pose.root_rotation.z();
  }
  for (size_t i = 0; i < map.value_qpos.size(); ++i) qpos[map.value_qpos[i]] = pose.joint_values[i];
}

void qpos_to_pose(const MjcfPoseMap& map, const double* qpos, Pose& pose) {
  if (map.root_qpos >= 0) {
    const double* r = qpos + map.root_qpos;
    pose.root_position = Eigen::Vector3d(r[0], r[1], r[2]);
    pose.root_rotation = Eigen::Quaterniond(r[3], r[4], r[5], r[6]);
  } else {
    pose.root_position = map.fixed_root_position;
    pose.root_rotation = map.fixed_root_rotation;
  }
  pose.joint_values.resize(map.value_qpos.size());
  for (size_t i = 0; i < map.value_qpos.size(); ++i) pose.joint_values[i] = qpos[map.value_qpos[i]];
}

}  // namespace mf::kin
