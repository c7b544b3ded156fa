// A small PNG reader for checking screenshots (the viewer's headless-browser check): 8-bit
// greyscale, grey+alpha, RGB, RGBA and palette images, not interlaced — what Chromium writes.
// zlib inflates the IDAT stream; the five scanline filters (PNG spec section 9) are undone
// here. Not a general decoder: 16-bit, sub-byte depths and Adam7 are refused with a message.
#pragma once
#include <cstdint>
#include <string>
#include <vector>

namespace mf::viz {

struct RgbaImage {
  int width = 0, height = 0;
  std::vector<uint8_t> rgba;  // [height, width, 4] row-major
  const uint8_t* pixel(int x, int y) const { return rgba.data() + (static_cast<size_t>(y) * width + x) * 4; }
};

// Throws std::runtime_error("<path>: ...") for a missing file, a bad signature or CRC-less
// truncation, an unsupported format, or a corrupt zlib stream.
RgbaImage read_png(const std::string& path);
RgbaImage decode_png(const std::vector<uint8_t>& bytes, const std::string& label);

// What a screenshot shows, coarsely: the most common colour (the background), the share of
// other pixels, how many distinct colours (quantised to 4 bits per channel), and how many
// pixels are clearly blue (b > r + 60) and clearly red (r > b + 60) — the viewer's left and
// right bones.
struct ImageStats {
  uint32_t background = 0;         // 0xRRGGBB
  double non_background = 0;       // fraction of pixels
  int distinct_colours = 0;
  long blue_pixels = 0, red_pixels = 0;
};
ImageStats image_stats(const RgbaImage& image);

// Where two screenshots of one scene differ, inside the box [x0, x1) x [y0, y1): a pixel
// differs when |r - r'| + |g - g'| + |b - b'| > threshold. The viewer's check compares a robot
// panel with the same panel with the robot hidden (?robot=0): the difference is the robot's
// silhouette. Throws std::invalid_argument when the sizes differ or the box is empty.
struct ImageDifference {
  long pixels = 0;        // differing pixels
  double share = 0;       // pixels / box area
  int left = -1, top = -1, right = -1, bottom = -1;  // their bounding box, inclusive (-1: none)
  double mean_rgb[3] = {0, 0, 0};  // their mean colour in the first image
  int width() const { return pixels ? right - left + 1 : 0; }
  int height() const { return pixels ? bottom - top + 1 : 0; }
};
ImageDifference image_difference(const RgbaImage& a, const RgbaImage& b, int x0, int y0, int x1, int y1, int threshold = 60);

}  // namespace mf::viz
