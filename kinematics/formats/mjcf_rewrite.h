// In-memory rewrite of an MJCF file so that MuJoCo 2.2.2 (Debian's libmujoco-dev) accepts models
// written for newer MuJoCo releases (the Menagerie's Booster T1, Spot with arm, Unitree G1...).
// The result is one self-contained XML text: <include>s inlined, every asset file path made
// absolute (resolved like MuJoCo does: relative to the original file's folder + meshdir /
// texturedir / assetdir), and these changes applied, each reported once per KIND:
//   - attributes and elements that MuJoCo 2.2.2's schema (mj_printSchema) does not know, in
//     elements that kinematics does not read (option, visual, actuator, sensor, keyframe,
//     materials, defaults of actuators...): removed (inheritrange, kv/dampratio on position
//     actuators, ellipsoidinertia, ls_iterations, eulerdamp, ...);
//   - a short whitelist of newer attributes on kinematic elements that only affect dynamics:
//     joint actuatorfrcrange/actuatorfrclimited/actuatorgravcomp, body gravcomp, mesh
//     maxhullvert/inertia/content_type: removed;
//   - integrator="implicitfast" -> "implicit";
//   - compiler autolimits="true" set when the file gives ranges without limited= and does not
//     say autolimits itself (newer MuJoCo defaults to true);
//   - keyframe numeric attributes: surrounding whitespace trimmed;
//   - meshes whose file is missing: the <mesh> asset and every geom using it removed (bodies
//     left with no geom and no <inertial> get a tiny one so they stay valid); textures whose
//     file is missing: removed, and materials stop referring to them.
// On request it also adds sites (MjcfExtraSite) to named bodies: points such as a hand tip or a
// foot centre that a model has no body or site for, so the spec can name them as end-effectors.
// Anything else unknown to 2.2.2 in a kinematic element (body, joint, geom, site, mesh,
// compiler, ...) is left in place on purpose: MuJoCo then rejects the model and its error text
// is passed on, with its line number translated back to the original file (translate_error).
//
// This file knows nothing of mjModel: mjcf_model.h hands the text to MuJoCo.
#pragma once
#include <stdexcept>
#include <string>
#include <string_view>
#include <vector>

namespace mf::kin {

// Misuse or unreadable input around MJCF files (missing file, bad XML, MuJoCo rejection).
struct MjcfError : std::runtime_error {
  using std::runtime_error::runtime_error;
};

// One kind of change made by the rewrite.
struct MjcfRewriteNote {
  std::string kind;     // stable key, e.g. "attribute:inheritrange", "missing-mesh-geoms"
  int count = 0;        // how many attributes / elements it touched
  std::string message;  // the warning line, e.g. "moreflow: spot_arm.xml: removed 41 geoms whose mesh file is missing"
};

// A site added by the rewrite: <site name=".." pos=".."/> inside body `body`.
struct MjcfExtraSite {
  std::string name;
  std::string body;
  double pos[3] = {0, 0, 0};  // in the body frame, metres
};

struct MjcfSourceLine {
  std::string file;  // base name of the file the element came from ("" = unknown)
  int line = 0;      // 1-based line in that file (0 = unknown, e.g. an element the rewrite added)
};

struct MjcfRewrite {
  std::string xml;                        // the rewritten, self-contained MJCF text
  std::string label;                      // base name of the original file, used in messages
  std::string path;                       // the original path ("" when rewritten from text)
  std::vector<MjcfRewriteNote> notes;     // one per kind of change, in the order first seen
  std::vector<MjcfSourceLine> line_origin;  // [lines of xml + 1]: where rewritten line i came from

  // MuJoCo's error text with every "line N" / "line = N" (lines of the rewritten XML) replaced
  // by the original file and line, e.g. "Element 'joint', line 12 of t1.xml".
  std::string translate_error(const std::string& mujoco_error) const;
};

// Reads `path` and rewrites it. Throws MjcfError naming the file for a missing file, an XML
// syntax error (with its line), a missing or cyclic <include>.
// `extra_sites`: added to their bodies; an unknown body or an existing site of the same name
// throws MjcfError.
MjcfRewrite rewrite_mjcf_file(const std::string& path, const std::vector<MjcfExtraSite>& extra_sites = {});

// Same for MJCF held in memory (embedded assets); relative files resolve against `base_dir`
// ("" = the current directory). `label` names the text in messages.
MjcfRewrite rewrite_mjcf_text(std::string_view xml, const std::string& label, const std::string& base_dir,
                              const std::vector<MjcfExtraSite>& extra_sites = {});

}  // namespace mf::kin
