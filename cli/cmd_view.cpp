// `moreflow view --source FILE --target FILE --character SPEC --out page.html`: one
// self-contained HTML page that plays the source motion and its retargeted result side by side
// as 3-D stick figures (viz/viewer_page.h; the page itself: viz/viewer.html, docs/viewer.md).
// The source character defaults to the built-in one the file implies (a .bvh: human; a qpos
// .csv: the robot whose columns it has); the target is resampled to the source's frame rate so
// both play on one clock. --check opens the written page in headless Chromium and reports
// whether it plays and draws.
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <iostream>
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

void add_view(CLI::App& app) {
  auto* cmd = app.add_subcommand("view", "Write an HTML page that plays a source motion and its retargeted result side by side");
  static std::string source, target, character, source_character, condition, title, out;
  static std::vector<std::string> roots;
  static double fps = 0;
  static bool check = false;
  cmd->add_option("--source", source, "source motion: .bvh (skeleton characters) or qpos .csv (MJCF characters)")->required();
  cmd->add_option("--target", target, "retargeted motion, for --character")->required();
  cmd->add_option("--character", character, "the target's character: spec (.json) or built-in name")->required();
  cmd->add_option("--source-character", source_character,
                  "the source's character (default: human for a .bvh, the built-in robot with matching columns for a .csv)");
  cmd->add_option("--condition", condition, "condition the target was retargeted with (shown on the page)")->default_str("not given");
  cmd->add_option("--title", title, "page title (default: '<source file>: <source character> -> <target character>')");
  cmd->add_option("--fps", fps, "play both at this rate (resampled; 0: the source's own rate)")->default_val(0.0);
  cmd->add_option("--models-root", roots, "folder to resolve specs' model paths against (repeatable; t1, spot)");
  cmd->add_option("-o,--out", out, "the HTML page to write")->required();
  cmd->add_flag("--check", check, "open the written page in headless Chromium: it must play and draw (two browser launches)");
  cmd->callback([] {
    const kin::SpecSearchPaths search = kin::search_paths_with_env(std::vector<fs::path>(roots.begin(), roots.end()));
    const std::string src_name = source_character.empty() ? viz::infer_motion_character(source, search) : source_character;
    const kin::LoadedCharacter src = kin::load_character_by_name(src_name, search);
    const kin::LoadedCharacter tgt = kin::load_character_by_name(character, search);
    kin::Motion sm = viz::read_view_motion(src, source);
    kin::Motion tm = viz::read_view_motion(tgt, target);
    if (fps < 0) throw std::runtime_error("--fps must be positive or 0");
    const double rate = fps > 0 ? fps : sm.fps;
    if (std::fabs(sm.fps - rate) > 1e-6 * rate) sm = kin::resample_motion(*src.character, sm, rate);
    if (std::fabs(tm.fps - rate) > 1e-6 * rate) tm = kin::resample_motion(*tgt.character, tm, rate);

    viz::ViewerPage page;
    page.condition = condition.empty() ? "not given" : condition;
    page.title = !title.empty() ? title
                                : fs::path(source).filename().string() + ": " + src.character->name() + " \u2192 " +
                                      tgt.character->name();
    page.figures.push_back(viz::sample_stick_figure(*src.character, sm, "source", fs::path(source).filename().string()));
    page.figures.push_back(viz::sample_stick_figure(*tgt.character, tm, "target", fs::path(target).filename().string()));
    viz::write_viewer_page(out, page);
    std::printf("wrote %s (%.0f KB): source %s %d frames, target %s %d frames, %.4g fps, condition %s\n", out.c_str(),
                fs::file_size(out) / 1024.0, src.character->name().c_str(), page.figures[0].frames,
                tgt.character->name().c_str(), page.figures[1].frames, rate, page.condition.c_str());

    if (check) {
      const std::string browser = viz::find_chromium();
      if (browser.empty()) throw std::runtime_error("--check: no chromium on PATH (Debian package 'chromium'; or set MF_CHROMIUM)");
      const std::string png = (fs::path(out).replace_extension(".png")).string();
      const viz::ViewerCheck c = viz::check_viewer_page(browser, out, png);
      const bool ok = c.played_frame > 0 && c.screenshot.non_background > 0.01 && c.screenshot.distinct_colours >= 8 &&
                      c.screenshot.blue_pixels > 30 && c.screenshot.red_pixels > 30;
      std::printf("check: frame %ld after 3 s of autoplay (0 before); screenshot %s: %.1f %% non-background, %d colours, "
                  "%ld blue / %ld red pixels -> %s\n",
                  c.played_frame, png.c_str(), 100 * c.screenshot.non_background, c.screenshot.distinct_colours,
                  c.screenshot.blue_pixels, c.screenshot.red_pixels, ok ? "ok" : "FAILED");
      if (!ok) throw std::runtime_error("--check: the page did not play or draw as expected");
    }
  });
}

}  // namespace

MF_REGISTER_COMMAND(add_view);
