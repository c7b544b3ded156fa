// IK retargeting, part 1: the task configuration (the target spec's "ik" section resolved
// against both characters and their rest poses) and the per-frame targets of a clip. The
// formulas are in kinematics/ik/ik.h next to each task struct; docs/ik.md explains the choices.
// The solver that tracks these targets is kinematics/ik/ik_solver.cpp.
#include <algorithm>
#include <cmath>
#include <limits>
#include <map>
#include <set>
#include <stdexcept>
#include <string>

#include "kinematics/ik/ik.h"
#include "kinematics/character/mjcf_character.h"
#include "kinematics/character/rotation.h"

namespace mf::kin {

namespace {

using nlohmann::json;

// Rest frames of a character as the IK sees them: world frames of every body, the reference
// frame Q (X forward, Z up) and the ground height (lowest foot body for skeletons, 0 for
// MJCF robots placed with their lowest collision geom on z = 0).
struct RestFrames {
  BodyFrames frames;
  Eigen::Quaterniond reference = Eigen::Quaterniond::Identity();
  double ground = 0;
};

double lowest_foot_height(const Character& c, const BodyFrames& f) {
  double lo = std::numeric_limits<double>::infinity();
  for (int b : c.foot_bodies()) lo = std::min(lo, f.position[b].z());
  if (!std::isfinite(lo))
    for (const auto& p : f.position) lo = std::min(lo, p.z());
  return std::isfinite(lo) ? lo : 0.0;
}

RestFrames source_rest(const LoadedCharacter& lc) {
  RestFrames r;
  const Character& c = *lc.character;
  const Pose rest = ik_reference_pose(lc);
  c.forward_kinematics(rest, r.frames);
  r.reference = (r.frames.rotation[0] * c.root_reference()).normalized();
  r.ground = lowest_foot_height(c, r.frames);
  return r;
}

// The target's posture: the keyframe (MJCF) or the rest pose, root at x = y = 0 and lifted so
// that its lowest collision geom touches z = 0 (MJCF) / its lowest foot body is at 0 (skeleton).
RestFrames target_rest(const LoadedCharacter& target, const std::string& keyframe, std::vector<double>& rest_qpos) {
  RestFrames r;
  const Character& c = *target.character;
  if (const auto* mc = dynamic_cast<const MjcfCharacter*>(&c)) {
    const MjcfModel& model = mc->model();
    rest_qpos.assign(model.nq(), 0.0);
    if (!keyframe.empty()) {
      const int key = model.keyframe_id(keyframe);
      if (key < 0) target.spec.fail("ik.rest_keyframe", "expected a keyframe of " + model.label() + ", found '" + keyframe + "'");
      std::copy(model.keyframe_qpos(key), model.keyframe_qpos(key) + model.nq(), rest_qpos.begin());
      mjcf_clamp_to_limits(model, rest_qpos.data());
    } else {
      mc->pose_to_qpos(c.rest_pose(), rest_qpos.data());
    }
    MjcfData data(model);
    const MjcfPoseMap& map = mc->pose_map();
    if (map.root_qpos >= 0) {
      rest_qpos[map.root_qpos] = 0;
      rest_qpos[map.root_qpos + 1] = 0;
      std::copy(rest_qpos.begin(), rest_qpos.end(), data.qpos());
      mjcf_frames(model, data);
      const double lowest = mjcf_lowest_z(model, data, map.root_body);
      if (std::isfinite(lowest)) rest_qpos[map.root_qpos + 2] -= lowest;
    }
    mc->forward_kinematics_qpos(rest_qpos.data(), r.frames);
    r.ground = 0;
  } else {
    c.forward_kinematics(ik_reference_pose(target), r.frames);
    r.ground = lowest_foot_height(c, r.frames);
  }
  r.reference = (r.frames.rotation[0] * c.root_reference()).normalized();
  return r;
}

// Body `b` is `ancestor` or below it.
bool in_subtree(const Character& c, int b, int ancestor) {
  for (; b >= 0; b = c.body_parent()[b])
    if (b == ancestor) return true;
  return false;
}

const EndEffector* find_ee(const Character& c, const std::string& name) {
  for (const auto& e : c.end_effectors())
    if (e.name == name) return &e;
  return nullptr;
}

// The heading-frame xy of a world vector: Rz(-yaw) v.
Eigen::Vector2d heading_xy(double yaw, const Eigen::Vector3d& v) {
  const Eigen::Vector3d h = yaw_rotation(-yaw) * v;
  return {h.x(), h.y()};
}

// Resolution of names and values in the "ik" section, every error naming the field.
struct IkSpecReader {
  const LoadedCharacter& source;
  const LoadedCharacter& target;

  [[noreturn]] void fail(const std::string& field, const std::string& what) const { target.spec.fail(field, what); }

  // v, which must be a string (`expected` names it in the message), as a name of `c`: an
  // end-effector's body (and *ee = the end-effector), else the body of that name (-1: none).
  int end_effector_or_body(const Character& c, const std::string& field, const json& v, const char* expected,
                           const EndEffector** ee) const {
    if (!v.is_string()) fail(field, std::string("expected ") + expected + " (string), found " + v.dump());
    const std::string name = v.get<std::string>();
    if (const EndEffector* e = find_ee(c, name)) {
      if (ee) *ee = e;
      return e->body;
    }
    return c.body_index(name);
  }

  // A target end-effector name or body name -> body index (and the end-effector if it is one).
  int target_body(const std::string& field, const json& v, const EndEffector** ee = nullptr) const {
    const int b = end_effector_or_body(*target.character, field, v, "an end-effector or body name", ee);
    if (b < 0)
      fail(field, "expected an end-effector or body of '" + target.character->name() + "', found '" +
                      v.get<std::string>() + "'");
    return b;
  }
  int source_body(const std::string& field, const json& v, const EndEffector** ee = nullptr) const {
    int b = end_effector_or_body(*source.character, field, v, "a source end-effector or body name", ee);
    const std::string name = v.get<std::string>();
    // A source spec may name its own body for one of the human skeleton's ("body_aliases":
    // {"Chest": "Spine1"}), so target specs written for the human also work from other skeletons.
    const json& aliases = source.spec.document.contains("body_aliases") ? source.spec.document["body_aliases"] : json();
    if (b < 0 && aliases.is_object() && aliases.contains(name) && aliases[name].is_string())
      b = source.character->body_index(aliases[name].get<std::string>());
    if (b < 0)
      fail(field, "expected an end-effector or body of the source character '" + source.character->name() + "', found '" +
                      name + "' (a source spec can map it with \"body_aliases\")");
    return b;
  }
  double number(const std::string& field, const json& v, double lo = -std::numeric_limits<double>::infinity()) const {
    if (!v.is_number()) fail(field, "expected a number, found " + v.dump());
    const double x = v.get<double>();
    if (!std::isfinite(x) || x < lo) fail(field, "expected a finite number >= " + std::to_string(lo) + ", found " + v.dump());
    return x;
  }
  bool boolean(const std::string& field, const json& v) const {
    if (!v.is_boolean()) fail(field, "expected true or false, found " + v.dump());
    return v.get<bool>();
  }
  std::string text(const std::string& field, const json& v) const {
    if (!v.is_string()) fail(field, "expected a string, found " + v.dump());
    return v.get<std::string>();
  }
  // ik[key], when present, must be an array (`expected` names it in the message) of task objects
  // with the fields `known`, "target" and "source" among them required: f(field, entry) for each,
  // field "ik.<key>[i]".
  template <class F>
  void for_each_task(const json& ik, const std::string& key, const char* expected, const std::set<std::string>& known,
                     F&& f) const {
    if (!ik.contains(key)) return;
    const json& list = ik[key];
    if (!list.is_array()) fail("ik." + key, std::string("expected ") + expected + ", found " + list.dump());
    for (size_t i = 0; i < list.size(); ++i) {
      const std::string field = "ik." + key + "[" + std::to_string(i) + "]";
      const json& j = list[i];
      check_keys(field, j, known);
      if (!j.contains("target")) fail(field + ".target", "missing");
      if (!j.contains("source")) fail(field + ".source", "missing");
      f(field, j);
    }
  }
  void check_keys(const std::string& field, const json& obj, const std::set<std::string>& known) const {
    if (!obj.is_object()) fail(field, "expected an object, found " + obj.dump());
    for (auto it = obj.begin(); it != obj.end(); ++it)
      if (!known.count(it.key())) {
        std::string list;
        for (const auto& k : known) list += (list.empty() ? "" : ", ") + k;
        fail(field + "." + it.key(), "unknown field (known: " + list + ")");
      }
  }
};

void read_options(const IkSpecReader& r, const json& j, IkOptions& o) {
  const std::string f = "ik.options";
  r.check_keys(f, j,
               {"iterations", "first_frame_iterations", "step_tolerance", "damping", "posture_weight", "smoothness_weight",
                "velocity_limit", "self_collision", "collision_margin", "collision_weight", "collision_rounds", "ground",
                "ground_weight", "flight_shift_decay", "source_ground_from_clip", "source_contact_smoothing",
                "swing_orientation_factor", "ground_from_lowest_foot"});
  auto num = [&](const char* k, double& x, double lo) {
    if (j.contains(k)) x = r.number(f + "." + k, j[k], lo);
  };
  auto integer = [&](const char* k, int& x, int lo) {
    if (!j.contains(k)) return;
    const double v = r.number(f + "." + k, j[k], lo);
    if (v != std::floor(v)) r.fail(f + "." + k, "expected an integer, found " + j[k].dump());
    x = static_cast<int>(v);
  };
  auto flag = [&](const char* k, bool& x) {
    if (j.contains(k)) x = r.boolean(f + "." + k, j[k]);
  };
  integer("iterations", o.iterations, 1);
  integer("first_frame_iterations", o.first_frame_iterations, 1);
  num("step_tolerance", o.step_tolerance, 0);
  num("damping", o.damping, 0);
  num("posture_weight", o.posture_weight, 0);
  num("smoothness_weight", o.smoothness_weight, 0);
  num("swing_orientation_factor", o.swing_orientation_factor, 0);
  num("velocity_limit", o.velocity_limit, -std::numeric_limits<double>::infinity());
  flag("self_collision", o.self_collision);
  num("collision_margin", o.collision_margin, 0);
  num("collision_weight", o.collision_weight, 0);
  integer("collision_rounds", o.collision_rounds, 0);
  flag("ground", o.ground);
  flag("ground_from_lowest_foot", o.ground_from_lowest_foot);
  num("ground_weight", o.ground_weight, 0);
  num("flight_shift_decay", o.flight_shift_decay, 0);
  if (o.flight_shift_decay > 1) r.fail(f + ".flight_shift_decay", "expected a number in [0, 1]");
  flag("source_ground_from_clip", o.source_ground_from_clip);
  integer("source_contact_smoothing", o.source_contact_smoothing, 0);
}

// A task description before rest-pose resolution.
struct PointDraft {
  IkPointTask task;
  std::string scale_kind = "";  // "root", "leg", "height", "limb" or "" (a number in task.scale)
  const EndEffector* target_ee = nullptr;
  const EndEffector* source_ee = nullptr;
  std::string field;            // for messages
};

}  // namespace

IkConfig make_ik_config(const LoadedCharacter& source, const LoadedCharacter& target) {
  if (!source.character || !target.character) throw std::invalid_argument("make_ik_config: character not loaded");
  const Character& S = *source.character;
  const Character& T = *target.character;
  IkSpecReader r{source, target};
  const json ik = target.spec.document.is_object() && target.spec.document.contains("ik") ? target.spec.document["ik"]
                                                                                         : json::object();
  r.check_keys("ik", ik, {"rest_keyframe", "root", "tasks", "orientations", "options", "comment"});

  IkConfig cfg;
  cfg.source_contact = source.contact;
  if (ik.contains("options")) read_options(r, ik["options"], cfg.options);
  if (ik.contains("rest_keyframe")) cfg.rest_keyframe = r.text("ik.rest_keyframe", ik["rest_keyframe"]);
  if (!cfg.rest_keyframe.empty() && !dynamic_cast<const MjcfCharacter*>(&T))
    r.fail("ik.rest_keyframe", "only MJCF characters have keyframes");

  const RestFrames srest = source_rest(source);
  const RestFrames trest = target_rest(target, cfg.rest_keyframe, cfg.rest_qpos);
  cfg.source_rest_ground = srest.ground;
  const double src_yaw = heading_yaw(srest.reference), tgt_yaw = heading_yaw(trest.reference);

  // --- root ---
  IkRootTask& root = cfg.root;
  std::string root_scale = "leg";
  if (ik.contains("root")) {
    const json& j = ik["root"];
    r.check_keys("ik.root", j,
                 {"scale", "position_weight", "heading_weight", "tilt_weight", "upright", "position_source",
                  "orientation_source"});
    if (j.contains("scale")) {
      if (j["scale"].is_number()) {
        root.scale = r.number("ik.root.scale", j["scale"], 1e-6);
        root_scale = "";
      } else {
        root_scale = r.text("ik.root.scale", j["scale"]);
        if (root_scale != "leg" && root_scale != "height")
          r.fail("ik.root.scale", "expected \"leg\", \"height\" or a number, found '" + root_scale + "'");
      }
    }
    if (j.contains("position_weight")) root.position_weight = r.number("ik.root.position_weight", j["position_weight"], 0);
    if (j.contains("heading_weight")) root.heading_weight = r.number("ik.root.heading_weight", j["heading_weight"], 0);
    if (j.contains("tilt_weight")) root.tilt_weight = r.number("ik.root.tilt_weight", j["tilt_weight"], 0);
    if (j.contains("upright")) root.upright = r.boolean("ik.root.upright", j["upright"]);
    if (j.contains("position_source")) root.position_source = r.source_body("ik.root.position_source", j["position_source"]);
    if (j.contains("orientation_source"))
      root.orientation_source = r.source_body("ik.root.orientation_source", j["orientation_source"]);
  }
  root.source_rest_height = srest.frames.position[root.position_source].z() - srest.ground;
  root.target_rest_height = trest.frames.position[0].z() - trest.ground;
  if (root_scale == "leg") {
    if (!(S.leg_length() > 0) || !(T.leg_length() > 0))
      r.fail("ik.root.scale", "\"leg\" needs both leg lengths (source " + std::to_string(S.leg_length()) + ", target " +
                                  std::to_string(T.leg_length()) + "); give a number");
    root.scale = T.leg_length() / S.leg_length();
  } else if (root_scale == "height") {
    if (!(root.source_rest_height > 0) || !(root.target_rest_height > 0))
      r.fail("ik.root.scale", "\"height\" needs positive rest root heights; give a number");
    root.scale = root.target_rest_height / root.source_rest_height;
  }
  root.source_map = (srest.frames.rotation[root.orientation_source].conjugate() * srest.reference).normalized();
  root.target_map = (trest.reference.conjugate() * trest.frames.rotation[0]).normalized();

  // --- point tasks ---
  std::vector<PointDraft> drafts;
  if (ik.contains("tasks")) {
    const std::set<std::string> known = {"target", "source", "frame", "anchor", "source_anchor", "neutral",
                                         "scale", "position_weight", "orientation_weight", "primary", "comment"};
    r.for_each_task(ik, "tasks", "an array of tasks", known, [&](const std::string& f, const json& j) {
      PointDraft d;
      d.field = f;
      IkPointTask& t = d.task;
      t.target_body = r.target_body(f + ".target", j["target"], &d.target_ee);
      t.source_body = r.source_body(f + ".source", j["source"], &d.source_ee);
      t.name = j["target"].get<std::string>() + " <- " + j["source"].get<std::string>();
      const std::string frame = j.contains("frame") ? r.text(f + ".frame", j["frame"]) : "anchor";
      if (frame == "ground") {
        t.frame = IkPointFrame::Ground;
      } else if (frame == "anchor") {
        t.frame = IkPointFrame::Anchor;
      } else {
        r.fail(f + ".frame", "expected \"ground\" or \"anchor\", found '" + frame + "'");
      }
      if (j.contains("anchor")) t.target_anchor = r.target_body(f + ".anchor", j["anchor"]);
      else if (d.target_ee) t.target_anchor = d.target_ee->anchor_body;
      if (j.contains("source_anchor")) t.source_anchor = r.source_body(f + ".source_anchor", j["source_anchor"]);
      else if (d.source_ee) t.source_anchor = d.source_ee->anchor_body;
      if (t.frame == IkPointFrame::Anchor && (t.target_anchor < 0 || t.source_anchor < 0))
        r.fail(f, "an anchor task needs \"anchor\" and \"source_anchor\" (or end-effectors that have anchors)");
      t.neutral = t.frame == IkPointFrame::Ground ? IkNeutral::Rest : IkNeutral::None;
      if (j.contains("neutral")) {
        const json& n = j["neutral"];
        if (n.is_array()) {
          if (n.size() != 3) r.fail(f + ".neutral", "expected \"none\", \"rest\" or [x, y, z], found " + n.dump());
          for (int k = 0; k < 3; ++k) t.neutral_vector[k] = r.number(f + ".neutral", n[k]);
          t.neutral = IkNeutral::Vector;
          if (t.frame == IkPointFrame::Ground) r.fail(f + ".neutral", "a vector neutral is for anchor tasks only");
        } else {
          const std::string s = r.text(f + ".neutral", n);
          if (s == "none") t.neutral = IkNeutral::None;
          else if (s == "rest") t.neutral = IkNeutral::Rest;
          else r.fail(f + ".neutral", "expected \"none\", \"rest\" or [x, y, z], found '" + s + "'");
        }
      }
      d.scale_kind = t.frame == IkPointFrame::Ground ? "root" : "limb";
      if (j.contains("scale")) {
        if (j["scale"].is_number()) {
          t.scale = r.number(f + ".scale", j["scale"], 1e-6);
          d.scale_kind = "";
        } else {
          d.scale_kind = r.text(f + ".scale", j["scale"]);
          if (d.scale_kind != "root" && d.scale_kind != "leg" && d.scale_kind != "height" && d.scale_kind != "limb")
            r.fail(f + ".scale", "expected \"root\", \"leg\", \"height\", \"limb\" or a number, found '" + d.scale_kind + "'");
        }
      }
      t.position_weight = j.contains("position_weight") ? r.number(f + ".position_weight", j["position_weight"], 0) : 5.0;
      if (j.contains("orientation_weight")) t.orientation_weight = r.number(f + ".orientation_weight", j["orientation_weight"], 0);
      if (j.contains("primary")) t.primary = r.boolean(f + ".primary", j["primary"]);
      drafts.push_back(d);
    });
  } else {
    // Defaults: target end-effectors matched to source end-effectors by the correspondence
    // (ee -> ee entries) or by name.
    std::set<int> claimed;
    std::map<std::string, std::string> corr;
    for (const auto& [from, to] : target.spec.correspondence) corr.emplace(from, to);
    const std::set<int> src_feet(S.foot_bodies().begin(), S.foot_bodies().end());
    for (const EndEffector& se : S.end_effectors()) {
      const EndEffector* te = nullptr;
      if (auto it = corr.find(se.name); it != corr.end()) te = find_ee(T, it->second);
      if (!te) te = find_ee(T, se.name);
      if (!te || claimed.count(te->body)) continue;
      claimed.insert(te->body);
      PointDraft d;
      d.field = "end_effectors (default ik task '" + te->name + "')";
      d.target_ee = te;
      d.source_ee = &se;
      IkPointTask& t = d.task;
      t.name = te->name + " <- " + se.name;
      t.target_body = te->body;
      t.source_body = se.body;
      t.target_anchor = te->anchor_body;
      t.source_anchor = se.anchor_body;
      t.frame = src_feet.count(se.body) ? IkPointFrame::Ground : IkPointFrame::Anchor;
      t.neutral = t.frame == IkPointFrame::Ground ? IkNeutral::Rest : IkNeutral::None;
      d.scale_kind = t.frame == IkPointFrame::Ground ? "root" : "limb";
      if (t.frame == IkPointFrame::Anchor && (t.target_anchor < 0 || t.source_anchor < 0)) continue;
      drafts.push_back(d);
    }
    // Primary: no other tracked source end-effector below it; weights by kind.
    for (PointDraft& d : drafts) {
      for (const PointDraft& o : drafts)
        if (&o != &d && o.task.source_body != d.task.source_body && in_subtree(S, o.task.source_body, d.task.source_body))
          d.task.primary = false;
      const bool ground = d.task.frame == IkPointFrame::Ground;
      d.task.position_weight = !d.task.primary ? 1.0 : ground ? 10.0 : 5.0;
      d.task.orientation_weight = ground && d.task.primary ? 1.0 : 0.0;
    }
  }

  // Rest-pose quantities of each point task.
  for (PointDraft& d : drafts) {
    IkPointTask& t = d.task;
    auto limb = [&](const Character& c, const EndEffector* ee, int body, int anchor) {
      if (ee && ee->body == body && ee->anchor_body == anchor && ee->limb_length > 0) return ee->limb_length;
      return anchor >= 0 ? chain_length(c, anchor, body) : 0.0;
    };
    const double l_src = limb(S, d.source_ee, t.source_body, t.source_anchor);
    const double l_tgt = limb(T, d.target_ee, t.target_body, t.target_anchor);
    if (d.scale_kind == "root") {
      t.scale = root.scale;
    } else if (d.scale_kind == "leg") {
      if (!(S.leg_length() > 0) || !(T.leg_length() > 0)) r.fail(d.field + ".scale", "\"leg\" needs both leg lengths");
      t.scale = T.leg_length() / S.leg_length();
    } else if (d.scale_kind == "height") {
      if (!(root.source_rest_height > 0) || !(root.target_rest_height > 0))
        r.fail(d.field + ".scale", "\"height\" needs positive rest root heights");
      t.scale = root.target_rest_height / root.source_rest_height;
    } else if (d.scale_kind == "limb") {
      if (!(l_src > 1e-9) || !(l_tgt > 1e-9))
        r.fail(d.field + ".scale", "\"limb\" needs anchors with a positive chain length on both characters (source " +
                                       std::to_string(l_src) + " m, target " + std::to_string(l_tgt) + " m); give a number");
      t.scale = l_tgt / l_src;
    }
    const Eigen::Vector3d ps = srest.frames.position[t.source_body], pt = trest.frames.position[t.target_body];
    if (t.frame == IkPointFrame::Ground) {
      if (t.neutral == IkNeutral::Rest) {
        const Eigen::Vector2d cs = heading_xy(src_yaw, ps - srest.frames.position[0]);
        const Eigen::Vector2d ct = heading_xy(tgt_yaw, pt - trest.frames.position[0]);
        t.rest_offset_xy = ct - t.scale * cs;
        t.source_rest_z = ps.z() - srest.ground;
        t.target_rest_z = pt.z() - trest.ground;
      }
      for (int f : S.foot_bodies())
        if (in_subtree(S, f, t.source_body)) t.source_feet.push_back(f);
    } else {
      const Eigen::Vector3d rs = yaw_rotation(-src_yaw) * (ps - srest.frames.position[t.source_anchor]);
      const Eigen::Vector3d rt = yaw_rotation(-tgt_yaw) * (pt - trest.frames.position[t.target_anchor]);
      if (t.neutral == IkNeutral::Rest) {
        t.source_neutral = rs;
        t.target_neutral = rt;
      } else if (t.neutral == IkNeutral::Vector) {
        t.source_neutral = t.neutral_vector * l_src;
        t.target_neutral = rt;
      }
    }
    t.source_heading_map = (srest.frames.rotation[t.source_body].conjugate() * srest.reference).normalized();
    t.rotation_map = (t.source_heading_map * trest.reference.conjugate() * trest.frames.rotation[t.target_body]).normalized();
    cfg.points.push_back(t);
  }

  // --- orientation tasks ---
  r.for_each_task(ik, "orientations", "an array", {"target", "source", "weight", "comment"},
                  [&](const std::string& f, const json& j) {
    IkOrientationTask o;
    o.target_body = r.target_body(f + ".target", j["target"]);
    o.source_body = r.source_body(f + ".source", j["source"]);
    o.name = j["target"].get<std::string>() + " <- " + j["source"].get<std::string>();
    if (j.contains("weight")) o.weight = r.number(f + ".weight", j["weight"], 0);
    o.rotation_map = (srest.frames.rotation[o.source_body].conjugate() * srest.reference * trest.reference.conjugate() *
                      trest.frames.rotation[o.target_body])
                         .normalized();
    cfg.orientations.push_back(o);
  });
  return cfg;
}

std::vector<double> ground_offset_yaws(const std::vector<double>& foot_yaw, const std::vector<double>& root_yaw,
                                       const std::vector<uint8_t>& stance, int i, int P) {
  const int T = static_cast<int>(root_yaw.size());
  auto wrap = [](double a) { return std::atan2(std::sin(a), std::cos(a)); };
  std::vector<int> planted;
  for (int t = 0; t < T; ++t)
    if (stance[static_cast<size_t>(t) * P + i]) planted.push_back(t);
  std::vector<double> d(static_cast<size_t>(T), 0.0);  // foot yaw - root yaw
  for (int t : planted) d[t] = wrap(foot_yaw[static_cast<size_t>(t) * P + i] - root_yaw[t]);
  if (!planted.empty()) {
    for (int t = 0; t < planted.front(); ++t) d[t] = d[planted.front()];
    for (int t = planted.back() + 1; t < T; ++t) d[t] = d[planted.back()];
    for (size_t j = 0; j + 1 < planted.size(); ++j) {
      const int a = planted[j], b = planted[j + 1];
      const double da = d[a], db = da + wrap(d[b] - da);
      for (int t = a + 1; t < b; ++t) d[t] = da + (db - da) * (t - a) / double(b - a);
    }
  }
  std::vector<double> yaw(static_cast<size_t>(T));
  for (int t = 0; t < T; ++t)
    yaw[t] = stance[static_cast<size_t>(t) * P + i] ? foot_yaw[static_cast<size_t>(t) * P + i] : root_yaw[t] + d[t];
  return yaw;
}

IkTargets make_ik_targets(const Character& source, const IkConfig& cfg, const Motion& motion) {
  if (motion.frames.empty()) throw std::invalid_argument("make_ik_targets: the source motion has no frames");
  if (!(motion.fps > 0)) throw std::invalid_argument("make_ik_targets: fps must be positive, found " + std::to_string(motion.fps));
  const int T = static_cast<int>(motion.frames.size());
  const int P = static_cast<int>(cfg.points.size()), O = static_cast<int>(cfg.orientations.size());
  const int B = source.num_bodies();
  // World frames of every source frame: [T][B].
  std::vector<BodyFrames> fr(T);
  for (int t = 0; t < T; ++t) source.forward_kinematics(motion.frames[t], fr[t]);

  IkTargets out;
  out.frames = T;
  out.fps = motion.fps;
  // The source's ground: a low quantile of the per-frame lowest foot body, aligned with the rest
  // pose's lowest foot body (which stands on the ground by definition).
  if (cfg.options.source_ground_from_clip) {
    std::vector<double> low(T);
    for (int t = 0; t < T; ++t) low[t] = lowest_foot_height(source, fr[t]);
    std::sort(low.begin(), low.end());
    out.source_ground = low[static_cast<size_t>(0.02 * (T - 1))];
  } else {
    out.source_ground = cfg.source_rest_ground;
  }
  const double g = out.source_ground;

  // Contact flags of the source's foot bodies: [T][B] (only feet filled).
  std::vector<uint8_t> contact(static_cast<size_t>(T) * B, 0);
  for (int f : source.foot_bodies()) {
    for (int t = 0; t < T; ++t) {
      const int a = t + 1 < T ? t : std::max(0, t - 1), b = t + 1 < T ? t + 1 : t;
      const double speed = (fr[b].position[f] - fr[a].position[f]).norm() * motion.fps;
      const double h = fr[t].position[f].z() - g;
      contact[static_cast<size_t>(t) * B + f] = h < cfg.source_contact.height && speed < cfg.source_contact.speed;
    }
  }

  out.root_position.resize(T);
  out.root_rotation.resize(T);
  out.point.resize(static_cast<size_t>(T) * P);
  out.point_rotation.assign(static_cast<size_t>(T) * P, Eigen::Quaterniond::Identity());
  out.orientation.resize(static_cast<size_t>(T) * O);
  out.stance.assign(static_cast<size_t>(T) * P, 0);
  const IkRootTask& root = cfg.root;
  std::vector<double> foot_yaw(static_cast<size_t>(T) * P, 0.0), root_yaw(static_cast<size_t>(T), 0.0);
  for (int t = 0; t < T; ++t) {
    const BodyFrames& f = fr[t];
    const Eigen::Vector3d pr = f.position[root.position_source];
    out.root_position[t] = Eigen::Vector3d(root.scale * pr.x(), root.scale * pr.y(),
                                           root.target_rest_height + root.scale * (pr.z() - g - root.source_rest_height));
    Eigen::Quaterniond ref = (f.rotation[root.orientation_source] * root.source_map).normalized();
    const double yaw_root = heading_yaw((f.rotation[0] * source.root_reference()).normalized());
    root_yaw[t] = yaw_root;
    if (root.upright) ref = yaw_rotation(heading_yaw(ref));
    out.root_rotation[t] = (ref * root.target_map).normalized();
    for (int i = 0; i < P; ++i) {
      const IkPointTask& k = cfg.points[i];
      const size_t ti = static_cast<size_t>(t) * P + i;
      const Eigen::Vector3d p = f.position[k.source_body];
      if (k.frame == IkPointFrame::Ground) {
        // the rest offset is added below, once the stance flags are known (ground_offset_yaws)
        foot_yaw[ti] = heading_yaw((f.rotation[k.source_body] * k.source_heading_map).normalized());
        out.point[ti] = Eigen::Vector3d(k.scale * p.x(), k.scale * p.y(), k.target_rest_z + k.scale * (p.z() - g - k.source_rest_z));
        for (int foot : k.source_feet) out.stance[ti] |= contact[static_cast<size_t>(t) * B + foot];
      } else {
        const Eigen::Vector3d rel = yaw_rotation(-yaw_root) * (p - f.position[k.source_anchor]);
        out.point[ti] = yaw_rotation(yaw_root) * (k.target_neutral + k.scale * (rel - k.source_neutral));
      }
      if (k.orientation_weight > 0) out.point_rotation[ti] = (f.rotation[k.source_body] * k.rotation_map).normalized();
    }
    for (int i = 0; i < O; ++i)
      out.orientation[static_cast<size_t>(t) * O + i] =
          (f.rotation[cfg.orientations[i].source_body] * cfg.orientations[i].rotation_map).normalized();
  }
  // Majority filter over +-k frames on the stance flags (removes one-frame flickers).
  const int k = cfg.options.source_contact_smoothing;
  if (k > 0 && T > 1) {
    std::vector<uint8_t> raw = out.stance;
    for (int i = 0; i < P; ++i)
      for (int t = 0; t < T; ++t) {
        int on = 0, n = 0;
        for (int u = std::max(0, t - k); u <= std::min(T - 1, t + k); ++u, ++n) on += raw[static_cast<size_t>(u) * P + i];
        out.stance[static_cast<size_t>(t) * P + i] = 2 * on > n;
      }
  }
  for (int i = 0; i < P; ++i) {
    const IkPointTask& kp = cfg.points[i];
    if (kp.frame != IkPointFrame::Ground) continue;
    const std::vector<double> yaw = ground_offset_yaws(foot_yaw, root_yaw, out.stance, i, P);
    for (int t = 0; t < T; ++t) {
      const Eigen::Vector2d off = Eigen::Rotation2Dd(yaw[t]) * kp.rest_offset_xy;
      out.point[static_cast<size_t>(t) * P + i] += Eigen::Vector3d(off.x(), off.y(), 0.0);
    }
  }
  return out;
}

}  // namespace mf::kin
