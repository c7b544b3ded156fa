// SkeletonCharacter: a BVH hierarchy as a Character (see skeleton_character.h).
#include "kinematics/character/skeleton_character.h"

#include <cmath>
#include <stdexcept>

#include "kinematics/character/rotation.h"

namespace mf::kin {

namespace {
constexpr double kRadToDeg = 180.0 / 3.14159265358979323846;

[[noreturn]] void fail(const Bvh& b, const std::string& what) {
  throw std::invalid_argument("SkeletonCharacter(" + (b.source.empty() ? std::string("<bvh>") : b.source) + "): " + what);
}

bool is_ancestor(const Bvh& b, int ancestor, int j) {
  for (int p = j; p >= 0; p = b.joints[p].parent)
    if (p == ancestor) return true;
  return false;
}
}  // namespace

SkeletonCharacter::SkeletonCharacter(const Bvh& skeleton, const SkeletonOptions& opt)
    : TabulatedCharacter(opt.name), skeleton_(skeleton) {
  skeleton_.values.clear();
  skeleton_.num_frames = 0;
  if (skeleton_.joints.empty()) fail(skeleton, "the skeleton has no joints");
  if (!(opt.scale > 0)) fail(skeleton, "scale must be positive, got " + std::to_string(opt.scale));
  if (opt.metres_per_unit < 0) fail(skeleton, "metres_per_unit must be positive or 0 (infer)");
  metres_per_unit_ = opt.metres_per_unit > 0 ? opt.metres_per_unit : infer_bvh_metres_per_unit(skeleton);
  if (!(opt.metres_per_unit > 0)) inference_note_ = "units " + describe_bvh_units_inference(skeleton);
  scale_ = opt.scale;
  length_scale_ = metres_per_unit_ * opt.scale;
  file_skeleton_ = skeleton_;
  for (BvhJoint& j : file_skeleton_.joints) {
    j.offset *= opt.scale;
    for (Eigen::Vector3d& e : j.end_sites) e *= opt.scale;
  }

  std::string up = opt.up_axis;
  if (up == "auto") {  // from the posed frames of the file itself (before values were cleared)
    const BvhUpAxisGuess g = infer_bvh_up_axis(skeleton);
    up = std::string(1, g.axis);
    inference_note_ += (inference_note_.empty() ? "" : "; ") + std::string("up axis ") + g.describe();
  }
  if (up == "y" || up == "Y") {
    axis_map_ << 0, 0, 1,  //
        1, 0, 0,           //
        0, 1, 0;
    up_axis_ = 'y';
  } else if (up == "z" || up == "Z") {
    axis_map_.setIdentity();
    up_axis_ = 'z';
  } else {
    fail(skeleton, "up_axis must be \"y\", \"z\" or \"auto\", got \"" + opt.up_axis + "\"");
  }
  axis_map_q_ = Eigen::Quaterniond(axis_map_);

  const int root = opt.root_joint.empty() ? 0 : skeleton_.find_joint(opt.root_joint);
  if (root < 0) fail(skeleton, "root joint '" + opt.root_joint + "' is not a joint of the skeleton");
  const int nj = static_cast<int>(skeleton_.joints.size());
  bvh_joint_body_.assign(nj, -1);
  for (int j = 0; j < nj; ++j) {
    if (is_ancestor(skeleton_, root, j)) {
      bvh_joint_body_[j] = static_cast<int>(body_names_.size());
      body_bvh_joint_.push_back(j);
      body_names_.push_back(skeleton_.joints[j].name);
      body_parent_.push_back(j == root ? -1 : bvh_joint_body_[skeleton_.joints[j].parent]);
      body_offset_.push_back(length_scale_ * (axis_map_ * skeleton_.joints[j].offset));
    } else if (!is_ancestor(skeleton_, j, root) && !skeleton_.joints[j].channels.empty()) {
      fail(skeleton, "joint '" + skeleton_.joints[j].name + "' is outside the subtree of the root joint '" +
                         skeleton_.joints[root].name + "' but has channels");
    }
  }
  for (int b = 1; b < num_bodies(); ++b) {
    JointInfo ji;
    ji.name = body_names_[b];
    ji.kind = JointKind::Ball;
    ji.body = b;
    ji.value_offset = 4 * (b - 1);
    joints_.push_back(ji);
  }

  // Reference frame axes in the root body's (converted) frame: columns (f, u x f, u).
  Eigen::Vector3d f = axis_map_ * opt.root_forward;
  Eigen::Vector3d u = axis_map_ * opt.root_up;
  if (f.norm() < 1e-9 || u.norm() < 1e-9) fail(skeleton, "root_forward and root_up must be non-zero");
  f.normalize();
  u = u - u.dot(f) * f;
  if (u.norm() < 1e-6) fail(skeleton, "root_forward and root_up must not be parallel");
  u.normalize();
  Eigen::Matrix3d C;
  C.col(0) = f;
  C.col(1) = u.cross(f);
  C.col(2) = u;
  root_reference_ = Eigen::Quaterniond(C).normalized();

  // Rest-pose root height: root above the lowest body in the upright rest pose; refined by the
  // spec (feet, explicit value).
  Pose rest = rest_pose();
  BodyFrames fr;
  forward_kinematics(rest, fr);
  double lowest = 0;
  for (const auto& p : fr.position) lowest = std::min(lowest, p.z());
  standing_root_height_ = -lowest;
}

Pose SkeletonCharacter::rest_pose() const {
  Pose p;
  p.root_rotation = root_reference_.conjugate();  // R_reference = identity
  p.root_position = Eigen::Vector3d(0, 0, standing_root_height_);
  p.joint_values.assign(static_cast<size_t>(num_joint_values()), 0.0);
  for (int j = 0; j + 1 < num_bodies(); ++j) p.joint_values[4 * j] = 1.0;
  return p;
}

// R_b = R_parent q_b, p_b = p_parent + R_parent offset_b
void SkeletonCharacter::forward_kinematics(const Pose& pose, BodyFrames& out) const {
  const int nb = num_bodies();
  if (static_cast<int>(pose.joint_values.size()) != num_joint_values())
    throw std::invalid_argument("SkeletonCharacter::forward_kinematics(" + name_ + "): pose has " +
                                std::to_string(pose.joint_values.size()) + " joint values, expected " +
                                std::to_string(num_joint_values()));
  out.position.resize(nb);
  out.rotation.resize(nb);
  out.position[0] = pose.root_position;
  out.rotation[0] = pose.root_rotation.normalized();
  for (int b = 1; b < nb; ++b) {
    const double* q = pose.joint_values.data() + 4 * (b - 1);
    const Eigen::Quaterniond local = Eigen::Quaterniond(q[0], q[1], q[2], q[3]).normalized();
    const int p = body_parent_[b];
    out.position[b] = out.position[p] + out.rotation[p] * body_offset_[b];
    out.rotation[b] = out.rotation[p] * local;
  }
}

Motion SkeletonCharacter::motion_from_bvh(const Bvh& clip) const {
  const std::string src = clip.source.empty() ? "<bvh>" : clip.source;
  if (clip.joints.size() != skeleton_.joints.size())
    throw std::invalid_argument(src + ": clip has " + std::to_string(clip.joints.size()) + " joints, character '" +
                                name_ + "' (" + skeleton_.source + ") has " + std::to_string(skeleton_.joints.size()));
  for (size_t j = 0; j < clip.joints.size(); ++j) {
    if (clip.joints[j].name != skeleton_.joints[j].name || clip.joints[j].parent != skeleton_.joints[j].parent)
      throw std::invalid_argument(src + ": joint " + std::to_string(j) + " is '" + clip.joints[j].name +
                                  "', character '" + name_ + "' expects '" + skeleton_.joints[j].name +
                                  "' with the same parent");
  }
  // Same names are not enough: the clip's joint rest frames must be the skeleton's, which shows
  // in the bone directions (lengths may differ; the character keeps its own offsets).
  for (int b = 1; b < num_bodies(); ++b) {
    const int j = body_bvh_joint_[b];
    const Eigen::Vector3d a = clip.joints[j].offset, o = skeleton_.joints[j].offset;
    if (a.norm() < 1e-9 * (1.0 + o.norm()) || o.norm() < 1e-9 * (1.0 + a.norm())) continue;
    if (a.normalized().dot(o.normalized()) < 0.9)
      throw std::invalid_argument(src + ": joint '" + clip.joints[j].name + "' has its bone along a different direction than in " +
                                  "character '" + name_ + "' (" + skeleton_.source + "): the clip comes from a skeleton " +
                                  "with other joint rest frames");
  }
  // The clip's size: summed bone length against the skeleton file's (see the header).
  double clip_bones = 0, skeleton_bones = 0;
  for (int b = 1; b < num_bodies(); ++b) {
    clip_bones += clip.joints[body_bvh_joint_[b]].offset.norm();
    skeleton_bones += skeleton_.joints[body_bvh_joint_[b]].offset.norm();
  }
  const double size = skeleton_bones > 0 ? clip_bones / skeleton_bones : 1.0;
  const double midpoint = std::sqrt(scale_);
  const bool true_size = scale_ != 1.0 && (scale_ < 1.0 ? size < midpoint : size > midpoint);
  const double metres_per_clip_unit = true_size ? metres_per_unit_ : length_scale_;

  Motion m;
  m.fps = clip.fps();
  m.frames.resize(clip.num_frames);
  const int root = body_bvh_joint_[0];
  std::vector<int> chain;  // ancestors of the root, top first, then the root
  for (int p = root; p >= 0; p = clip.joints[p].parent) chain.insert(chain.begin(), p);
  const Eigen::Quaterniond Pq = axis_map_q_, Pinv = axis_map_q_.conjugate();
  for (int f = 0; f < clip.num_frames; ++f) {
    const double* row = clip.frame(f);
    Eigen::Vector3d pos = Eigen::Vector3d::Zero();
    Eigen::Quaterniond rot = Eigen::Quaterniond::Identity();
    for (int j : chain) {
      Eigen::Vector3d t;
      Eigen::Quaterniond r;
      bvh_local_transform(clip, j, row, t, r);
      pos = pos + rot * t;
      rot = rot * r;
    }
    Pose& pose = m.frames[f];
    pose.root_position = metres_per_clip_unit * (axis_map_ * pos);
    pose.root_rotation = (Pq * rot * Pinv).normalized();
    pose.joint_values.resize(static_cast<size_t>(num_joint_values()));
    for (int b = 1; b < num_bodies(); ++b) {
      Eigen::Vector3d t;
      Eigen::Quaterniond r;
      bvh_local_transform(clip, body_bvh_joint_[b], row, t, r);
      const Eigen::Quaterniond q = (Pq * r * Pinv).normalized();
      double* out = pose.joint_values.data() + 4 * (b - 1);
      out[0] = q.w();
      out[1] = q.x();
      out[2] = q.y();
      out[3] = q.z();
    }
  }
  return m;
}

namespace {
// Writes the rotation channels of `joint` for rotation q (file frame) into row.
void write_rotation_channels(const BvhJoint& joint, const Eigen::Quaterniond& q, double* row) {
  int order[3];
  int n = 0;
  for (BvhChannel c : joint.channels)
    if (is_rotation(c)) order[n++] = channel_axis(c);
  if (n == 0) return;
  const int listed = n;
  // Fewer than three rotation channels: complete the order with the missing axes; the extra
  // angles are dropped (a joint with fewer channels cannot hold a general rotation).
  for (int a = 0; a < 3 && n < 3; ++a) {
    bool used = false;
    for (int k = 0; k < n; ++k) used |= order[k] == a;
    if (!used) order[n++] = a;
  }
  double angles[3];
  quaternion_to_euler(q, order, angles);
  int k = 0;
  for (size_t c = 0; c < joint.channels.size() && k < listed; ++c)
    if (is_rotation(joint.channels[c])) row[joint.channel_offset + c] = angles[k++] * kRadToDeg;
}
void write_position_channels(const BvhJoint& joint, const Eigen::Vector3d& t, double* row) {
  for (size_t c = 0; c < joint.channels.size(); ++c)
    if (!is_rotation(joint.channels[c])) row[joint.channel_offset + c] = t[channel_axis(joint.channels[c])];
}
}  // namespace

Bvh SkeletonCharacter::motion_to_bvh(const Motion& motion) const {
  return encode_bvh(motion, file_skeleton_, metres_per_unit_);
}

std::vector<double> SkeletonCharacter::motion_to_skeleton_channels(const Motion& motion) const {
  return encode_bvh(motion, skeleton_, length_scale_).values;
}

Motion SkeletonCharacter::read_motion_file(const std::string& path) const { return motion_from_bvh(read_bvh(path)); }

void SkeletonCharacter::write_motion_file(const Motion& motion, const std::string& path) const {
  write_bvh(motion_to_bvh(motion), path);
}

std::vector<std::string> SkeletonCharacter::motion_row_columns() const {
  std::vector<std::string> columns(static_cast<size_t>(skeleton_.num_channels));
  for (const BvhJoint& j : skeleton_.joints)
    for (size_t c = 0; c < j.channels.size(); ++c)
      columns[static_cast<size_t>(j.channel_offset) + c] = j.name + "." + bvh_channel_name(j.channels[c]);
  return columns;
}

std::vector<double> SkeletonCharacter::motion_to_rows(const Motion& motion, MotionRows encoding) const {
  return encoding == MotionRows::File ? motion_to_bvh(motion).values : motion_to_skeleton_channels(motion);
}

// The rows under the hierarchy they were written with (the header's size tells motion_from_bvh
// how to read the root translation).
Motion SkeletonCharacter::motion_from_rows(const double* rows, int frames, double fps, MotionRows encoding,
                                           const std::string& source) const {
  Bvh b = encoding == MotionRows::File ? file_skeleton_ : skeleton_;
  b.source = source;
  b.num_frames = frames;
  b.frame_time = 1.0 / fps;
  b.values.assign(rows, rows + static_cast<size_t>(frames) * b.num_channels);
  Motion m = motion_from_bvh(b);
  m.fps = fps;
  return m;
}

// Channel rows for `header` (skeleton_ or file_skeleton_), whose lengths are in units of
// `metres_per_header_unit`: root position = P^T p_root / units - (offsets above the root).
Bvh SkeletonCharacter::encode_bvh(const Motion& motion, const Bvh& header, double metres_per_header_unit) const {
  Bvh out = header;
  out.frame_time = 1.0 / motion.fps;
  out.num_frames = static_cast<int>(motion.frames.size());
  out.values.assign(static_cast<size_t>(out.num_frames) * out.num_channels, 0.0);
  const int root = body_bvh_joint_[0];
  // Ancestors of the root: identity rotation, position channels = offset; their translation sum.
  Eigen::Vector3d above = Eigen::Vector3d::Zero();
  for (int p = header.joints[root].parent; p >= 0; p = header.joints[p].parent) above += header.joints[p].offset;
  const Eigen::Quaterniond Pq = axis_map_q_, Pinv = axis_map_q_.conjugate();
  const Eigen::Matrix3d Pt = axis_map_.transpose();
  for (int f = 0; f < out.num_frames; ++f) {
    const Pose& pose = motion.frames[f];
    if (static_cast<int>(pose.joint_values.size()) != num_joint_values())
      throw std::invalid_argument("SkeletonCharacter::motion_to_bvh(" + name_ + "): frame " + std::to_string(f) +
                                  " has " + std::to_string(pose.joint_values.size()) + " joint values, expected " +
                                  std::to_string(num_joint_values()));
    double* row = out.frame(f);
    for (int j = 0; j < static_cast<int>(header.joints.size()); ++j) {
      const BvhJoint& jt = header.joints[j];
      const int b = bvh_joint_body_[j];
      if (b < 0) {  // above the root (or unused): rest values
        write_position_channels(jt, jt.offset, row);
        continue;
      }
      if (b == 0) {
        const Eigen::Vector3d pos_file = Pt * pose.root_position / metres_per_header_unit - above;
        write_position_channels(jt, pos_file, row);
        write_rotation_channels(jt, (Pinv * pose.root_rotation.normalized() * Pq).normalized(), row);
      } else {
        const double* q = pose.joint_values.data() + 4 * (b - 1);
        const Eigen::Quaterniond local(q[0], q[1], q[2], q[3]);
        write_position_channels(jt, jt.offset, row);
        write_rotation_channels(jt, (Pinv * local.normalized() * Pq).normalized(), row);
      }
    }
  }
  return out;
}

}  // namespace mf::kin
