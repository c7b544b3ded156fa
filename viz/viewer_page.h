// `moreflow view`'s page: one self-contained HTML file (template viz/viewer.html, compiled in)
// that plays figures side by side, one panel each, on one clock, with play/pause, a frame
// slider, speed control, orbit camera and the condition shown. A figure with robot geometry
// (an MJCF character, robot_geometry.h) is drawn as the robot itself with three.js (WebGL),
// whose script (Debian libjs-three) is then inlined; stick figures are drawn on a 2-D canvas.
// The data is embedded as JSON (format in docs/viewer.md); nothing is fetched when the page opens.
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
  // three.js's browser build (three.min.js), inlined when a figure has geometry; see
  // read_three_js(). Empty: render_viewer_page throws for a page that needs it.
  std::string three_js;
};

// True when some figure carries robot geometry (the page then needs three.js).
bool page_needs_three_js(const ViewerPage& page);

// Where read_three_js() looks: $MF_THREE_JS if set, else Debian libjs-three's
// /usr/share/javascript/three/three.min.js.
std::string three_js_path();
// The text of three_js_path(). Throws std::runtime_error naming the path, the Debian package
// and the two ways out (MF_THREE_JS, `view --sticks`) when it is missing or does not look like
// three.js.
std::string read_three_js();

// The page's JSON document: {title, condition, fps, frames, figures: [{label, character, file,
// bodies, parent, side, frames, pos[, rot, geometry]}]} with pos [frames * bodies * 3] rounded to
// 0.1 mm and frames the longest figure's (a shorter one holds its last pose); a figure with
// geometry adds rot [frames * bodies * 4] (w, x, y, z, rounded to 1e-4) and its geoms and
// meshes (vertices quantised to 16 bits over each mesh's box, base64; docs/viewer.md). Throws
// std::invalid_argument for no figures, figures at different fps, or a figure without frames.
std::string viewer_page_json(const ViewerPage& page);
// The whole HTML text.
std::string render_viewer_page(const ViewerPage& page);
// Writes render_viewer_page() to `path` (throws std::runtime_error naming the path).
void write_viewer_page(const std::string& path, const ViewerPage& page);

// "&", "<", ">", '"' and "'" as HTML entities.
std::string html_escape(const std::string& text);

}  // namespace mf::viz
