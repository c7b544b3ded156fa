// Opening a page in headless Chromium (Debian package `chromium`) to check what a browser makes
// of it: the DOM after some virtual time (--dump-dom) and a screenshot. Used by the viewer's
// test and by `moreflow view --check`. Each call is one browser launch with its own throw-away
// profile folder (so parallel runs do not share a profile), --no-sandbox when running as root,
// no GPU but WebGL through SwiftShader, Chromium's CPU renderer (--use-angle=swiftshader
// --enable-unsafe-swiftshader: the robot panels draw with WebGL), and a wall-clock limit
// (coreutils `timeout`): Chromium starts slowly on a loaded machine. Not a browser driver:
// nothing is clicked or typed.
#pragma once
#include <string>
#include <vector>

#include "viz/png_read.h"

namespace mf::viz {

// $MF_CHROMIUM if set, else the first of chromium, chromium-browser, google-chrome,
// google-chrome-stable found on PATH; "" when there is none.
std::string find_chromium();

struct ChromiumOptions {
  int timeout_s = 60;          // wall clock per launch
  int virtual_time_ms = 3000;  // --virtual-time-budget: page time that passes before the dump/screenshot
  int width = 800, height = 600;
};

// file:///abs/path?query for a local file.
std::string file_url(const std::string& path, const std::string& query = "");

// The serialised DOM after the virtual time budget. Throws std::runtime_error with the
// command's exit status and the tail of its error output when it fails or times out.
std::string chromium_dump_dom(const std::string& browser, const std::string& url, const ChromiumOptions& options = {});
// Writes a PNG of the page after the virtual time budget (throws as above, or when no file appears).
void chromium_screenshot(const std::string& browser, const std::string& url, const std::string& png_path,
                         const ChromiumOptions& options = {});

// The text of the first element with id="ID" in serialised HTML (up to its next '<'); "" when absent.
std::string element_text_by_id(const std::string& html, const std::string& id);

// The data-render attribute of every panel (class="panel") in serialised HTML, in order:
// "sticks", "webgl" (a robot drawn as itself), or "sticks (no WebGL: why)".
std::vector<std::string> panel_renders(const std::string& html);

// The viewer page check. Launch 1: the frame counter (id="frame", 0 in the page as written) and
// how each panel draws, after options.virtual_time_ms of autoplay with the robots hidden
// (?robot=0&shadow=0: the WebGL panels are set up but draw only their ground, which keeps the
// launch short under a CPU renderer). Launch 2: a screenshot after
// the same time. When a panel draws a robot with WebGL, launch 2 is instead taken paused at the
// frame launch 1 reached without cast shadows (?autoplay=0&frame=N&shadow=0), and launch 3 takes
// the same view with the robots hidden (&robot=0, written as <screenshot>-empty.png): each
// panel's difference between the two (its share of the panel, the panels splitting the width
// evenly) is its robot's silhouette.
struct ViewerCheck {
  long played_frame = -1;
  std::vector<std::string> panel_render;  // [panels] as panel_renders()
  ImageStats screenshot;
  std::string screenshot_path;
  std::string empty_screenshot_path;      // "" when no panel draws with WebGL
  std::vector<ImageDifference> silhouette;  // [panels] when empty_screenshot_path is set
};
ViewerCheck check_viewer_page(const std::string& browser, const std::string& page_path, const std::string& screenshot_path,
                              const ChromiumOptions& options = {});

}  // namespace mf::viz
