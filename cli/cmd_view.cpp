// `moreflow view --source FILE --target FILE --character SPEC --out page.html`: one
// self-contained HTML page that plays the source motion and its retargeted result side by side
// (viz/viewer_page.h; the page itself: viz/viewer.html, docs/viewer.md): BVH characters as 3-D
// stick figures, MJCF robots as themselves (their geoms and meshes, three.js inlined from
// Debian's libjs-three; --sticks draws them as stick figures instead).
// The source character defaults to the built-in one the file implies (a .bvh: human; a qpos
// .csv: the robot whose columns it has); the target is resampled to the source's frame rate so
// both play on one clock. --check opens the written page in headless Chromium and reports
// whether it plays and draws.
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <iostream>
#include <memory>
#include <string>
#include <vector>

#include "cli/command_registry.h"
#include "kinematics/dataset/resample.h"
#include "kinematics/character/spec.h"
#include "viz/headless_chromium.h"
#include "viz/view_inputs.h"
#include "viz/viewer_page.h"

namespace {

using namespace mf;
namespace fs = std::filesystem;

struct ViewArgs {
  std::string source;
  std::string target;
  std::string character;
  std::string source_character;
  std::string condition;
  std::string title;
  std::string out;
  std::vector<std::string> roots;
  double fps = 0;
  int max_triangles = 40000;
  bool sticks = false;
  bool check = false;
};

void run_view(const ViewArgs& a) {
  const kin::SpecSearchPaths search = kin::search_paths_with_env(std::vector<fs::path>(a.roots.begin(), a.roots.end()));
  const std::string src_name = a.source_character.empty() ? viz::infer_motion_character(a.source, search) : a.source_character;
  const kin::LoadedCharacter src = kin::load_character_by_name(src_name, search);
  const kin::LoadedCharacter tgt = kin::load_character_by_name(a.character, search);
  kin::Motion sm = viz::read_view_motion(src, a.source);
  kin::Motion tm = viz::read_view_motion(tgt, a.target);
  if (a.fps < 0) throw std::runtime_error("--fps must be positive or 0");
  const double rate = a.fps > 0 ? a.fps : sm.fps;
  if (std::fabs(sm.fps - rate) > 1e-6 * rate) sm = kin::resample_motion(*src.character, sm, rate);
  if (std::fabs(tm.fps - rate) > 1e-6 * rate) tm = kin::resample_motion(*tgt.character, tm, rate);

  viz::ViewerPage page;
  page.condition = a.condition.empty() ? "not given" : a.condition;
  page.title = !a.title.empty() ? a.title
                              : fs::path(a.source).filename().string() + ": " + src.character->name() + " \u2192 " +
                                    tgt.character->name();
  page.figures.push_back(viz::sample_stick_figure(*src.character, sm, "source", fs::path(a.source).filename().string()));
  page.figures.push_back(viz::sample_stick_figure(*tgt.character, tm, "target", fs::path(a.target).filename().string()));
  if (a.max_triangles < 0) throw std::runtime_error("--max-triangles must be 0 (no limit) or positive");
  if (!a.sticks) {
    viz::RobotGeometryOptions go;
    go.max_triangles = a.max_triangles;
    viz::attach_robot_geometry(page.figures[0], *src.character, go);
    viz::attach_robot_geometry(page.figures[1], *tgt.character, go);
    if (viz::page_needs_three_js(page)) page.three_js = viz::read_three_js();
  }
  viz::write_viewer_page(a.out, page);
  std::printf("wrote %s (%.0f KB): source %s %d frames, target %s %d frames, %.4g fps, condition %s\n", a.out.c_str(),
              fs::file_size(a.out) / 1024.0, src.character->name().c_str(), page.figures[0].frames,
              tgt.character->name().c_str(), page.figures[1].frames, rate, page.condition.c_str());
  for (const viz::StickFigure& f : page.figures)
    if (f.geometry)
      std::printf("  %s %s: %zu geoms, %zu meshes, %d triangles (%d in the model)\n", f.label.c_str(), f.character.c_str(),
                  f.geometry->geoms.size(), f.geometry->meshes.size(), f.geometry->triangles(), f.geometry->source_triangles());
  if (!page.three_js.empty()) std::printf("  three.js inlined from %s (%.0f KB)\n", viz::three_js_path().c_str(), page.three_js.size() / 1024.0);

  if (a.check) {
    const std::string browser = viz::find_chromium();
    if (browser.empty()) throw std::runtime_error("--check: no chromium on PATH (Debian package 'chromium'; or set MF_CHROMIUM)");
    const std::string png = (fs::path(a.out).replace_extension(".png")).string();
    const viz::ViewerCheck c = viz::check_viewer_page(browser, a.out, png);
    // Stick panels need their blue and red bones; a robot panel must draw with WebGL and its
    // silhouette (the difference from the robot-less view) cover more than 1 % of the panel.
    bool sticks = false, ok = c.played_frame > 0 && c.screenshot.non_background > 0.01 && c.screenshot.distinct_colours >= 8;
    for (size_t i = 0; i < page.figures.size(); ++i) {
      const std::string render = i < c.panel_render.size() ? c.panel_render[i] : "missing";
      const bool robot = page.figures[i].geometry.has_value();
      std::printf("check: panel %zu (%s %s): %s", i + 1, page.figures[i].label.c_str(), page.figures[i].character.c_str(),
                  render.c_str());
      if (robot && render == "webgl" && i < c.silhouette.size()) {
        const viz::ImageDifference& d = c.silhouette[i];
        std::printf(", silhouette %.1f %% of the panel, %d x %d px\n", 100 * d.share, d.width(), d.height());
        ok = ok && d.share > 0.01;
      } else {
        std::printf("\n");
        ok = ok && !robot;  // a robot that fell back to sticks fails the check
        sticks = true;
      }
    }
    if (sticks) ok = ok && c.screenshot.blue_pixels > 30 && c.screenshot.red_pixels > 30;
    std::printf("check: frame %ld after 3 s of autoplay (0 before); screenshot %s%s%s: %.1f %% non-background, %d colours, "
                "%ld blue / %ld red pixels -> %s\n",
                c.played_frame, png.c_str(), c.empty_screenshot_path.empty() ? "" : " (robots hidden: ",
                c.empty_screenshot_path.empty() ? "" : (c.empty_screenshot_path + ")").c_str(), 100 * c.screenshot.non_background,
                c.screenshot.distinct_colours, c.screenshot.blue_pixels, c.screenshot.red_pixels, ok ? "ok" : "FAILED");
    if (!ok) throw std::runtime_error("--check: the page did not play or draw as expected");
  }
}

void add_view(CLI::App& app) {
  auto [cmd, a] = mf::cli::add_command<ViewArgs>(
      app, "view", "Write an HTML page that plays a source motion and its retargeted result side by side", run_view);
  cmd->add_option("--source", a->source, "source motion: .bvh (skeleton characters) or qpos .csv (MJCF characters)")->required();
  cmd->add_option("--target", a->target, "retargeted motion, for --character")->required();
  cmd->add_option("--character", a->character, "the target's character: spec (.json) or built-in name")->required();
  cmd->add_option("--source-character", a->source_character,
                  "the source's character (default: human for a .bvh, the built-in robot with matching columns for a .csv)");
  cmd->add_option("--condition", a->condition, "condition the target was retargeted with (shown on the page)")->default_str("not given");
  cmd->add_option("--title", a->title, "page title (default: '<source file>: <source character> -> <target character>')");
  cmd->add_option("--fps", a->fps, "play both at this rate (resampled; 0: the source's own rate)")->default_val(0.0);
  cmd->add_option("--models-root", a->roots, "folder to resolve specs' model paths against (repeatable; t1, spot)");
  cmd->add_option("-o,--out", a->out, "the HTML page to write")->required();
  cmd->add_flag("--sticks", a->sticks, "draw MJCF robots as stick figures too (no three.js, no WebGL)");
  cmd->add_option("--max-triangles", a->max_triangles,
                  "simplify the robots' meshes to about this many triangles in all (vertex clustering; 0: keep them all)")
      ->default_val(40000);
  cmd->add_flag("--check", a->check, "open the written page in headless Chromium: it must play and draw (two browser launches)");
}

}  // namespace

MF_REGISTER_COMMAND(add_view);
