// The viewer page writer (viewer_page.h): template + embedded JSON.
#include "viz/viewer_page.h"

#include <algorithm>
#include <cmath>
#include <fstream>
#include <nlohmann/json.hpp>
#include <stdexcept>

#include "viz/viewer_template.h"

namespace mf::viz {

namespace {

// Replaces the single occurrence of `key` in `text` (the template is ours: a missing or
// repeated placeholder is a build mistake, reported as such).
void replace_once(std::string& text, const std::string& key, const std::string& value) {
  const size_t at = text.find(key);
  if (at == std::string::npos || text.find(key, at + key.size()) != std::string::npos)
    throw std::logic_error("viz/viewer.html: placeholder " + key + " must appear exactly once");
  text.replace(at, key.size(), value);
}

}  // namespace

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
    doc["figures"].push_back(std::move(j));
  }
  return doc.dump();
}

std::string render_viewer_page(const ViewerPage& page) {
  std::string json = viewer_page_json(page);
  // Inside <script>, "</" could close the element early; "<\/" is the same JSON string.
  for (size_t at = json.find("</"); at != std::string::npos; at = json.find("</", at + 3)) json.replace(at, 2, "<\\/");
  std::string html(viewer_template());
  replace_once(html, "{{MF_TITLE}}", html_escape(page.title));
  replace_once(html, "{{MF_DATA}}", json);
  return html;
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
