// Character spec files: parsing (nlohmann_json), path resolution, resolution against a built
// model, and load_character(). Format: docs/kinematics.md.
#include "kinematics/character/spec.h"

#include <cstdlib>
#include <fstream>
#include <set>
#include <sstream>

#include "kinematics/formats/bvh.h"
#include "kinematics/formats/embedded_assets.h"
#include "kinematics/formats/json_file.h"
#include "kinematics/character/skeleton_character.h"

#if __has_include("kinematics/character/mjcf_character.h")
#include "kinematics/character/mjcf_character.h"
#define MF_HAVE_MJCF_CHARACTER 1
#else
#define MF_HAVE_MJCF_CHARACTER 0
#endif

namespace mf::kin {

namespace fs = std::filesystem;
using nlohmann::json;

namespace {

constexpr const char* kEmbeddedPrefix = "embedded:";

const char* type_name(const json& j) { return j.type_name(); }

std::string qname(const std::string& s) { return "'" + s + "'"; }

// Typed field access with errors naming the field.
std::string get_string(const CharacterSpec& spec, const json& obj, const std::string& key, const std::string& field) {
  const json& v = obj.at(key);
  if (!v.is_string()) spec.fail(field, std::string("expected a string, found ") + type_name(v));
  return v.get<std::string>();
}
double get_number(const CharacterSpec& spec, const json& v, const std::string& field, bool positive) {
  if (!v.is_number()) spec.fail(field, std::string("expected a number, found ") + type_name(v));
  const double x = v.get<double>();
  if (positive && !(x > 0)) spec.fail(field, "expected a positive number, found " + v.dump());
  return x;
}
Eigen::Vector3d get_vec3(const CharacterSpec& spec, const json& v, const std::string& field) {
  if (!v.is_array() || v.size() != 3) spec.fail(field, "expected an array of 3 numbers, found " + v.dump());
  Eigen::Vector3d r;
  for (int i = 0; i < 3; ++i) r[i] = get_number(spec, v[i], field + "[" + std::to_string(i) + "]", false);
  return r;
}
void check_object(const CharacterSpec& spec, const json& v, const std::string& field) {
  if (!v.is_object()) spec.fail(field, std::string("expected an object, found ") + type_name(v));
}
void check_array(const CharacterSpec& spec, const json& v, const std::string& field) {
  if (!v.is_array()) spec.fail(field, std::string("expected an array, found ") + type_name(v));
}
// Rejects keys of `obj` outside `allowed` (catches typos such as "limb_lenght").
void check_keys(const CharacterSpec& spec, const json& obj, const std::string& field,
                std::initializer_list<const char*> allowed) {
  for (auto it = obj.begin(); it != obj.end(); ++it) {
    bool ok = false;
    for (const char* a : allowed) ok |= it.key() == a;
    if (!ok) {
      std::string list;
      for (const char* a : allowed) list += (list.empty() ? "" : ", ") + std::string(a);
      spec.fail(field.empty() ? it.key() : field + "." + it.key(), "unknown field (expected one of: " + list + ")");
    }
  }
}

std::string embedded_name(const fs::path& p) { return p.string().substr(std::char_traits<char>::length(kEmbeddedPrefix)); }

}  // namespace

// --- CharacterSpec helpers ---

std::string CharacterSpec::origin() const {
  if (spec_path.empty()) return "<in-memory spec" + (name.empty() ? std::string() : " '" + name + "'") + ">";
  return spec_path.string();
}

void CharacterSpec::fail(const std::string& field, const std::string& what) const {
  throw SpecError(origin() + ": field '" + field + "': " + what);
}

const std::vector<std::string>* CharacterSpec::find_limb(const std::string& n) const {
  for (const auto& [k, v] : limbs)
    if (k == n) return &v;
  return nullptr;
}

int CharacterSpec::find_end_effector(const std::string& n) const {
  for (size_t i = 0; i < end_effectors.size(); ++i)
    if (end_effectors[i].name == n) return static_cast<int>(i);
  return -1;
}

// --- paths ---

bool is_embedded_path(const fs::path& p) { return p.string().rfind(kEmbeddedPrefix, 0) == 0; }

std::string read_resolved_text(const fs::path& p) {
  if (is_embedded_path(p)) {
    std::string_view t = embedded_asset(embedded_name(p));
    if (t.empty()) throw SpecError(p.string() + ": no such embedded asset");
    return std::string(t);
  }
  return read_text_file<SpecError>(p.string(), "the file");
}

fs::path resolve_spec_path(const CharacterSpec& spec, const std::string& field, const std::string& path,
                           const fs::path& base_dir, const SpecSearchPaths& search) {
  if (path.empty()) spec.fail(field, "empty path");
  const fs::path p(path);
  std::vector<std::string> tried;
  auto exists = [](const fs::path& c) {
    std::error_code ec;
    return fs::is_regular_file(c, ec);
  };
  if (p.is_absolute()) {
    if (exists(p)) return p;
    tried.push_back(p.string());
  } else {
    if (is_embedded_path(base_dir)) {
      // An embedded spec: its folder on disk (the source tree) first, then the embedded table.
      const fs::path rel = (fs::path(embedded_name(base_dir)) / p).lexically_normal();
      const fs::path on_disk = fs::path(MF_EMBEDDED_ASSETS_DIR) / rel;
      if (exists(on_disk)) return on_disk;
      tried.push_back(on_disk.string());
      if (!embedded_asset(rel.generic_string()).empty()) return fs::path(kEmbeddedPrefix + rel.generic_string());
      tried.push_back(kEmbeddedPrefix + rel.generic_string());
    } else {
      const fs::path c = (base_dir / p).lexically_normal();
      if (exists(c)) return c;
      tried.push_back(c.string());
    }
    for (const auto& root : search.roots) {
      const fs::path c = (root / p).lexically_normal();
      if (exists(c)) return c;
      tried.push_back(c.string());
    }
  }
  std::string list;
  for (const auto& t : tried) list += "\n  " + t;
  spec.fail(field, "file '" + path + "' not found; tried:" + list +
                       (search.roots.empty() ? "\n  (give --models-root DIR or set MOREFLOW_MODELS_ROOT to search a models folder)"
                                             : ""));
}

std::optional<double> metres_per_unit_from_name(const std::string& u) {
  if (u == "m" || u == "metre" || u == "meter" || u == "metres" || u == "meters") return 1.0;
  if (u == "cm" || u == "centimetre" || u == "centimeter" || u == "centimetres" || u == "centimeters") return 0.01;
  if (u == "mm" || u == "millimetre" || u == "millimeter") return 0.001;
  if (u == "inch" || u == "in" || u == "inches") return 0.0254;
  if (u == "cmu") return kCmuMetresPerUnit;  // CMU ASF length unit: 1/0.45 inch
  return std::nullopt;
}

SpecSearchPaths search_paths_with_env(std::vector<fs::path> extra) {
  SpecSearchPaths s;
  s.roots = std::move(extra);
  if (const char* env = std::getenv("MOREFLOW_MODELS_ROOT")) {
    std::string all(env);
    size_t start = 0;
    while (start <= all.size()) {
      size_t end = all.find(':', start);
      if (end == std::string::npos) end = all.size();
      if (end > start) s.roots.emplace_back(all.substr(start, end - start));
      start = end + 1;
    }
  }
  return s;
}

// --- parsing ---

CharacterSpec parse_character_spec(const json& doc, const fs::path& base_dir, const SpecSearchPaths& search,
                                   const fs::path& spec_path) {
  CharacterSpec spec;
  spec.spec_path = spec_path;
  spec.document = doc;
  if (!doc.is_object()) spec.fail("(top level)", std::string("expected a JSON object, found ") + type_name(doc));
  if (!doc.contains("name")) spec.fail("name", "missing (every spec names its character)");
  spec.name = get_string(spec, doc, "name", "name");

  // source
  if (!doc.contains("source")) spec.fail("source", "missing (expected {\"bvh\": path} or {\"mjcf\": path})");
  const json& src = doc.at("source");
  check_object(spec, src, "source");
  const bool has_bvh = src.contains("bvh"), has_mjcf = src.contains("mjcf");
  if (has_bvh == has_mjcf) spec.fail("source", "expected exactly one of \"bvh\" and \"mjcf\"");
  if (has_bvh) {
    check_keys(spec, src, "source", {"bvh", "units", "scale", "up_axis"});
    spec.source_kind = SourceKind::Bvh;
    spec.source_path = get_string(spec, src, "bvh", "source.bvh");
    if (src.contains("units")) {
      const json& u = src.at("units");
      if (u.is_number()) {
        spec.metres_per_unit = get_number(spec, u, "source.units", true);
      } else if (u.is_string()) {
        auto m = metres_per_unit_from_name(u.get<std::string>());
        if (!m) spec.fail("source.units", "expected m, cm, mm, inch, cmu or metres per unit, found " + u.dump());
        spec.metres_per_unit = *m;
      } else {
        spec.fail("source.units", std::string("expected a unit name or a number, found ") + type_name(u));
      }
    }
    if (src.contains("scale")) spec.scale = get_number(spec, src.at("scale"), "source.scale", true);
    if (src.contains("up_axis")) {
      spec.up_axis = get_string(spec, src, "up_axis", "source.up_axis");
      if (spec.up_axis != "y" && spec.up_axis != "z" && spec.up_axis != "auto")
        spec.fail("source.up_axis", "expected \"y\", \"z\" or \"auto\", found \"" + spec.up_axis + "\"");
    }
  } else {
    check_keys(spec, src, "source", {"mjcf"});
    spec.source_kind = SourceKind::Mjcf;
    spec.source_path = get_string(spec, src, "mjcf", "source.mjcf");
  }
  spec.resolved_source = resolve_spec_path(spec, has_bvh ? "source.bvh" : "source.mjcf", spec.source_path, base_dir, search);

  if (doc.contains("root_body")) spec.root_body = get_string(spec, doc, "root_body", "root_body");
  if (doc.contains("root_forward")) spec.root_forward = get_vec3(spec, doc.at("root_forward"), "root_forward");
  if (doc.contains("root_up")) spec.root_up = get_vec3(spec, doc.at("root_up"), "root_up");

  // end_effectors
  if (doc.contains("end_effectors")) {
    const json& ees = doc.at("end_effectors");
    check_array(spec, ees, "end_effectors");
    for (size_t i = 0; i < ees.size(); ++i) {
      const std::string f = "end_effectors[" + std::to_string(i) + "]";
      const json& e = ees[i];
      check_object(spec, e, f);
      check_keys(spec, e, f, {"name", "body", "anchor", "limb_length"});
      for (const char* k : {"name", "body", "anchor"})
        if (!e.contains(k)) spec.fail(f + "." + k, "missing");
      EndEffectorSpec es;
      es.name = get_string(spec, e, "name", f + ".name");
      es.body = get_string(spec, e, "body", f + ".body");
      es.anchor = get_string(spec, e, "anchor", f + ".anchor");
      if (e.contains("limb_length")) es.limb_length = get_number(spec, e.at("limb_length"), f + ".limb_length", true);
      if (spec.find_end_effector(es.name) >= 0) spec.fail(f + ".name", "duplicate end-effector name " + qname(es.name));
      spec.end_effectors.push_back(es);
    }
  }

  // limbs
  if (doc.contains("limbs")) {
    const json& limbs = doc.at("limbs");
    check_object(spec, limbs, "limbs");
    for (auto it = limbs.begin(); it != limbs.end(); ++it) {
      const std::string f = "limbs." + it.key();
      check_array(spec, it.value(), f);
      if (it.value().empty()) spec.fail(f, "a limb needs at least one end-effector");
      if (spec.find_end_effector(it.key()) >= 0)
        spec.fail(f, "a limb may not share its name with an end-effector");
      std::vector<std::string> members;
      for (size_t i = 0; i < it.value().size(); ++i) {
        const std::string fi = f + "[" + std::to_string(i) + "]";
        if (!it.value()[i].is_string()) spec.fail(fi, std::string("expected an end-effector name, found ") + type_name(it.value()[i]));
        const std::string m = it.value()[i].get<std::string>();
        if (spec.find_end_effector(m) < 0) spec.fail(fi, "no end-effector named " + qname(m) + " in 'end_effectors'");
        members.push_back(m);
      }
      spec.limbs.emplace_back(it.key(), members);
    }
  }

  if (doc.contains("feet")) {
    const json& feet = doc.at("feet");
    check_array(spec, feet, "feet");
    for (size_t i = 0; i < feet.size(); ++i) {
      if (!feet[i].is_string()) spec.fail("feet[" + std::to_string(i) + "]", std::string("expected a body name, found ") + type_name(feet[i]));
      spec.feet.push_back(feet[i].get<std::string>());
    }
  }
  if (doc.contains("contact")) {
    const json& c = doc.at("contact");
    check_object(spec, c, "contact");
    check_keys(spec, c, "contact", {"height", "speed"});
    if (c.contains("height")) spec.contact_height = get_number(spec, c.at("height"), "contact.height", true);
    if (c.contains("speed")) spec.contact_speed = get_number(spec, c.at("speed"), "contact.speed", true);
  }
  if (doc.contains("standing_root_height"))
    spec.standing_root_height = get_number(spec, doc.at("standing_root_height"), "standing_root_height", true);
  if (doc.contains("leg_length")) spec.leg_length = get_number(spec, doc.at("leg_length"), "leg_length", true);

  if (doc.contains("correspondence")) {
    const json& c = doc.at("correspondence");
    check_object(spec, c, "correspondence");
    for (auto it = c.begin(); it != c.end(); ++it) {
      const std::string f = "correspondence." + it.key();
      if (!it.value().is_string()) spec.fail(f, std::string("expected a limb or end-effector name, found ") + type_name(it.value()));
      const std::string target = it.value().get<std::string>();
      if (!spec.find_limb(target) && spec.find_end_effector(target) < 0)
        spec.fail(f, "no limb or end-effector named " + qname(target) + " in this spec");
      spec.correspondence.emplace_back(it.key(), target);
    }
  }
  if (doc.contains("conditions")) {
    const json& c = doc.at("conditions");
    check_array(spec, c, "conditions");
    std::set<std::string> seen;
    for (size_t i = 0; i < c.size(); ++i) {
      const std::string f = "conditions[" + std::to_string(i) + "]";
      if (!c[i].is_string()) spec.fail(f, std::string("expected a condition name, found ") + type_name(c[i]));
      const std::string n = c[i].get<std::string>();
      if (!seen.insert(n).second) spec.fail(f, "duplicate condition " + qname(n));
      spec.conditions.push_back(n);
    }
  }
  return spec;
}

CharacterSpec read_character_spec(const fs::path& path, const SpecSearchPaths& search) {
  std::string text;
  fs::path base;
  if (is_embedded_path(path)) {
    std::string_view t = embedded_asset(embedded_name(path));
    if (t.empty()) throw SpecError(path.string() + ": no such embedded character spec");
    text = std::string(t);
    base = fs::path(kEmbeddedPrefix + fs::path(embedded_name(path)).parent_path().generic_string());
  } else {
    text = read_text_file<SpecError>(path.string(), "the character spec");
    base = path.parent_path();
    if (base.empty()) base = ".";
  }
  return parse_character_spec(parse_json_text<SpecError>(text, path.string()), base, search, path);
}

// --- resolution against a model ---

double chain_length(const Character& c, int from, int to) {
  const int nb = c.num_bodies();
  if (from < 0 || from >= nb || to < 0 || to >= nb)
    throw std::invalid_argument("chain_length(" + c.name() + "): body index out of range");
  const auto& parent = c.body_parent();
  BodyFrames fr;
  c.forward_kinematics(c.rest_pose(), fr);
  std::vector<int> up_from, up_to;  // paths to the root
  for (int b = from; b >= 0; b = parent[b]) up_from.push_back(b);
  for (int b = to; b >= 0; b = parent[b]) up_to.push_back(b);
  // Drop the common ancestors beyond the lowest one.
  while (up_from.size() > 1 && up_to.size() > 1 && up_from[up_from.size() - 2] == up_to[up_to.size() - 2]) {
    up_from.pop_back();
    up_to.pop_back();
  }
  double len = 0;
  for (size_t i = 0; i + 1 < up_from.size(); ++i) len += (fr.position[up_from[i]] - fr.position[up_from[i + 1]]).norm();
  for (size_t i = 0; i + 1 < up_to.size(); ++i) len += (fr.position[up_to[i]] - fr.position[up_to[i + 1]]).norm();
  return len;
}

std::vector<EndEffector> resolve_end_effectors(const CharacterSpec& spec, const Character& c) {
  std::vector<EndEffector> out;
  for (size_t i = 0; i < spec.end_effectors.size(); ++i) {
    const EndEffectorSpec& es = spec.end_effectors[i];
    const std::string f = "end_effectors[" + std::to_string(i) + "]";
    EndEffector e;
    e.name = es.name;
    e.body = c.body_index(es.body);
    if (e.body < 0) spec.fail(f + ".body", "expected a body of " + qname(c.name()) + ", found " + qname(es.body));
    e.anchor_body = c.body_index(es.anchor);
    if (e.anchor_body < 0) spec.fail(f + ".anchor", "expected a body of " + qname(c.name()) + ", found " + qname(es.anchor));
    e.limb_length = es.limb_length ? *es.limb_length : chain_length(c, e.anchor_body, e.body);
    if (!(e.limb_length > 0))
      spec.fail(es.limb_length ? f + ".limb_length" : f + ".anchor",
                "limb length between " + qname(es.anchor) + " and " + qname(es.body) + " is zero (give limb_length)");
    out.push_back(e);
  }
  return out;
}

std::vector<int> resolve_feet(const CharacterSpec& spec, const Character& c) {
  std::vector<int> feet;
  for (size_t i = 0; i < spec.feet.size(); ++i) {
    const int b = c.body_index(spec.feet[i]);
    if (b < 0) spec.fail("feet[" + std::to_string(i) + "]", "expected a body of " + qname(c.name()) + ", found " + qname(spec.feet[i]));
    feet.push_back(b);
  }
  return feet;
}

ContactThresholds resolve_contact_thresholds(const CharacterSpec& spec, const Character& c) {
  ContactThresholds t;
  const double leg = c.leg_length();
  t.height = spec.contact_height ? *spec.contact_height : (leg > 0 ? 0.15 * leg : 0.12);
  t.speed = spec.contact_speed ? *spec.contact_speed : (leg > 0 ? 1.0 * leg : 0.8);
  return t;
}

// --- building ---

namespace {

std::unique_ptr<Character> build_skeleton(const CharacterSpec& spec) {
  Bvh skel;
  try {
    skel = is_embedded_path(spec.resolved_source) ? parse_bvh(read_resolved_text(spec.resolved_source), spec.resolved_source.string())
                                                  : read_bvh(spec.resolved_source.string());
  } catch (const BvhError& e) {
    spec.fail("source.bvh", e.what());
  }
  SkeletonOptions opt;
  opt.name = spec.name;
  opt.metres_per_unit = spec.metres_per_unit.value_or(0.0);
  opt.scale = spec.scale;
  opt.up_axis = spec.up_axis;
  opt.root_forward = spec.root_forward;
  opt.root_up = spec.root_up;
  if (!spec.root_body.empty()) {
    if (skel.find_joint(spec.root_body) < 0) spec.fail("root_body", "expected a joint of " + skel.source + ", found " + qname(spec.root_body));
    opt.root_joint = spec.root_body;
  }
  std::unique_ptr<SkeletonCharacter> sc;
  try {
    sc = std::make_unique<SkeletonCharacter>(skel, opt);
  } catch (const std::invalid_argument& e) {
    spec.fail("source", e.what());
  }
  sc->set_end_effectors(resolve_end_effectors(spec, *sc));
  const std::vector<int> feet = resolve_feet(spec, *sc);
  sc->set_foot_bodies(feet);
  double leg = 0;
  if (spec.leg_length) {
    leg = *spec.leg_length;
  } else if (!feet.empty()) {
    // The shortest root-to-foot chain: with feet = {ankle, toes} per side, root to ankle.
    leg = chain_length(*sc, 0, feet[0]);
    for (int f : feet) leg = std::min(leg, chain_length(*sc, 0, f));
  }
  sc->set_leg_length(leg);
  if (spec.standing_root_height) {
    sc->set_standing_root_height(*spec.standing_root_height);
  } else if (!feet.empty()) {
    // Root above the lowest foot in the upright rest pose.
    BodyFrames fr;
    Pose rest = sc->rest_pose();
    sc->forward_kinematics(rest, fr);
    double lowest = fr.position[feet[0]].z();
    for (int f : feet) lowest = std::min(lowest, fr.position[f].z());
    const double h = rest.root_position.z() - lowest;
    if (!(h > 0)) spec.fail("standing_root_height", "the rest pose has no foot below the root; give standing_root_height");
    sc->set_standing_root_height(h);
  }
  return sc;
}

}  // namespace

LoadedCharacter load_character(const CharacterSpec& spec) {
  LoadedCharacter lc;
  lc.spec = spec;
  if (spec.source_kind == SourceKind::Bvh) {
    lc.character = build_skeleton(spec);
  } else {
#if MF_HAVE_MJCF_CHARACTER
    lc.character = load_mjcf_character(spec);
#else
    spec.fail("source.mjcf", "MJCF characters are not available in this build (kinematics/character/mjcf_character.h missing)");
#endif
  }
  lc.contact = resolve_contact_thresholds(spec, *lc.character);
  return lc;
}

LoadedCharacter load_character(const fs::path& spec_path, const SpecSearchPaths& search) {
  return load_character(read_character_spec(spec_path, search));
}

fs::path builtin_spec_path(const std::string& name) {
  const fs::path on_disk = fs::path(MF_EMBEDDED_ASSETS_DIR) / "characters" / (name + ".json");
  std::error_code ec;
  if (fs::is_regular_file(on_disk, ec)) return on_disk;
  const std::string rel = "characters/" + name + ".json";
  if (!embedded_asset(rel).empty()) return fs::path(kEmbeddedPrefix + rel);
  std::string list;
  for (std::string_view n : embedded_asset_names()) {
    std::string s(n);
    if (s.rfind("characters/", 0) == 0 && s.size() > 16) list += (list.empty() ? "" : ", ") + s.substr(11, s.size() - 16);
  }
  throw SpecError("no built-in character named '" + name + "' (built-in: " + (list.empty() ? "none" : list) +
                  "; or give a path to a .json spec)");
}

LoadedCharacter load_character_by_name(const std::string& name_or_path, const SpecSearchPaths& search) {
  const bool is_path = name_or_path.size() > 5 && name_or_path.substr(name_or_path.size() - 5) == ".json";
  return load_character(is_path ? fs::path(name_or_path) : builtin_spec_path(name_or_path), search);
}

}  // namespace mf::kin
