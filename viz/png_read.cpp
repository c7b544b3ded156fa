// PNG decoding for screenshot checks (png_read.h).
#include "viz/png_read.h"

#include <zlib.h>

#include <algorithm>
#include <cstdlib>
#include <fstream>
#include <iterator>
#include <stdexcept>
#include <unordered_map>

namespace mf::viz {

namespace {

uint32_t be32(const uint8_t* p) { return (uint32_t(p[0]) << 24) | (uint32_t(p[1]) << 16) | (uint32_t(p[2]) << 8) | p[3]; }

// Paeth predictor (PNG spec 9.4): the neighbour (left a, up b, up-left c) closest to a + b - c.
uint8_t paeth(int a, int b, int c) {
  const int p = a + b - c, pa = std::abs(p - a), pb = std::abs(p - b), pc = std::abs(p - c);
  return static_cast<uint8_t>(pa <= pb && pa <= pc ? a : pb <= pc ? b : c);
}

}  // namespace

RgbaImage decode_png(const std::vector<uint8_t>& bytes, const std::string& label) {
  static const uint8_t kSig[8] = {0x89, 'P', 'N', 'G', '\r', '\n', 0x1a, '\n'};
  const auto fail = [&](const std::string& what) { return std::runtime_error(label + ": " + what); };
  if (bytes.size() < 8 || !std::equal(kSig, kSig + 8, bytes.begin())) throw fail("not a PNG file (bad signature)");
  int width = 0, height = 0, depth = 0, colour = -1, interlace = 0;
  std::vector<uint8_t> idat, palette;
  size_t at = 8;
  bool ended = false;
  while (at + 12 <= bytes.size()) {
    const uint32_t len = be32(&bytes[at]);
    const std::string type(reinterpret_cast<const char*>(&bytes[at + 4]), 4);
    if (at + 12 + static_cast<size_t>(len) > bytes.size()) throw fail("chunk '" + type + "' runs past the end of the file");
    const uint8_t* data = &bytes[at + 8];
    if (type == "IHDR") {
      if (len < 13) throw fail("short IHDR chunk");
      width = static_cast<int>(be32(data));
      height = static_cast<int>(be32(data + 4));
      depth = data[8];
      colour = data[9];
      interlace = data[12];
    } else if (type == "PLTE") {
      palette.assign(data, data + len);
    } else if (type == "IDAT") {
      idat.insert(idat.end(), data, data + len);
    } else if (type == "IEND") {
      ended = true;
      break;
    }
    at += 12 + len;
  }
  if (!ended) throw fail("truncated (no IEND chunk)");
  if (width <= 0 || height <= 0) throw fail("missing or empty IHDR");
  if (depth != 8) throw fail("bit depth " + std::to_string(depth) + " not supported (8 only)");
  if (interlace != 0) throw fail("interlaced PNG not supported");
  int channels = 0;
  switch (colour) {
    case 0: channels = 1; break;  // grey
    case 2: channels = 3; break;  // RGB
    case 3: channels = 1; break;  // palette index
    case 4: channels = 2; break;  // grey + alpha
    case 6: channels = 4; break;  // RGBA
    default: throw fail("colour type " + std::to_string(colour) + " not supported");
  }
  const size_t stride = static_cast<size_t>(width) * channels;
  std::vector<uint8_t> raw((stride + 1) * height);
  uLongf raw_len = static_cast<uLongf>(raw.size());
  const int zr = uncompress(raw.data(), &raw_len, idat.data(), static_cast<uLong>(idat.size()));
  if (zr != Z_OK || raw_len != raw.size())
    throw fail("corrupt image data (zlib " + std::to_string(zr) + ", " + std::to_string(raw_len) + " of " +
               std::to_string(raw.size()) + " bytes)");
  // Undo the per-scanline filters (PNG spec 9.2): bpp = bytes per pixel for the left neighbour.
  std::vector<uint8_t> pix(stride * height);
  const size_t bpp = channels;
  for (int y = 0; y < height; ++y) {
    const uint8_t filter = raw[y * (stride + 1)];
    const uint8_t* in = &raw[y * (stride + 1) + 1];
    uint8_t* out = &pix[y * stride];
    const uint8_t* up = y > 0 ? &pix[(y - 1) * stride] : nullptr;
    for (size_t i = 0; i < stride; ++i) {
      const int a = i >= bpp ? out[i - bpp] : 0, b = up ? up[i] : 0, c = (up && i >= bpp) ? up[i - bpp] : 0;
      int pred = 0;
      switch (filter) {
        case 0: pred = 0; break;
        case 1: pred = a; break;
        case 2: pred = b; break;
        case 3: pred = (a + b) / 2; break;
        case 4: pred = paeth(a, b, c); break;
        default: throw fail("row " + std::to_string(y) + ": unknown filter " + std::to_string(filter));
      }
      out[i] = static_cast<uint8_t>(in[i] + pred);
    }
  }
  RgbaImage img;
  img.width = width;
  img.height = height;
  img.rgba.resize(static_cast<size_t>(width) * height * 4);
  for (size_t p = 0; p < static_cast<size_t>(width) * height; ++p) {
    const uint8_t* s = &pix[p * channels];
    uint8_t* d = &img.rgba[p * 4];
    switch (colour) {
      case 0: d[0] = d[1] = d[2] = s[0], d[3] = 255; break;
      case 4: d[0] = d[1] = d[2] = s[0], d[3] = s[1]; break;
      case 2: d[0] = s[0], d[1] = s[1], d[2] = s[2], d[3] = 255; break;
      case 6: std::copy(s, s + 4, d); break;
      case 3:
        if (3u * s[0] + 2 >= palette.size()) throw fail("palette index " + std::to_string(s[0]) + " out of range");
        d[0] = palette[3 * s[0]], d[1] = palette[3 * s[0] + 1], d[2] = palette[3 * s[0] + 2], d[3] = 255;
        break;
    }
  }
  return img;
}

RgbaImage read_png(const std::string& path) {
  std::ifstream f(path, std::ios::binary);
  if (!f) throw std::runtime_error(path + ": cannot open");
  std::vector<uint8_t> bytes((std::istreambuf_iterator<char>(f)), std::istreambuf_iterator<char>());
  return decode_png(bytes, path);
}

ImageStats image_stats(const RgbaImage& img) {
  ImageStats st;
  std::unordered_map<uint32_t, long> counts, coarse;
  const size_t n = static_cast<size_t>(img.width) * img.height;
  for (size_t p = 0; p < n; ++p) {
    const uint8_t* d = &img.rgba[p * 4];
    ++counts[(uint32_t(d[0]) << 16) | (uint32_t(d[1]) << 8) | d[2]];
    ++coarse[(uint32_t(d[0] >> 4) << 8) | (uint32_t(d[1] >> 4) << 4) | (d[2] >> 4)];
    if (d[2] > d[0] + 60) ++st.blue_pixels;
    if (d[0] > d[2] + 60) ++st.red_pixels;
  }
  long best = 0;
  for (const auto& [c, k] : counts)
    if (k > best || (k == best && c < st.background)) best = k, st.background = c;
  st.non_background = n ? 1.0 - static_cast<double>(best) / n : 0;
  st.distinct_colours = static_cast<int>(coarse.size());
  return st;
}

ImageDifference image_difference(const RgbaImage& a, const RgbaImage& b, int x0, int y0, int x1, int y1, int threshold) {
  if (a.width != b.width || a.height != b.height)
    throw std::invalid_argument("image_difference: sizes differ (" + std::to_string(a.width) + "x" + std::to_string(a.height) +
                                " and " + std::to_string(b.width) + "x" + std::to_string(b.height) + ")");
  x0 = std::max(0, x0), y0 = std::max(0, y0), x1 = std::min(a.width, x1), y1 = std::min(a.height, y1);
  if (x1 <= x0 || y1 <= y0) throw std::invalid_argument("image_difference: empty box");
  ImageDifference d;
  double sum[3] = {0, 0, 0};
  for (int y = y0; y < y1; ++y)
    for (int x = x0; x < x1; ++x) {
      const uint8_t *p = a.pixel(x, y), *q = b.pixel(x, y);
      if (std::abs(p[0] - q[0]) + std::abs(p[1] - q[1]) + std::abs(p[2] - q[2]) <= threshold) continue;
      if (d.pixels == 0) d.left = d.right = x, d.top = d.bottom = y;
      d.left = std::min(d.left, x), d.right = std::max(d.right, x), d.top = std::min(d.top, y), d.bottom = std::max(d.bottom, y);
      for (int k = 0; k < 3; ++k) sum[k] += p[k];
      ++d.pixels;
    }
  d.share = static_cast<double>(d.pixels) / (static_cast<double>(x1 - x0) * (y1 - y0));
  for (int k = 0; k < 3; ++k) d.mean_rgb[k] = d.pixels ? sum[k] / d.pixels : 0;
  return d;
}

}  // namespace mf::viz
