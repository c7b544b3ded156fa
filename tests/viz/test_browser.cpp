// moreflow view in a real browser: headless Chromium opens the page (two launches: the DOM after
// 3 s of virtual time, and a screenshot), the frame counter advances while playing, and the
// screenshot is not blank (several colours; blue and red pixels: the left and right bones).
// Skips with a message when no chromium is installed. Chromium runs as an external program, so
// the test also runs under MF_SANITIZED=1. The PNG decoder gets its own check first.
#include <doctest/doctest.h>

#include <zlib.h>

#include <cstdio>
#include <cstdlib>
#include <string>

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
