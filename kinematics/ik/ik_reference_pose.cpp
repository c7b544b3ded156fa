// The pose the IK treats as a skeleton character's rest (ik_reference_pose in ik.h): every
// rest-pose quantity of the retargeter (root and foot heights, foot offsets, the rotation maps
// of the orientation tasks and of the skeleton rotation copy) assumes the source and target
// rest poses are the same posture. The built-in human is a T-pose at zero rotations; a capture
// skeleton such as Bandai Namco's is not (its zero pose has every bone along its parent's x
// axis: a straight line), so its T-pose is built here:
//   1. a frame F of the character's own source clip nearest the template (least bone-direction
//      deviation), heading removed;
//   2. per body in tree order, starting from F's local rotation on top of the new parent:
//      two or more children -> the rotation that best maps its child bone directions onto the
//      template's (Kabsch); one child -> the smallest rotation (swing) taking that bone onto the
//      template direction, keeping F's twist; none -> F's local rotation;
//   3. root at the standing height (lowest foot body on z = 0).
// Template directions: the built-in human's rest pose in its reference frame, matched by body
// name. A character whose zero pose is already within 10 degrees of the template on every
// matched bone (human, half-human) keeps its own rest pose, bit for bit.
#include <Eigen/SVD>

#include <algorithm>
#include <cmath>
#include <limits>
#include <map>

#include "kinematics/formats/bvh.h"
#include "kinematics/ik/ik.h"
#include "kinematics/character/rotation.h"
#include "kinematics/character/skeleton_character.h"

namespace mf::kin {

namespace {

// Template bone directions by child name: unit vector from the parent's position to the child's
// in the built-in human's rest pose, reference frame (X forward, Y left, Z up).
struct TemplateBones {
  std::map<std::string, std::pair<std::string, Eigen::Vector3d>> by_child;  // child -> (parent, direction)
};

const TemplateBones& template_bones() {
  static const TemplateBones t = [] {
    TemplateBones out;
    const LoadedCharacter h = load_character_by_name("human");
    const Character& c = *h.character;
    BodyFrames f;
    c.forward_kinematics(c.rest_pose(), f);
    const Eigen::Quaterniond ref = (f.rotation[0] * c.root_reference()).normalized();
    for (int b = 1; b < c.num_bodies(); ++b) {
      const int p = c.body_parent()[b];
      const Eigen::Vector3d d = ref.conjugate() * (f.position[b] - f.position[p]);
      if (d.norm() > 1e-6) out.by_child[c.body_names()[b]] = {c.body_names()[p], d.normalized()};
    }
    return out;
  }();
  return t;
}

// Matched bones of a character: (parent body, child body, template direction).
struct Bone {
  int parent = -1, child = -1;
  Eigen::Vector3d dir;
};
std::vector<Bone> matched_bones(const SkeletonCharacter& c) {
  std::vector<Bone> out;
  const TemplateBones& t = template_bones();
  for (int b = 1; b < c.num_bodies(); ++b) {
    const int p = c.body_parent()[b];
    auto it = t.by_child.find(c.body_names()[b]);
    if (it == t.by_child.end() || it->second.first != c.body_names()[p] || c.body_offsets()[b].norm() < 1e-9) continue;
    out.push_back({p, b, it->second.second});
  }
  return out;
}

// Largest angle (rad) between a pose's bone directions (reference frame) and the template's.
double max_bone_deviation(const SkeletonCharacter& c, const std::vector<Bone>& bones, const BodyFrames& f) {
  const Eigen::Quaterniond ref = (f.rotation[0] * c.root_reference()).normalized();
  const Eigen::Quaterniond h = yaw_rotation(-heading_yaw(ref));
  double worst = 0;
  for (const Bone& b : bones) {
    const Eigen::Vector3d d = (h * (f.position[b.child] - f.position[b.parent])).normalized();
    worst = std::max(worst, std::acos(std::clamp(d.dot(b.dir), -1.0, 1.0)));
  }
  return worst;
}

// Sum over bones of (1 - cos) between a frame's bone directions (heading removed) and the template.
double total_bone_deviation(const SkeletonCharacter& c, const std::vector<Bone>& bones, const BodyFrames& f) {
  const Eigen::Quaterniond ref = (f.rotation[0] * c.root_reference()).normalized();
  const Eigen::Quaterniond h = yaw_rotation(-heading_yaw(ref));
  double s = 0;
  for (const Bone& b : bones) s += 1 - (h * (f.position[b.child] - f.position[b.parent])).normalized().dot(b.dir);
  return s;
}

}  // namespace

Pose ik_reference_pose(const LoadedCharacter& lc) {
  const auto* sc = dynamic_cast<const SkeletonCharacter*>(lc.character.get());
  if (!sc) return lc.character->rest_pose();
  const SkeletonCharacter& c = *sc;
  const std::vector<Bone> bones = matched_bones(c);
  const Pose rest = c.rest_pose();
  BodyFrames f;
  c.forward_kinematics(rest, f);
  const double kTolerance = 10.0 * M_PI / 180.0;
  if (bones.size() < 3 || max_bone_deviation(c, bones, f) < kTolerance) return rest;

  // 1. The frame nearest the template in the character's own clip (else the zero pose).
  Pose frame = rest;
  if (!lc.spec.resolved_source.empty() && !is_embedded_path(lc.spec.resolved_source)) {
    try {
      const Motion m = c.motion_from_bvh(read_bvh(lc.spec.resolved_source.string()));
      double best = std::numeric_limits<double>::infinity();
      for (const Pose& p : m.frames) {
        c.forward_kinematics(p, f);
        const double d = total_bone_deviation(c, bones, f);
        if (d < best) best = d, frame = p;
      }
    } catch (const std::exception&) {
      frame = rest;  // no usable clip: twist from the zero pose
    }
  }
  c.forward_kinematics(frame, f);
  const Eigen::Quaterniond h = yaw_rotation(-heading_yaw((f.rotation[0] * c.root_reference()).normalized()));
  const int nb = c.num_bodies();
  std::vector<Eigen::Quaterniond> W(nb);  // F's world rotations, heading removed
  for (int b = 0; b < nb; ++b) W[b] = (h * f.rotation[b]).normalized();

  // 2. Per body, parents first (body indices are in tree order).
  std::vector<std::vector<const Bone*>> children(nb);
  for (const Bone& b : bones) children[b.parent].push_back(&b);
  std::vector<Eigen::Quaterniond> R(nb);
  for (int b = 0; b < nb; ++b) {
    const int p = c.body_parent()[b];
    Eigen::Quaterniond r = p < 0 ? W[0] : (R[p] * W[p].conjugate() * W[b]).normalized();
    const auto& kids = children[b];
    if (kids.size() >= 2) {
      // Kabsch: R = argmin sum |R a_i - d_i|^2 with a_i the child directions in b's frame.
      Eigen::Matrix3d H = Eigen::Matrix3d::Zero();
      for (const Bone* k : kids) H += c.body_offsets()[k->child].normalized() * k->dir.transpose();
      Eigen::JacobiSVD<Eigen::Matrix3d> svd(H, Eigen::ComputeFullU | Eigen::ComputeFullV);
      Eigen::Matrix3d D = Eigen::Matrix3d::Identity();
      D(2, 2) = (svd.matrixV() * svd.matrixU().transpose()).determinant() < 0 ? -1 : 1;
      const Eigen::Matrix3d Rk = svd.matrixV() * D * svd.matrixU().transpose();
      // Collinear children (rank < 2) leave the twist free: keep F's then.
      if (svd.singularValues()(1) > 1e-3 * svd.singularValues()(0)) r = Eigen::Quaterniond(Rk).normalized();
      else r = (Eigen::Quaterniond::FromTwoVectors(r * c.body_offsets()[kids[0]->child], kids[0]->dir) * r).normalized();
    } else if (kids.size() == 1) {
      r = (Eigen::Quaterniond::FromTwoVectors(r * c.body_offsets()[kids[0]->child], kids[0]->dir) * r).normalized();
    }
    R[b] = r;
  }
  Pose out = rest;
  // World rotations are in the reference frame; the root's world rotation is R_0 (reference = R_0 root_reference).
  out.root_rotation = R[0];
  for (int b = 1; b < nb; ++b) {
    Eigen::Quaterniond local = (R[c.body_parent()[b]].conjugate() * R[b]).normalized();
    if (local.w() < 0) local.coeffs() *= -1;
    double* v = out.joint_values.data() + 4 * (b - 1);
    v[0] = local.w(), v[1] = local.x(), v[2] = local.y(), v[3] = local.z();
  }
  // The root's heading must be +X: R_0 root_reference has yaw 0 up to the Kabsch fit; remove what remains.
  const double yaw = heading_yaw((out.root_rotation * c.root_reference()).normalized());
  out.root_rotation = (yaw_rotation(-yaw) * out.root_rotation).normalized();
  // 3. Standing height: lowest foot body (else lowest body) on z = 0.
  out.root_position = Eigen::Vector3d::Zero();
  c.forward_kinematics(out, f);
  double lo = std::numeric_limits<double>::infinity();
  for (int b : c.foot_bodies()) lo = std::min(lo, f.position[b].z());
  if (!std::isfinite(lo))
    for (const auto& p : f.position) lo = std::min(lo, p.z());
  out.root_position.z() = -lo;
  return out;
}

}  // namespace mf::kin
