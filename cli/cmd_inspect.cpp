// `moreflow inspect FILE`: what a BVH file, a character spec (.json or a built-in name such as
// "human"), an MJCF model (.xml) or a dataset file contains: joints, frames, fps, duration,
// end-effectors and the motion feature layout (names and offsets). Datasets are recognised by
// their magic and summarised by kinematics/dataset/dataset.h (print_dataset_summary).
#include <algorithm>
#include <cctype>
#include <cstdio>
#include <filesystem>
#include <memory>
#include <string>
#include <vector>

#include "cli/command_registry.h"
#include "kinematics/formats/bvh.h"
#include "kinematics/character/conditions.h"
#include "kinematics/dataset/dataset.h"
#include "kinematics/character/motion_features.h"
#include "kinematics/character/skeleton_character.h"
#include "kinematics/character/spec.h"

#if __has_include("kinematics/character/mjcf_character.h")
#include "kinematics/character/mjcf_character.h"
#define MF_INSPECT_MJCF 1
#else
#define MF_INSPECT_MJCF 0
#endif

namespace {

using namespace mf::kin;
namespace fs = std::filesystem;

const char* kind_name(JointKind k) {
  switch (k) {
    case JointKind::Ball: return "ball";
    case JointKind::Hinge: return "hinge";
    case JointKind::Slide: return "slide";
  }
  return "?";
}

// Contiguous runs of the layout as "offset..end  block" lines, then every name when `all`.
void print_layout(const Character& c, bool all) {
  const FeatureLayout L = make_feature_layout(c);
  std::printf("feature layout: %d channels per frame\n", L.dim);
  std::printf("  [%4d, %4d)  p  body positions relative to the root, heading frame (%d bodies x 3)\n", L.position_offset,
              L.root_tilt_offset, L.num_bodies - 1);
  std::printf("  [%4d, %4d)  r  root tilt 6-D, then per joint 6-D (ball) or angle (hinge/slide)\n", L.rotation_offset,
              L.rotation_offset + L.rotation_count);
  std::printf("  [%4d, %4d)  v  vx vy vz (heading frame, m/s), yaw rate (rad/s), root height (m)\n",
              L.root_velocity_offset, L.root_height_offset + 1);
  std::printf("  [%4d, %4d)  c  foot contacts (%d)\n", L.contact_offset, L.contact_offset + L.contact_count,
              L.contact_count);
  std::printf("offsets (the form of docs/kinematics.md):\n%s", feature_layout_summary(c, L).c_str());
  if (all)
    for (int i = 0; i < L.dim; ++i) std::printf("    %4d  %s\n", i, L.names[i].c_str());
}

void print_character(const Character& c, bool all) {
  std::printf("character: %s\n", c.name().c_str());
  std::printf("bodies: %d (root %s)\n", c.num_bodies(), c.body_names()[0].c_str());
  for (int b = 0; b < c.num_bodies(); ++b) {
    const int p = c.body_parent()[b];
    std::printf("  %3d  %-24s parent %s\n", b, c.body_names()[b].c_str(), p < 0 ? "-" : c.body_names()[p].c_str());
  }
  std::printf("joints: %zu (%d values; the free root is not counted)\n", c.joints().size(), c.num_joint_values());
  for (const JointInfo& j : c.joints()) {
    std::printf("  %-24s %-5s body %s", j.name.c_str(), kind_name(j.kind), c.body_names()[j.body].c_str());
    if (j.limited) std::printf("  range [%g, %g]", j.lower, j.upper);
    std::printf("\n");
  }
  std::printf("end-effectors: %zu\n", c.end_effectors().size());
  for (const EndEffector& e : c.end_effectors())
    std::printf("  %-20s body %-20s anchor %-20s limb %.4f m\n", e.name.c_str(), c.body_names()[e.body].c_str(),
                c.body_names()[e.anchor_body].c_str(), e.limb_length);
  std::printf("feet:");
  for (int f : c.foot_bodies()) std::printf(" %s", c.body_names()[f].c_str());
  std::printf("%s\n", c.foot_bodies().empty() ? " (none)" : "");
  std::printf("standing root height: %.4f m, leg length: %.4f m\n", c.standing_root_height(), c.leg_length());
  print_layout(c, all);
}

// `units` / `up`: --bvh-units / --bvh-up ("" = infer).
void inspect_bvh(const std::string& path, bool all, const std::string& units, const std::string& up) {
  const Bvh b = read_bvh(path);
  double declared_mpu = 0;
  if (!units.empty()) {
    const auto m = metres_per_unit_from_name(units);
    if (!m) throw std::invalid_argument("--bvh-units: expected m, cm, mm, inch or cmu, found '" + units + "'");
    declared_mpu = *m;
  }
  if (!up.empty() && up != "y" && up != "z") throw std::invalid_argument("--bvh-up: expected y or z, found '" + up + "'");
  const double mpu = infer_bvh_metres_per_unit(b);
  std::printf("BVH: %s\n", path.c_str());
  std::printf("joints: %zu, channels per frame: %d\n", b.joints.size(), b.num_channels);
  std::printf("frames: %d, frame time: %g s (%.3f fps), duration: %.3f s\n", b.num_frames, b.frame_time, b.fps(),
              b.num_frames > 0 ? (b.num_frames - 1) * b.frame_time : 0.0);
  std::printf("skeleton extent: %g units -> inferred %s (declare \"units\" in a spec otherwise)\n", bvh_skeleton_extent(b),
              bvh_units_name(mpu).c_str());
  for (size_t j = 0; j < b.joints.size(); ++j) {
    const BvhJoint& jt = b.joints[j];
    std::string ch;
    for (BvhChannel c : jt.channels) ch += std::string(ch.empty() ? "" : " ") + bvh_channel_name(c);
    std::printf("  %3zu  %-20s parent %-20s offset (%g, %g, %g)  %s%s\n", j, jt.name.c_str(),
                jt.parent < 0 ? "-" : b.joints[jt.parent].name.c_str(), jt.offset.x(), jt.offset.y(), jt.offset.z(),
                ch.empty() ? "(no channels)" : ch.c_str(), jt.end_sites.empty() ? "" : "  + end site");
  }
  std::printf("up axis: inferred %s (declare \"up_axis\" in a spec otherwise)\n", infer_bvh_up_axis(b).describe().c_str());
  // As a bare character (BVH root as root, no spec): bodies and the feature layout.
  SkeletonOptions opt;
  opt.name = fs::path(path).stem().string();
  opt.metres_per_unit = declared_mpu;
  opt.up_axis = up.empty() ? "auto" : up;
  const SkeletonCharacter c(b, opt);
  std::printf("as a character without a spec (root %s, %s, %c up): %s\n", c.body_names()[0].c_str(),
              bvh_units_name(c.metres_per_unit()).c_str(), c.up_axis(),
              c.inference_note().empty() ? "units and up axis declared" : ("inferred " + c.inference_note()).c_str());
  if (b.num_frames > 0) {  // frame 0 in metres, Z up: what the declared or inferred conventions give
    const Motion m = c.motion_from_bvh(b);
    BodyFrames fr;
    c.forward_kinematics(m.frames[0], fr);
    double lo = 1e300, hi = -1e300;
    for (const auto& p : fr.position) lo = std::min(lo, p.z()), hi = std::max(hi, p.z());
    std::printf("frame 0: root at z %.4f m, bodies from z %.4f to %.4f m (height %.4f m)\n", fr.position[0].z(), lo, hi, hi - lo);
  }
  print_layout(c, all);
}

void inspect_spec(const std::string& name_or_path, const SpecSearchPaths& search, bool all) {
  const LoadedCharacter lc = load_character_by_name(name_or_path, search);
  const CharacterSpec& s = lc.spec;
  std::printf("character spec: %s\n", s.origin().c_str());
  std::printf("source: %s %s -> %s\n", s.source_kind == SourceKind::Bvh ? "bvh" : "mjcf", s.source_path.c_str(),
              s.resolved_source.string().c_str());
  print_character(*lc.character, all);
  if (const auto* sc = dynamic_cast<const SkeletonCharacter*>(lc.character.get()); sc && !sc->inference_note().empty())
    std::printf("inferred (not declared in the spec): %s\n", sc->inference_note().c_str());
  std::printf("contact thresholds: height %.3f m, speed %.3f m/s\n", lc.contact.height, lc.contact.speed);
  std::printf("limbs:");
  for (const auto& [n, m] : s.limbs) {
    std::printf(" %s(", n.c_str());
    for (size_t i = 0; i < m.size(); ++i) std::printf("%s%s", i ? "," : "", m[i].c_str());
    std::printf(")");
  }
  std::printf("%s\n", s.limbs.empty() ? " (none)" : "");
  if (!s.correspondence.empty()) {
    std::printf("correspondence (human -> %s):", s.name.c_str());
    for (const auto& [k, v] : s.correspondence) std::printf(" %s->%s", k.c_str(), v.c_str());
    std::printf("\n");
  }
  std::printf("conditions:");
  for (const auto& c : s.conditions) {
    std::string dims = "?";
    try {
      dims = std::to_string(resolve_condition(lc, c).dim());
    } catch (const std::exception&) {
      // names whose source set exists only on the human side stay unresolved here
    }
    std::printf(" %s[%s]", c.c_str(), dims.c_str());
  }
  std::printf("%s\n", s.conditions.empty() ? " (none)" : "");
}

void inspect_mjcf(const std::string& path, bool all) {
#if MF_INSPECT_MJCF
  auto c = load_mjcf_character(path, MjcfCharacterOptions{});
  const MjcfModel& m = c->model();
  std::printf("MJCF: %s\n", path.c_str());
  std::printf("MuJoCo: nq %d, nv %d, bodies %d (with the world), joints %zu: free %d, ball %d, hinge %d, slide %d\n", m.nq(),
              m.nv(), m.nbody(), m.joints().size(), m.count_joints(MjcfJointType::Free), m.count_joints(MjcfJointType::Ball),
              m.count_joints(MjcfJointType::Hinge), m.count_joints(MjcfJointType::Slide));
  print_character(*c, all);
#else
  (void)all;
  throw std::runtime_error(path + ": MJCF support is not built into this moreflow");
#endif
}

bool has_ext(const std::string& p, const char* ext) {
  std::string e = fs::path(p).extension().string();
  for (auto& ch : e) ch = static_cast<char>(std::tolower(static_cast<unsigned char>(ch)));
  return e == ext;
}

struct InspectArgs {
  std::string file;
  std::vector<std::string> roots;
  std::string bvh_units, bvh_up;  // .bvh files: declared instead of inferred
  bool all = false;
};

void run_inspect(const InspectArgs& a) {
  const SpecSearchPaths search = search_paths_with_env(std::vector<fs::path>(a.roots.begin(), a.roots.end()));
  // Dataset files (kinematics/dataset/dataset.h) are recognised by their magic, whatever the name.
  if (looks_like_dataset_file(a.file)) {
    print_dataset_summary(a.file, stdout, a.all);
  } else if (has_ext(a.file, ".bvh")) {
    inspect_bvh(a.file, a.all, a.bvh_units, a.bvh_up);
  } else if (has_ext(a.file, ".xml")) {
    inspect_mjcf(a.file, a.all);
  } else if (has_ext(a.file, ".json") || fs::path(a.file).extension().empty()) {
    inspect_spec(a.file, search, a.all);
  } else {
    throw std::runtime_error(a.file +
                             ": unknown file type (expected .bvh, .xml, .json, a dataset file or a built-in character name)");
  }
}

void add_inspect(CLI::App& app) {
  auto [cmd, a] = mf::cli::add_command<InspectArgs>(
      app, "inspect",
      "Print what a BVH, MJCF (.xml), character spec (.json or built-in name) or dataset file contains", run_inspect);
  cmd->add_option("FILE", a->file,
                  "a .bvh, .xml (MJCF), .json (character spec), a dataset file (.mfd) or a built-in character name (human, ...)")
      ->required();
  cmd->add_option("--models-root", a->roots, "folder to resolve a spec's relative model paths against (repeatable)");
  cmd->add_flag("--all", a->all, "list every feature channel name");
  cmd->add_option("--bvh-units", a->bvh_units, "a .bvh's units instead of inferring them: m, cm, mm, inch or cmu");
  cmd->add_option("--bvh-up", a->bvh_up, "a .bvh's up axis instead of inferring it: y or z");
}

}  // namespace

MF_REGISTER_COMMAND(add_inspect);
