// moreflow view in a real browser: headless Chromium opens the page (two launches: the DOM after
// 3 s of virtual time, and a screenshot), the frame counter advances while playing, and the
// screenshot is not blank (several colours; blue and red pixels: the left and right bones).
// A second page shows two robots as themselves (WebGL through SwiftShader): each panel's
// difference from the same view with the robots hidden is a robot-coloured silhouette of the
// robot's shape, where the robot stands. Skips with a message when no chromium (or, for the
// robot page, no three.js) is installed. Chromium runs as an external program, so the stick
// page's test also runs under MF_SANITIZED=1; the robot page's (three launches, about 30 s of
// wall time on the shared machine) runs in the Release build only, to keep CI's time, while
// the image comparison it relies on gets its own synthetic test everywhere. The PNG decoder
// gets its own check first.
#include <doctest/doctest.h>

#include <zlib.h>

#include <algorithm>
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <string>
#include <vector>

#include "viz/headless_chromium.h"
#include "viz/png_read.h"
#include "viz/viewer_page.h"
#include "viz_test_util.h"

using namespace mf;
using namespace mf::viz;
using mf::viz::test::ScratchDir;

namespace {

void put32(std::vector<uint8_t>& v, uint32_t x) {
  for (int s = 24; s >= 0; s -= 8) v.push_back(static_cast<uint8_t>(x >> s));
}
void chunk(std::vector<uint8_t>& png, const char* type, const std::vector<uint8_t>& data) {
  put32(png, static_cast<uint32_t>(data.size()));
  std::vector<uint8_t> td(type, type + 4);
  td.insert(td.end(), data.begin(), data.end());
  png.insert(png.end(), td.begin(), td.end());
  put32(png, static_cast<uint32_t>(crc32(0, td.data(), static_cast<uInt>(td.size()))));
}

}  // namespace

TEST_CASE("viewer: PNG decoder undoes every scanline filter") {
  // A 5 x 5 RGB image, one row per filter type (0 none, 1 sub, 2 up, 3 average, 4 Paeth),
  // filtered here by the PNG spec's formulas, compressed with zlib, decoded back.
  const int w = 5, h = 5, bpp = 3;
  std::vector<uint8_t> pix(w * h * bpp);
  for (size_t i = 0; i < pix.size(); ++i) pix[i] = static_cast<uint8_t>((i * 37 + (i / 15) * 11) % 251);
  std::vector<uint8_t> raw;
  for (int y = 0; y < h; ++y) {
    raw.push_back(static_cast<uint8_t>(y));
    for (int i = 0; i < w * bpp; ++i) {
      const int x = pix[y * w * bpp + i];
      const int a = i >= bpp ? pix[y * w * bpp + i - bpp] : 0, b = y ? pix[(y - 1) * w * bpp + i] : 0;
      const int c = (y && i >= bpp) ? pix[(y - 1) * w * bpp + i - bpp] : 0;
      const int p = a + b - c, pa = std::abs(p - a), pb = std::abs(p - b), pc = std::abs(p - c);
      const int paeth = pa <= pb && pa <= pc ? a : pb <= pc ? b : c;
      const int pred[5] = {0, a, b, (a + b) / 2, paeth};
      raw.push_back(static_cast<uint8_t>(x - pred[y]));
    }
  }
  uLongf zlen = compressBound(static_cast<uLong>(raw.size()));
  std::vector<uint8_t> z(zlen);
  REQUIRE(compress(z.data(), &zlen, raw.data(), static_cast<uLong>(raw.size())) == Z_OK);
  z.resize(zlen);
  std::vector<uint8_t> png = {0x89, 'P', 'N', 'G', '\r', '\n', 0x1a, '\n'};
  std::vector<uint8_t> ihdr;
  put32(ihdr, w);
  put32(ihdr, h);
  ihdr.insert(ihdr.end(), {8, 2, 0, 0, 0});
  chunk(png, "IHDR", ihdr);
  chunk(png, "IDAT", z);
  chunk(png, "IEND", {});
  const RgbaImage img = decode_png(png, "test.png");
  REQUIRE(img.width == w);
  REQUIRE(img.height == h);
  for (int y = 0; y < h; ++y)
    for (int x = 0; x < w; ++x)
      for (int k = 0; k < 3; ++k) CHECK(img.pixel(x, y)[k] == pix[(y * w + x) * bpp + k]);
  CHECK(image_stats(img).distinct_colours > 1);
  std::vector<uint8_t> cut(png.begin(), png.end() - 12);
  CHECK_THROWS_WITH_AS(decode_png(cut, "cut.png"), doctest::Contains("cut.png: truncated"), std::runtime_error);
  CHECK_THROWS_WITH_AS(decode_png({1, 2, 3}, "x.png"), doctest::Contains("x.png: not a PNG"), std::runtime_error);
}

TEST_CASE("viewer: headless chromium plays the page and draws the figures") {
  const std::string browser = find_chromium();
  if (browser.empty()) {
    MESSAGE("skipped: no chromium on PATH (Debian package 'chromium'; or set MF_CHROMIUM)");
    return;
  }
  ScratchDir dir("browser");
  const kin::LoadedCharacter hl = kin::load_character_by_name("human");
  const kin::LoadedCharacter rl = kin::load_character_by_name("small-humanoid");
  // 5 s clips: 3 s of virtual playing time stay inside the clip (no wrap to frame 0).
  ViewerPage page;
  page.title = "browser test";
  page.condition = "root-vel";
  page.figures.push_back(sample_stick_figure(*hl.character, test::human_walk(test::human(hl), 5.0), "source"));
  page.figures.push_back(sample_stick_figure(*rl.character, test::robot_motion(*rl.character, 150, 30.0), "target"));
  const std::string html = dir.file("page.html");
  write_viewer_page(html, page);
  // The counter as written, before any script ran.
  CHECK(element_text_by_id(render_viewer_page(page), "frame") == "0");

  ChromiumOptions o;
  o.timeout_s = 60;
  o.virtual_time_ms = 3000;
  const ViewerCheck c = check_viewer_page(browser, html, dir.file("shot.png"), o);
  MESSAGE("frame after 3 s playing " << c.played_frame << "; screenshot "
                          << 100 * c.screenshot.non_background << " % non-background, " << c.screenshot.distinct_colours
                          << " colours, " << c.screenshot.blue_pixels << " blue / " << c.screenshot.red_pixels << " red pixels");
  CHECK(c.played_frame > 0);      // the clock ran: the counter moved off its initial 0
  CHECK(c.played_frame < page.figures[0].frames);
  CHECK(c.screenshot.non_background > 0.01);
  CHECK(c.screenshot.distinct_colours >= 8);
  CHECK(c.screenshot.blue_pixels > 30);
  CHECK(c.screenshot.red_pixels > 30);
}

TEST_CASE("viewer: image difference finds a shape drawn on one of two images") {
  RgbaImage a, b;
  a.width = b.width = 40;
  a.height = b.height = 30;
  a.rgba.assign(40 * 30 * 4, 250);
  b.rgba = a.rgba;
  // A 6 x 12 dark rectangle at x 20..25, y 5..16 on `a`, and one pixel changed by only 30 (under the threshold).
  for (int y = 5; y <= 16; ++y)
    for (int x = 20; x <= 25; ++x)
      for (int k = 0; k < 3; ++k) a.rgba[(y * 40 + x) * 4 + k] = 90;
  a.rgba[0] = 220;
  const ImageDifference whole = image_difference(a, b, 0, 0, 40, 30);
  CHECK(whole.pixels == 72);
  CHECK(whole.share == doctest::Approx(72.0 / 1200));
  CHECK(whole.left == 20);
  CHECK(whole.right == 25);
  CHECK(whole.top == 5);
  CHECK(whole.bottom == 16);
  CHECK(whole.width() == 6);
  CHECK(whole.height() == 12);
  CHECK(whole.mean_rgb[0] == doctest::Approx(90));
  const ImageDifference left = image_difference(a, b, 0, 0, 20, 30);  // the box ends before the shape
  CHECK(left.pixels == 0);
  CHECK(left.width() == 0);
  CHECK(image_difference(a, b, 22, 0, 40, 30).left == 22);
  RgbaImage c = b;
  c.width = 20;
  CHECK_THROWS_WITH_AS(image_difference(a, c, 0, 0, 10, 10), doctest::Contains("sizes differ"), std::invalid_argument);
  CHECK_THROWS_WITH_AS(image_difference(a, b, 10, 10, 10, 20), doctest::Contains("empty box"), std::invalid_argument);
  CHECK(panel_renders("<div class=\"panel\" data-render=\"sticks\"><canvas></canvas></div><div data-render=\"x\"></div>"
                      "<div class=\"panel\" data-render=\"webgl\">") == std::vector<std::string>{"sticks", "webgl"});
}

TEST_CASE("viewer: headless chromium draws the robots as themselves") {
  if (const char* v = std::getenv("MF_SANITIZED"); v && *v && std::string(v) != "0") {
    MESSAGE("skipped under MF_SANITIZED: three browser launches, run in the Release build (CI time)");
    return;
  }
  const std::string browser = find_chromium();
  if (browser.empty()) {
    MESSAGE("skipped: no chromium on PATH (Debian package 'chromium'; or set MF_CHROMIUM)");
    return;
  }
  if (!std::filesystem::is_regular_file(three_js_path())) {
    MESSAGE("skipped: no three.js at " << three_js_path() << " (Debian package 'libjs-three'; or set MF_THREE_JS)");
    return;
  }
  ScratchDir dir("browser_robots");
  const kin::LoadedCharacter hl = kin::load_character_by_name("small-humanoid");
  const kin::LoadedCharacter ql = kin::load_character_by_name("quadruped-arm");
  ViewerPage page;
  page.title = "robots";
  page.condition = "root-vel";
  page.figures.push_back(sample_stick_figure(*hl.character, test::robot_motion(*hl.character, 60, 30.0, 0.3), "source"));
  // The quadruped walks in its rest pose (its arm swinging about would stand taller than its body).
  kin::Motion rest;
  rest.fps = 30.0;
  for (int t = 0; t < 60; ++t) {
    rest.frames.push_back(ql.character->rest_pose());
    rest.frames.back().root_position.x() += 0.3 * t / 30.0;
  }
  page.figures.push_back(sample_stick_figure(*ql.character, rest, "target"));
  REQUIRE(attach_robot_geometry(page.figures[0], *hl.character));
  REQUIRE(attach_robot_geometry(page.figures[1], *ql.character));
  page.three_js = read_three_js();
  const std::string html = dir.file("robots.html");
  write_viewer_page(html, page);

  ChromiumOptions o;
  o.timeout_s = 60;
  o.virtual_time_ms = 500;  // the clock only has to move; the screenshots are paused
  const ViewerCheck c = check_viewer_page(browser, html, dir.file("robots.png"), o);
  REQUIRE(c.panel_render.size() == 2);
  CHECK(c.panel_render[0] == "webgl");
  CHECK(c.panel_render[1] == "webgl");
  CHECK(c.played_frame > 0);
  REQUIRE(c.silhouette.size() == 2);
  const RgbaImage img = read_png(c.screenshot_path), empty = read_png(c.empty_screenshot_path);
  const std::string what[2] = {"small-humanoid", "quadruped-arm"};
  // MF_VIEWER_TEST_OUT=DIR keeps the page and both screenshots there, to look at.
  if (const char* keep = std::getenv("MF_VIEWER_TEST_OUT"); keep && *keep) {
    for (const std::string& f : {html, c.screenshot_path, c.empty_screenshot_path})
      std::filesystem::copy_file(f, std::filesystem::path(keep) / std::filesystem::path(f).filename(),
                                 std::filesystem::copy_options::overwrite_existing);
  }
  for (int i = 0; i < 2; ++i) {
    const ImageDifference& d = c.silhouette[i];
    const int x0 = i * img.width / 2, x1 = (i + 1) * img.width / 2;
    MESSAGE(what[i] << ": silhouette " << 100 * d.share << " % of the panel, " << d.width() << " x " << d.height()
                    << " px at x " << d.left - x0 << ".." << d.right - x0 << ", y " << d.top << ".." << d.bottom
                    << ", mean colour " << d.mean_rgb[0] << " " << d.mean_rgb[1] << " " << d.mean_rgb[2]);
    CHECK(d.share > 0.01);  // a robot, not a few stray pixels (measured: 1.9 % and 2.6 %)
    // It stands in the middle of its panel (the camera looks at the root).
    const double centre = 0.5 * (d.left + d.right) - x0;
    CHECK(centre > 0.3 * (x1 - x0));
    CHECK(centre < 0.7 * (x1 - x0));
    // Where it stands, robot-coloured pixels fill a good part of its box (a stick figure would
    // not): pixels that differ from the empty view and have the colour of the robot's geoms,
    // shaded (grey for the humanoid, dark grey and ochre for the quadruped), not the blue/red
    // of bones.
    long robot_coloured = 0;
    for (int y = d.top; y <= d.bottom; ++y)
      for (int x = d.left; x <= d.right; ++x) {
        const uint8_t *p = img.pixel(x, y), *q = empty.pixel(x, y);
        if (std::abs(p[0] - q[0]) + std::abs(p[1] - q[1]) + std::abs(p[2] - q[2]) <= 60) continue;  // the empty scene
        const int mx = std::max({p[0], p[1], p[2]}), mn = std::min({p[0], p[1], p[2]});
        const bool grey = mx - mn < 40, ochre = p[0] > p[2] + 50 && p[1] > p[2] + 30;
        if (grey || ochre) ++robot_coloured;
      }
    const double fill = static_cast<double>(robot_coloured) / (static_cast<double>(d.width()) * d.height());
    MESSAGE(what[i] << ": robot-coloured pixels fill " << 100 * fill << " % of its box");
    CHECK(fill > 0.15);  // measured: 25 % and 26 %
  }
  // The shapes: the humanoid stands taller than it is wide, the quadruped wider than tall.
  CHECK(c.silhouette[0].height() > 1.5 * c.silhouette[0].width());
  CHECK(c.silhouette[1].width() > 1.1 * c.silhouette[1].height());
}
