// MJCF rewrite for MuJoCo 2.2.2 (see mjcf_rewrite.h for the list of changes). Passes, in order:
// parse -> inline <include> -> resolve asset paths and drop missing meshes/textures -> schema
// pass (unknown attributes/elements) -> value fixes (integrator, keyframes, autolimits) ->
// serialise and map rewritten lines back to the original files.
#include "kinematics/formats/mjcf_rewrite.h"

#include <mujoco/mujoco.h>

#include <algorithm>
#include <filesystem>
#include <fstream>
#include <map>
#include <memory>
#include <mutex>
#include <regex>
#include <set>
#include <sstream>
#include <unordered_map>
#include <unordered_set>

#include <pugixml.hpp>

namespace mf::kin {
namespace {
namespace fs = std::filesystem;

// ---------------------------------------------------------------------------------------------
// MuJoCo 2.2.2's own schema, parsed once from mj_printSchema's plain-text form:
//   "mujoco (!)                    model"
//   "   compiler (*)               autolimits boundmass ..."      (3 spaces per level)
//   "                              settotalmass ..."              (continuation: more attributes)
// "(R)" marks a recursive element (default, body); "(world)body" is both worldbody and body.
struct SchemaNode {
  std::string name, alias;
  bool recursive = false;
  std::set<std::string, std::less<>> attrs;
  std::vector<std::unique_ptr<SchemaNode>> children;

  const SchemaNode* child(std::string_view n) const {
    for (const auto& c : children)
      if (c->name == n || (!c->alias.empty() && c->alias == n)) return c.get();
    if (recursive && name == n) return this;
    return nullptr;
  }
  bool has_attr(std::string_view a) const { return attrs.find(a) != attrs.end(); }
};

std::unique_ptr<SchemaNode> parse_schema() {
  std::vector<char> buf(1 << 18);
  for (;;) {
    const int n = mj_printSchema(nullptr, buf.data(), static_cast<int>(buf.size()), 0, 0);
    if (n >= 0 && static_cast<size_t>(n) + 1 < buf.size()) break;
    buf.resize(buf.size() * 2);
  }
  auto root = std::make_unique<SchemaNode>();
  root->name = "#document";
  std::vector<SchemaNode*> stack{root.get()};
  SchemaNode* last = nullptr;
  std::istringstream in(std::string(buf.data()));
  std::string line;
  while (std::getline(in, line)) {
    const size_t indent = line.find_first_not_of(' ');
    if (indent == std::string::npos) continue;
    std::istringstream ls(line);
    std::vector<std::string> tok;
    for (std::string t; ls >> t;) tok.push_back(t);
    const bool element_line = tok.size() >= 2 && tok[1].size() >= 3 && tok[1].front() == '(' && tok[1].back() == ')';
    size_t first_attr = 0;
    if (element_line) {
      const size_t depth = indent / 3;
      if (depth + 1 > stack.size()) continue;  // malformed line; ignore (schema is MuJoCo's own)
      stack.resize(depth + 1);
      auto node = std::make_unique<SchemaNode>();
      node->name = tok[0];
      if (node->name.rfind("(world)", 0) == 0) {
        node->name = node->name.substr(7);
        node->alias = "world" + node->name;
      }
      node->recursive = tok[1] == "(R)";
      last = node.get();
      stack.back()->children.push_back(std::move(node));
      stack.push_back(last);
      first_attr = 2;
    }
    if (!last) continue;
    for (size_t i = first_attr; i < tok.size(); ++i) last->attrs.insert(tok[i]);
  }
  return root;
}

const SchemaNode& schema() {
  static const std::unique_ptr<SchemaNode> s = parse_schema();
  return *s;
}

// Elements whose attributes can change what mj_kinematics / mj_collision compute. Unknown
// attributes there are left for MuJoCo to reject; everywhere else they are dropped.
bool is_kinematic(std::string_view section, std::string_view tag) {
  if (section.empty()) return true;  // the <mujoco> root itself
  if (section == "compiler" || section == "contact") return true;
  if (section == "worldbody")
    return tag == "worldbody" || tag == "body" || tag == "inertial" || tag == "joint" || tag == "freejoint" ||
           tag == "geom" || tag == "site" || tag == "composite" || tag == "pin";
  if (section == "default") return tag == "default" || tag == "joint" || tag == "geom" || tag == "site" || tag == "mesh";
  if (section == "asset") return tag == "asset" || tag == "mesh" || tag == "hfield";
  return false;
}

// Newer attributes on kinematic elements that only affect dynamics: safe to drop.
bool is_dynamics_only(std::string_view tag, std::string_view attr) {
  if (tag == "joint") return attr == "actuatorfrcrange" || attr == "actuatorfrclimited" || attr == "actuatorgravcomp";
  if (tag == "body") return attr == "gravcomp";
  if (tag == "mesh") return attr == "maxhullvert" || attr == "inertia" || attr == "content_type";
  return false;
}

// ---------------------------------------------------------------------------------------------
// Notes: one per kind of change.
struct NoteData {
  int count = 0;
  std::vector<std::string> tags;  // element names involved, first-seen order
  std::string detail;             // e.g. the first missing file
};

class NoteBook {
 public:
  void add(const std::string& kind, std::string_view tag = {}, int n = 1, std::string_view detail = {}) {
    auto [it, inserted] = data_.try_emplace(kind);
    if (inserted) order_.push_back(kind);
    it->second.count += n;
    if (!tag.empty() && std::find(it->second.tags.begin(), it->second.tags.end(), tag) == it->second.tags.end())
      it->second.tags.emplace_back(tag);
    if (it->second.detail.empty() && !detail.empty()) it->second.detail = detail;
  }
  std::vector<MjcfRewriteNote> finish(const std::string& label) const {
    std::vector<MjcfRewriteNote> out;
    for (const auto& kind : order_) {
      const NoteData& d = data_.at(kind);
      out.push_back({kind, d.count, "moreflow: " + label + ": " + describe(kind, d)});
    }
    return out;
  }

 private:
  static std::string plural(int n, const std::string& one, const std::string& many) {
    return std::to_string(n) + " " + (n == 1 ? one : many);
  }
  static std::string tag_list(const NoteData& d) {
    std::string s;
    for (size_t i = 0; i < d.tags.size(); ++i) s += (i ? ", <" : "<") + d.tags[i] + ">";
    return s;
  }
  static std::string describe(const std::string& kind, const NoteData& d) {
    const auto colon = kind.find(':');
    const std::string family = kind.substr(0, colon);
    const std::string what = colon == std::string::npos ? "" : kind.substr(colon + 1);
    if (family == "attribute")
      return "removed attribute '" + what + "' from " + plural(d.count, "element", "elements") + " (" + tag_list(d) +
             "): unknown to MuJoCo 2.2.2, not used by kinematics";
    if (family == "element")
      return "removed " + plural(d.count, "<" + what + "> element", "<" + what + "> elements") +
             ": unknown to MuJoCo 2.2.2, not used by kinematics";
    if (family == "integrator") return "replaced integrator=\"" + what + "\" by \"implicit\" (unknown to MuJoCo 2.2.2)";
    if (family == "autolimits")
      return "set compiler autolimits=\"true\": " + plural(d.count, "element gives", "elements give") +
             " a range without limited= (the file relies on newer MuJoCo's default)";
    if (family == "keyframe-whitespace")
      return "trimmed surrounding whitespace in " + plural(d.count, "keyframe attribute", "keyframe attributes");
    if (family == "missing-mesh")
      return "removed " + plural(d.count, "mesh asset", "mesh assets") + " whose file is missing (first: " + d.detail + ")";
    if (family == "missing-mesh-geoms") return "removed " + plural(d.count, "geom", "geoms") + " whose mesh file is missing";
    if (family == "missing-mesh-default")
      return "removed mesh= from " + plural(d.count, "default geom", "default geoms") + " whose mesh file is missing";
    if (family == "missing-mesh-pairs")
      return "removed " + plural(d.count, "contact pair", "contact pairs") + " naming geoms removed for missing meshes";
    if (family == "massless-body")
      return "gave " + plural(d.count, "body", "bodies") +
             " left without geoms a tiny <inertial> (1 g): only its meshes' files were missing";
    if (family == "missing-texture")
      return "removed " + plural(d.count, "texture", "textures") + " whose file is missing (first: " + d.detail +
             ") and their use in materials";
    return kind + " (" + std::to_string(d.count) + ")";
  }
  std::vector<std::string> order_;
  std::map<std::string, NoteData> data_;
};

// ---------------------------------------------------------------------------------------------
// Where every element came from: file (one entry per inclusion) and line.
struct SourceFile {
  std::string path;   // absolute, normalised ("" for in-memory text)
  std::string label;  // base name used in messages
  int parent = -1;    // the including file, for cycle detection
};
struct Origin {
  int file = -1;
  int line = 0;
};

std::vector<size_t> line_starts(std::string_view text) {
  std::vector<size_t> starts{0};
  for (size_t i = 0; i < text.size(); ++i)
    if (text[i] == '\n') starts.push_back(i + 1);
  return starts;
}
int line_of(const std::vector<size_t>& starts, ptrdiff_t offset) {
  if (offset < 0) return 0;
  return static_cast<int>(std::upper_bound(starts.begin(), starts.end(), static_cast<size_t>(offset)) - starts.begin());
}

class Rewriter {
 public:
  Rewriter(std::string label, std::string path) : label_(std::move(label)), path_(std::move(path)) {}

  MjcfRewrite run(std::string_view text, const fs::path& base_dir, const std::vector<MjcfExtraSite>& extra_sites) {
    base_dir_ = base_dir;
    files_.push_back({path_, label_, -1});
    parse_into(doc_, text, 0);
    root_ = doc_.child("mujoco");
    if (!root_)
      throw MjcfError("rewrite_mjcf: " + label_ + ": expected a <mujoco> root element, found " +
                      (doc_.first_child() ? "<" + std::string(doc_.first_child().name()) + ">" : "an empty document"));
    inline_includes();
    resolve_assets();
    schema_pass(root_, schema().child("mujoco"), "");
    fix_values();
    add_sites(extra_sites);
    return finish();
  }

 private:
  // -- parsing ---------------------------------------------------------------------------------
  void parse_into(pugi::xml_document& doc, std::string_view text, int file) {
    const pugi::xml_parse_result r = doc.load_buffer(text.data(), text.size(), pugi::parse_default, pugi::encoding_utf8);
    const auto starts = line_starts(text);
    if (!r)
      throw MjcfError("rewrite_mjcf: " + files_[file].label + " line " + std::to_string(line_of(starts, r.offset)) +
                      ": XML syntax error: " + r.description());
    record_origins(doc, starts, file);
  }
  void record_origins(pugi::xml_node n, const std::vector<size_t>& starts, int file) {
    for (pugi::xml_node c = n.first_child(); c; c = c.next_sibling()) {
      if (c.type() != pugi::node_element) continue;
      origin_[c.internal_object()] = {file, line_of(starts, c.offset_debug())};
      record_origins(c, starts, file);
    }
  }
  // Copies carry their source's origin.
  void copy_origins(pugi::xml_node copy, pugi::xml_node source) {
    auto it = origin_.find(source.internal_object());
    if (it != origin_.end()) origin_[copy.internal_object()] = it->second;
    pugi::xml_node c = copy.first_child(), s = source.first_child();
    for (; c && s; c = c.next_sibling(), s = s.next_sibling()) copy_origins(c, s);
  }
  void forget(pugi::xml_node n) {
    origin_.erase(n.internal_object());
    for (pugi::xml_node c = n.first_child(); c; c = c.next_sibling()) forget(c);
  }
  void remove(pugi::xml_node n) {
    forget(n);
    n.parent().remove_child(n);
  }
  int file_of(pugi::xml_node n) const {
    auto it = origin_.find(n.internal_object());
    return it == origin_.end() ? 0 : it->second.file;
  }
  std::string where(pugi::xml_node n) const {
    auto it = origin_.find(n.internal_object());
    if (it == origin_.end()) return label_;
    return files_[it->second.file].label + " line " + std::to_string(it->second.line);
  }

  // -- <include file="..."/>: the included file's <mujoco> children replace the element ---------
  void inline_includes() {
    for (int guard = 0;; ++guard) {
      pugi::xpath_node hit = root_.select_node("//include");
      if (!hit) return;
      pugi::xml_node inc = hit.node();
      if (guard > 1000) throw MjcfError("rewrite_mjcf: " + label_ + ": more than 1000 <include> elements");
      const std::string file = inc.attribute("file").value();
      if (file.empty()) throw MjcfError("rewrite_mjcf: " + where(inc) + ": <include> without file=");
      const int including = file_of(inc);
      fs::path dir = files_[including].path.empty() ? base_dir_ : fs::path(files_[including].path).parent_path();
      fs::path p = fs::path(file).is_absolute() ? fs::path(file) : dir / file;
      if (!fs::exists(p) && !fs::path(file).is_absolute()) p = base_dir_ / file;  // MuJoCo's rule: the main file's folder
      if (!fs::exists(p))
        throw MjcfError("rewrite_mjcf: " + where(inc) + ": included file '" + file + "' not found (looked in " +
                        dir.string() + ")");
      const std::string canon = fs::weakly_canonical(p).string();
      for (int f = including; f >= 0; f = files_[f].parent)
        if (files_[f].path == canon) throw MjcfError("rewrite_mjcf: " + where(inc) + ": <include> cycle through " + file);
      std::ifstream in(canon, std::ios::binary);
      std::stringstream ss;
      ss << in.rdbuf();
      if (!in) throw MjcfError("rewrite_mjcf: " + where(inc) + ": cannot read included file " + canon);
      const std::string text = ss.str();
      files_.push_back({canon, fs::path(canon).filename().string(), including});
      pugi::xml_document sub;
      parse_into(sub, text, static_cast<int>(files_.size()) - 1);
      pugi::xml_node sub_root = sub.child("mujoco");
      if (!sub_root)
        throw MjcfError("rewrite_mjcf: " + files_.back().label + ": included file must have a <mujoco> root element");
      pugi::xml_node parent = inc.parent();
      for (pugi::xml_node c = sub_root.first_child(); c; c = c.next_sibling()) {
        if (c.type() != pugi::node_element) continue;
        pugi::xml_node copy = parent.insert_copy_before(c, inc);
        copy_origins(copy, c);
      }
      remove(inc);
    }
  }

  // -- asset paths; missing meshes and textures -----------------------------------------------
  void resolve_assets() {
    std::string meshdir, texturedir, assetdir;
    bool strip = false;
    for (pugi::xml_node c : root_.children("compiler")) {
      if (auto a = c.attribute("meshdir")) meshdir = a.value();
      if (auto a = c.attribute("texturedir")) texturedir = a.value();
      if (auto a = c.attribute("assetdir")) assetdir = a.value();
      if (auto a = c.attribute("strippath")) strip = a.as_bool();
      // Paths become absolute below, so the folders (and stripping) are spent.
      c.remove_attribute("meshdir");
      c.remove_attribute("texturedir");
      c.remove_attribute("assetdir");
      if (c.attribute("strippath")) c.attribute("strippath").set_value("false");
    }
    if (meshdir.empty()) meshdir = assetdir;
    if (texturedir.empty()) texturedir = assetdir;
    auto resolve = [&](const std::string& dir, std::string file) {
      if (strip) file = fs::path(file).filename().string();
      fs::path f(file);
      if (f.is_absolute()) return f.lexically_normal();
      fs::path d(dir);
      return (d.is_absolute() ? d / f : base_dir_ / d / f).lexically_normal();
    };

    std::unordered_set<std::string> missing_meshes, missing_textures;
    for (pugi::xml_node asset : root_.children("asset")) {
      for (pugi::xml_node a = asset.first_child(); a;) {
        pugi::xml_node next = a.next_sibling();
        const std::string_view tag = a.name();
        if (tag == "mesh" || tag == "skin" || tag == "hfield") {
          if (pugi::xml_attribute f = a.attribute("file")) {
            const fs::path full = resolve(meshdir, f.value());
            if (tag == "mesh" && !a.attribute("name"))  // MuJoCo's default name: the file's stem
              a.append_attribute("name") = fs::path(f.value()).stem().string().c_str();
            if (tag == "mesh" && !fs::exists(full)) {
              missing_meshes.insert(a.attribute("name").value());
              notes_.add("missing-mesh", "mesh", 1, full.string());
              remove(a);
            } else {
              f.set_value(full.string().c_str());
            }
          }
        } else if (tag == "texture") {
          bool missing = false;
          for (const char* attr : {"file", "fileright", "fileleft", "fileup", "filedown", "filefront", "fileback"}) {
            pugi::xml_attribute f = a.attribute(attr);
            if (!f) continue;
            const fs::path full = resolve(texturedir, f.value());
            if (!fs::exists(full)) {
              missing = true;
              notes_.add("missing-texture", "texture", 1, full.string());
              break;
            }
            f.set_value(full.string().c_str());
          }
          if (missing) {
            missing_textures.insert(a.attribute("name").value());
            remove(a);
          }
        }
        a = next;
      }
    }
    if (!missing_textures.empty()) {
      for (pugi::xpath_node x : root_.select_nodes("//material[@texture]"))
        if (missing_textures.count(x.node().attribute("texture").value())) x.node().remove_attribute("texture");
    }
    if (!missing_meshes.empty()) remove_geoms_of(missing_meshes);
  }

  // Default classes by name (the top <default> without class= is "main").
  std::map<std::string, pugi::xml_node> default_classes() const {
    std::map<std::string, pugi::xml_node> classes;
    for (pugi::xpath_node x : root_.select_nodes("//default")) {
      pugi::xml_node d = x.node();
      std::string name = d.attribute("class").value();
      if (name.empty() && std::string_view(d.parent().name()) == "mujoco") name = "main";
      if (!name.empty()) classes[name] = d;
    }
    return classes;
  }
  static bool is_actuator_tag(std::string_view t) {
    return t == "general" || t == "motor" || t == "position" || t == "velocity" || t == "intvelocity" ||
           t == "damper" || t == "cylinder" || t == "muscle" || t == "adhesion";
  }
  // The value of `attr` an element gets, like MuJoCo: its own, else from its default class
  // (class=, else the nearest body childclass=, else "main") and that class's ancestors.
  // Actuator shortcuts share one actuator default, so any actuator element of a class counts.
  pugi::xml_attribute effective_attr(pugi::xml_node el, const char* attr,
                                     const std::map<std::string, pugi::xml_node>& classes) const {
    if (pugi::xml_attribute a = el.attribute(attr)) return a;
    const std::string_view tag = el.name();
    std::string cls = el.attribute("class").value();
    for (pugi::xml_node b = el.parent(); cls.empty() && b; b = b.parent())
      if (pugi::xml_attribute a = b.attribute("childclass")) cls = a.value();
    if (cls.empty()) cls = "main";
    auto it = classes.find(cls);
    for (pugi::xml_node d = it == classes.end() ? pugi::xml_node() : it->second;
         d && std::string_view(d.name()) == "default"; d = d.parent())
      for (pugi::xml_node c = d.first_child(); c; c = c.next_sibling())
        if ((tag == c.name() || (is_actuator_tag(tag) && is_actuator_tag(c.name()))) && c.attribute(attr))
          return c.attribute(attr);
    return {};
  }

  void remove_geoms_of(const std::unordered_set<std::string>& meshes) {
    const auto classes = default_classes();
    std::unordered_set<std::string> removed_names;
    std::vector<pugi::xml_node> doomed;
    for (pugi::xml_node wb : root_.children("worldbody"))
      for (pugi::xpath_node x : wb.select_nodes(".//geom"))
        if (pugi::xml_attribute m = effective_attr(x.node(), "mesh", classes); m && meshes.count(m.value()))
          doomed.push_back(x.node());
    std::vector<pugi::xml_node> touched_bodies;
    for (pugi::xml_node g : doomed) {
      if (auto n = g.attribute("name")) removed_names.insert(n.value());
      touched_bodies.push_back(g.parent());
      notes_.add("missing-mesh-geoms", "geom");
      remove(g);
    }
    for (pugi::xpath_node x : root_.select_nodes("//default/geom[@mesh]"))
      if (meshes.count(x.node().attribute("mesh").value())) {
        x.node().remove_attribute("mesh");
        notes_.add("missing-mesh-default", "geom");
      }
    if (!removed_names.empty())
      for (pugi::xpath_node x : root_.select_nodes("//contact/pair"))
        if (removed_names.count(x.node().attribute("geom1").value()) || removed_names.count(x.node().attribute("geom2").value())) {
          notes_.add("missing-mesh-pairs", "pair");
          remove(x.node());
        }
    std::unordered_set<const void*> seen;
    for (pugi::xml_node b : touched_bodies) {
      if (!seen.insert(b.internal_object()).second) continue;
      if (std::string_view(b.name()) != "body" || b.child("geom") || b.child("inertial")) continue;
      pugi::xml_node in = b.prepend_child("inertial");
      in.append_attribute("pos") = "0 0 0";
      in.append_attribute("mass") = "0.001";
      in.append_attribute("diaginertia") = "1e-7 1e-7 1e-7";
      notes_.add("massless-body", "body");
    }
  }

  // -- schema: drop what 2.2.2 does not know where kinematics does not care -----------------------
  void schema_pass(pugi::xml_node el, const SchemaNode* node, std::string_view section) {
    const std::string_view tag = el.name();
    const bool kinematic = is_kinematic(section, tag);
    for (pugi::xml_attribute a = el.first_attribute(); a;) {
      pugi::xml_attribute next = a.next_attribute();
      const std::string_view name = a.name();
      if (!node->has_attr(name) && (!kinematic || is_dynamics_only(tag, name))) {
        notes_.add("attribute:" + std::string(name), tag);
        el.remove_attribute(a);
      }
      a = next;
    }
    for (pugi::xml_node c = el.first_child(); c;) {
      pugi::xml_node next = c.next_sibling();
      if (c.type() == pugi::node_element) {
        const std::string_view child_section = section.empty() ? std::string_view(c.name()) : section;
        const SchemaNode* cn = node->child(c.name());
        if (cn) {
          schema_pass(c, cn, child_section);
        } else if (!is_kinematic(child_section, c.name()) && !(kinematic && !section.empty())) {
          notes_.add("element:" + std::string(c.name()), c.name());
          remove(c);
        }
        // else: unknown element inside a kinematic one -> MuJoCo reports it.
      }
      c = next;
    }
  }

  // -- attribute values ----------------------------------------------------------------------
  void fix_values() {
    for (pugi::xml_node opt : root_.children("option"))
      if (pugi::xml_attribute a = opt.attribute("integrator"); a && std::string_view(a.value()) == "implicitfast") {
        a.set_value("implicit");
        notes_.add("integrator:implicitfast", "option");
      }
    for (pugi::xml_node kf : root_.children("keyframe"))
      for (pugi::xml_node key : kf.children("key"))
        for (pugi::xml_attribute a = key.first_attribute(); a; a = a.next_attribute()) {
          const std::string v = a.value();
          const size_t b = v.find_first_not_of(" \t\r\n"), e = v.find_last_not_of(" \t\r\n");
          const std::string t = b == std::string::npos ? std::string() : v.substr(b, e - b + 1);
          if (t != v) {
            a.set_value(t.c_str());
            notes_.add("keyframe-whitespace", "key");
          }
        }
    // autolimits: newer MuJoCo infers limited= from range=; 2.2.2 needs it said.
    bool said = false;
    for (pugi::xml_node c : root_.children("compiler")) said |= static_cast<bool>(c.attribute("autolimits"));
    if (said) return;
    // Count the real elements (not defaults) whose range ends up without a limited flag.
    int relying = 0;
    static const std::pair<const char*, const char*> kRangeLimited[] = {
        {"range", "limited"}, {"ctrlrange", "ctrllimited"}, {"forcerange", "forcelimited"}, {"actrange", "actlimited"}};
    const auto classes = default_classes();
    auto count = [&](pugi::xml_node el) {
      for (const auto& [range, limited] : kRangeLimited) {
        if (std::string_view(el.name()) == "muscle" && std::string_view(range) == "range") continue;  // not a limit
        if (effective_attr(el, range, classes) && !effective_attr(el, limited, classes)) ++relying;
      }
    };
    for (pugi::xml_node wb : root_.children("worldbody"))
      for (pugi::xpath_node x : wb.select_nodes(".//joint")) count(x.node());
    for (pugi::xml_node t : root_.children("tendon"))
      for (pugi::xml_node c : t.children()) count(c);
    for (pugi::xml_node a : root_.children("actuator"))
      for (pugi::xml_node c : a.children()) count(c);
    if (relying == 0) return;
    pugi::xml_node compiler = root_.child("compiler");
    if (!compiler) compiler = root_.prepend_child("compiler");
    compiler.append_attribute("autolimits") = "true";
    notes_.add("autolimits", "compiler", relying);
  }

  // -- sites requested by the caller ---------------------------------------------------------------
  void add_sites(const std::vector<MjcfExtraSite>& sites) {
    for (const MjcfExtraSite& s : sites) {
      if (s.name.empty()) throw MjcfError("rewrite_mjcf: " + label_ + ": an added site needs a name");
      pugi::xml_node body;
      for (pugi::xml_node wb : root_.children("worldbody")) {
        for (pugi::xpath_node x : wb.select_nodes(".//body"))
          if (s.body == x.node().attribute("name").value()) body = x.node();
        if (s.body == "world") body = wb;
      }
      if (!body)
        throw MjcfError("rewrite_mjcf: " + label_ + ": cannot add site '" + s.name + "': no body named '" + s.body + "'");
      for (pugi::xpath_node x : root_.select_nodes("//site"))
        if (s.name == x.node().attribute("name").value())
          throw MjcfError("rewrite_mjcf: " + label_ + ": cannot add site '" + s.name + "': the model already has a site of that name");
      std::ostringstream pos;
      pos.precision(17);
      pos << s.pos[0] << " " << s.pos[1] << " " << s.pos[2];
      pugi::xml_node site = body.append_child("site");
      site.append_attribute("name") = s.name.c_str();
      site.append_attribute("pos") = pos.str().c_str();
      site.append_attribute("group") = "5";
    }
  }

  // -- output ----------------------------------------------------------------------------------
  MjcfRewrite finish() {
    MjcfRewrite out;
    std::ostringstream os;
    doc_.save(os, "  ", pugi::format_indent, pugi::encoding_utf8);
    out.xml = os.str();
    out.label = label_;
    out.path = path_;
    out.notes = notes_.finish(label_);
    // Map each rewritten line back: re-parse the output and walk both trees side by side.
    const auto starts = line_starts(out.xml);
    out.line_origin.assign(starts.size() + 1, {});
    pugi::xml_document again;
    if (again.load_buffer(out.xml.data(), out.xml.size())) map_lines(doc_, again, starts, out.line_origin);
    return out;
  }
  void map_lines(pugi::xml_node a, pugi::xml_node b, const std::vector<size_t>& starts,
                 std::vector<MjcfSourceLine>& lines) const {
    pugi::xml_node ca = a.first_child(), cb = b.first_child();
    while (ca && cb) {
      if (ca.type() != pugi::node_element) {
        ca = ca.next_sibling();
        continue;
      }
      if (cb.type() != pugi::node_element) {
        cb = cb.next_sibling();
        continue;
      }
      const int line = line_of(starts, cb.offset_debug());
      auto it = origin_.find(ca.internal_object());
      if (it != origin_.end() && line > 0 && static_cast<size_t>(line) < lines.size())
        lines[line] = {files_[it->second.file].label, it->second.line};
      map_lines(ca, cb, starts, lines);
      ca = ca.next_sibling();
      cb = cb.next_sibling();
    }
  }

  std::string label_, path_;
  fs::path base_dir_;
  pugi::xml_document doc_;
  pugi::xml_node root_;
  std::vector<SourceFile> files_;
  std::unordered_map<const void*, Origin> origin_;
  NoteBook notes_;
};

}  // namespace

std::string MjcfRewrite::translate_error(const std::string& mujoco_error) const {
  static const std::regex kLine(R"(line( = | )(\d+))");
  std::string out;
  auto begin = std::sregex_iterator(mujoco_error.begin(), mujoco_error.end(), kLine);
  size_t last = 0;
  for (auto it = begin; it != std::sregex_iterator(); ++it) {
    const std::smatch& m = *it;
    out += mujoco_error.substr(last, m.position(0) - last);
    const long n = std::stol(m[2].str());
    if (n > 0 && static_cast<size_t>(n) < line_origin.size() && line_origin[n].line > 0)
      out += "line" + m[1].str() + std::to_string(line_origin[n].line) + " of " + line_origin[n].file;
    else
      out += m.str(0);
    last = m.position(0) + m.length(0);
  }
  out += mujoco_error.substr(last);
  while (!out.empty() && (out.back() == '\n' || out.back() == ' ' || out.back() == '\r')) out.pop_back();
  return out;
}

MjcfRewrite rewrite_mjcf_file(const std::string& path, const std::vector<MjcfExtraSite>& extra_sites) {
  if (path.empty()) throw MjcfError("rewrite_mjcf_file: empty path");
  std::error_code ec;
  const fs::path p = fs::absolute(path, ec).lexically_normal();
  if (ec || !fs::is_regular_file(p)) throw MjcfError("rewrite_mjcf_file: " + path + ": file not found");
  std::ifstream in(p, std::ios::binary);
  std::stringstream ss;
  ss << in.rdbuf();
  if (!in) throw MjcfError("rewrite_mjcf_file: " + path + ": cannot read the file");
  const std::string text = ss.str();
  Rewriter r(p.filename().string(), p.string());
  return r.run(text, p.parent_path(), extra_sites);
}

MjcfRewrite rewrite_mjcf_text(std::string_view xml, const std::string& label, const std::string& base_dir,
                              const std::vector<MjcfExtraSite>& extra_sites) {
  std::error_code ec;
  const fs::path dir = base_dir.empty() ? fs::current_path(ec) : fs::absolute(base_dir, ec);
  Rewriter r(label, "");
  return r.run(xml, dir, extra_sites);
}

}  // namespace mf::kin
