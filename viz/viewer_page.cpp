// The viewer page writer (viewer_page.h): template + embedded JSON.
#include "viz/viewer_page.h"

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <cstdlib>
#include <fstream>
#include <iterator>
#include <nlohmann/json.hpp>
#include <stdexcept>
#include <string_view>
#include <utility>

#include "viz/viewer_template.h"

namespace mf::viz {

namespace {

// The template with each placeholder (each must appear exactly once in it: the template is ours,
// so anything else is a build mistake, reported as such) replaced by its value. The template
// is cut at the placeholders first, so a value that happens to contain a placeholder's text
// (a title, the three.js source) is never searched again.
std::string fill_template(std::string_view tpl, const std::vector<std::pair<std::string, const std::string*>>& values) {
  std::vector<std::pair<size_t, size_t>> at;  // (position in tpl, index in values)
  for (size_t i = 0; i < values.size(); ++i) {
    const std::string& key = values[i].first;
    const size_t p = tpl.find(key);
    if (p == std::string_view::npos || tpl.find(key, p + key.size()) != std::string_view::npos)
      throw std::logic_error("viz/viewer.html: placeholder " + key + " must appear exactly once");
    at.emplace_back(p, i);
  }
  std::sort(at.begin(), at.end());
  std::string out;
  size_t from = 0;
  for (const auto& [p, i] : at) {
    out.append(tpl.substr(from, p - from));
    out += *values[i].second;
    from = p + values[i].first.size();
  }
  out.append(tpl.substr(from));
  return out;
}

// v rounded to 1/per_unit (per_unit a power of ten: dividing by it gives the shortest decimal,
// where multiplying by 1e-4 would print 0.9999979999999999).
double round_to(double v, double per_unit) { return std::round(v * per_unit) / per_unit; }

std::string base64(const std::vector<uint8_t>& bytes) {
  static const char* kAlphabet = "ABCDEFGHIJKLMNOPQRSTUVWXYZabcdefghijklmnopqrstuvwxyz0123456789+/";
  std::string out;
  out.reserve((bytes.size() + 2) / 3 * 4);
  for (size_t i = 0; i < bytes.size(); i += 3) {
    const uint32_t b0 = bytes[i], b1 = i + 1 < bytes.size() ? bytes[i + 1] : 0, b2 = i + 2 < bytes.size() ? bytes[i + 2] : 0;
    const uint32_t w = (b0 << 16) | (b1 << 8) | b2;
    out += kAlphabet[(w >> 18) & 63];
    out += kAlphabet[(w >> 12) & 63];
    out += i + 1 < bytes.size() ? kAlphabet[(w >> 6) & 63] : '=';
    out += i + 2 < bytes.size() ? kAlphabet[w & 63] : '=';
  }
  return out;
}

// A mesh as {name, nv, nf, source_faces, lo, step, vert, face, index}: vertex k of axis a is
// lo[a] + step[a] * q with q the k-th uint16 (little-endian) of base64 `vert`; faces are
// uint16 (index 2) or uint32 (index 4) little-endian triples in base64 `face`.
nlohmann::json mesh_json(const MeshData& m) {
  double lo[3] = {0, 0, 0}, hi[3] = {0, 0, 0};
  for (int k = 0; k < 3; ++k) {
    lo[k] = hi[k] = m.num_vertices() ? m.vert[k] : 0.0;
    for (int v = 0; v < m.num_vertices(); ++v) {
      lo[k] = std::min(lo[k], static_cast<double>(m.vert[3 * v + k]));
      hi[k] = std::max(hi[k], static_cast<double>(m.vert[3 * v + k]));
    }
  }
  double step[3];
  for (int k = 0; k < 3; ++k) step[k] = std::max(hi[k] - lo[k], 1e-9) / 65535.0;
  std::vector<uint8_t> vert;
  vert.reserve(m.vert.size() * 2);
  for (int v = 0; v < m.num_vertices(); ++v)
    for (int k = 0; k < 3; ++k) {
      const double q = std::clamp(std::round((m.vert[3 * v + k] - lo[k]) / step[k]), 0.0, 65535.0);
      const auto u = static_cast<uint16_t>(q);
      vert.push_back(static_cast<uint8_t>(u & 0xff));
      vert.push_back(static_cast<uint8_t>(u >> 8));
    }
  const int index_bytes = m.num_vertices() <= 65536 ? 2 : 4;
  std::vector<uint8_t> face;
  face.reserve(m.face.size() * index_bytes);
  for (int i : m.face)
    for (int b = 0; b < index_bytes; ++b) face.push_back(static_cast<uint8_t>((static_cast<uint32_t>(i) >> (8 * b)) & 0xff));
  nlohmann::json j;
  j["name"] = m.name;
  j["nv"] = m.num_vertices();
  j["nf"] = m.num_faces();
  j["source_faces"] = m.source_faces;
  j["lo"] = {lo[0], lo[1], lo[2]};
  j["step"] = {step[0], step[1], step[2]};
  j["index"] = index_bytes;
  j["vert"] = base64(vert);
  j["face"] = base64(face);
  return j;
}

nlohmann::json geometry_json(const RobotGeometry& g) {
  nlohmann::json j;
  j["geoms"] = nlohmann::json::array();
  for (const GeomShape& s : g.geoms) {
    nlohmann::json e;
    e["type"] = s.type;
    e["name"] = s.name;
    e["body"] = s.body;
    e["size"] = {round_to(s.size[0], 1e5), round_to(s.size[1], 1e5), round_to(s.size[2], 1e5)};
    e["pos"] = {round_to(s.pos[0], 1e5), round_to(s.pos[1], 1e5), round_to(s.pos[2], 1e5)};
    e["quat"] = {round_to(s.quat[0], 1e6), round_to(s.quat[1], 1e6), round_to(s.quat[2], 1e6), round_to(s.quat[3], 1e6)};
    e["rgba"] = {round_to(s.rgba[0], 1e3), round_to(s.rgba[1], 1e3), round_to(s.rgba[2], 1e3), round_to(s.rgba[3], 1e3)};
    if (s.mesh >= 0) e["mesh"] = s.mesh;
    j["geoms"].push_back(std::move(e));
  }
  j["meshes"] = nlohmann::json::array();
  for (const MeshData& m : g.meshes) j["meshes"].push_back(mesh_json(m));
  return j;
}

}  // namespace

bool page_needs_three_js(const ViewerPage& page) {
  return std::any_of(page.figures.begin(), page.figures.end(), [](const StickFigure& f) { return f.geometry.has_value(); });
}

std::string three_js_path() {
  if (const char* env = std::getenv("MF_THREE_JS"); env && *env) return env;
  return "/usr/share/javascript/three/three.min.js";
}

std::string read_three_js() {
  const std::string path = three_js_path();
  const std::string ways_out =
      " (install the Debian package libjs-three, or set MF_THREE_JS=/path/to/three.min.js, or pass --sticks to draw "
      "stick figures without it)";
  std::ifstream f(path, std::ios::binary);
  if (!f) throw std::runtime_error("view: the robot panels need three.js: cannot read " + path + ways_out);
  std::string text((std::istreambuf_iterator<char>(f)), std::istreambuf_iterator<char>());
  if (text.find("WebGLRenderer") == std::string::npos || text.find("REVISION") == std::string::npos)
    throw std::runtime_error("view: " + path + " does not look like three.js's browser build (no WebGLRenderer)" + ways_out);
  // Inlined inside <script>: a "</script" in it would end the element early.
  if (text.find("</script") != std::string::npos)
    throw std::runtime_error("view: " + path + " contains '</script' and cannot be inlined");
  return text;
}

std::string html_escape(const std::string& text) {
  std::string out;
  out.reserve(text.size());
  for (char c : text) {
    switch (c) {
      case '&': out += "&amp;"; break;
      case '<': out += "&lt;"; break;
      case '>': out += "&gt;"; break;
      case '"': out += "&quot;"; break;
      case '\'': out += "&#39;"; break;
      default: out += c;
    }
  }
  return out;
}

std::string viewer_page_json(const ViewerPage& page) {
  if (page.figures.empty()) throw std::invalid_argument("viewer page: no figures to show");
  const double fps = page.figures.front().fps;
  int frames = 0;
  for (const StickFigure& f : page.figures) {
    if (f.frames < 1) throw std::invalid_argument("viewer page: figure '" + f.label + "' has no frames");
    if (std::fabs(f.fps - fps) > 1e-6 * fps)
      throw std::invalid_argument("viewer page: figure '" + f.label + "' is at " + std::to_string(f.fps) + " fps, '" +
                                  page.figures.front().label + "' at " + std::to_string(fps) +
                                  " (resample to one rate first)");
    frames = std::max(frames, f.frames);
  }
  nlohmann::json doc;
  doc["title"] = page.title;
  doc["condition"] = page.condition;
  doc["fps"] = fps;
  doc["frames"] = frames;
  doc["figures"] = nlohmann::json::array();
  for (const StickFigure& f : page.figures) {
    nlohmann::json j;
    j["label"] = f.label;
    j["character"] = f.character;
    j["file"] = f.file;
    j["bodies"] = f.bodies;
    j["parent"] = f.parent;
    j["side"] = f.side;
    j["frames"] = f.frames;
    // Rounded to 0.1 mm: keeps the page small (about 7 bytes per number) and exact enough to draw.
    std::vector<double> pos(f.positions.size());
    for (size_t i = 0; i < pos.size(); ++i) pos[i] = std::round(static_cast<double>(f.positions[i]) * 1e4) / 1e4;
    j["pos"] = std::move(pos);
    if (f.geometry) {
      if (f.rotations.size() != static_cast<size_t>(f.frames) * f.bodies.size() * 4)
        throw std::invalid_argument("viewer page: figure '" + f.label + "' has geometry but " +
                                    std::to_string(f.rotations.size()) + " rotation numbers, expected frames * bodies * 4 = " +
                                    std::to_string(static_cast<size_t>(f.frames) * f.bodies.size() * 4));
      std::vector<double> rot(f.rotations.size());
      for (size_t i = 0; i < rot.size(); ++i) rot[i] = round_to(static_cast<double>(f.rotations[i]), 1e4);
      j["rot"] = std::move(rot);
      j["geometry"] = geometry_json(*f.geometry);
    }
    doc["figures"].push_back(std::move(j));
  }
  return doc.dump();
}

std::string render_viewer_page(const ViewerPage& page) {
  std::string json = viewer_page_json(page);
  // Inside <script>, "</" could close the element early; "<\/" is the same JSON string.
  for (size_t at = json.find("</"); at != std::string::npos; at = json.find("</", at + 3)) json.replace(at, 2, "<\\/");
  const std::string title = html_escape(page.title);
  std::string three;
  if (page_needs_three_js(page)) {
    if (page.three_js.empty())
      throw std::invalid_argument("viewer page: a figure has robot geometry but no three.js was given (read_three_js())");
    three = "<script>/* three.js (Debian libjs-three), inlined */\n" + page.three_js + "\n</script>";
  }
  return fill_template(viewer_template(), {{"{{MF_TITLE}}", &title}, {"{{MF_DATA}}", &json}, {"{{MF_THREE_JS}}", &three}});
}

void write_viewer_page(const std::string& path, const ViewerPage& page) {
  const std::string html = render_viewer_page(page);
  std::ofstream f(path, std::ios::binary);
  if (!f) throw std::runtime_error(path + ": cannot open for writing");
  f << html;
  f.close();
  if (!f) throw std::runtime_error(path + ": write error");
}

}  // namespace mf::viz
