// `moreflow view`'s page: one self-contained HTML file (template viz/viewer.html, compiled in)
// that plays stick figures side by side, one panel each, on one clock, with play/pause, a frame
// slider, speed control, orbit camera and the condition shown. The data is embedded as JSON
// (format in docs/viewer.md); nothing is fetched when the page opens.
//
// Not here: reading motion files (view_inputs.h), FK (stick_figure.h).
#pragma once
#include <string>
#include <vector>

#include "viz/stick_figure.h"

namespace mf::viz {

struct ViewerPage {
  std::string title;                // page heading and <title>
  std::string condition;            // shown under the title ("root-vel", "none", ...)
  std::vector<StickFigure> figures; // one panel each, left to right; all at the same fps
};

// The page's JSON document: {title, condition, fps, frames, figures: [{label, character, file,
// bodies, parent, side, frames, pos}]} with pos [frames * bodies * 3] rounded to 0.1 mm and
// frames the longest figure's (a shorter one holds its last pose). Throws
// std::invalid_argument for no figures, figures at different fps, or a figure without frames.
std::string viewer_page_json(const ViewerPage& page);
// The whole HTML text.
std::string render_viewer_page(const ViewerPage& page);
// Writes render_viewer_page() to `path` (throws std::runtime_error naming the path).
void write_viewer_page(const std::string& path, const ViewerPage& page);

// "&", "<", ">", '"' and "'" as HTML entities.
std::string html_escape(const std::string& text);

}  // namespace mf::viz
