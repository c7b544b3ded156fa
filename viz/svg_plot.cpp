// SVG line charts (svg_plot.h).
#include "viz/svg_plot.h"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <limits>
#include <pugixml.hpp>
#include <sstream>
#include <stdexcept>

namespace mf::viz {

namespace {

// Colour-blind-safe palette (Okabe-Ito), then greys.
const char* const kPalette[] = {"#0072B2", "#D55E00", "#009E73", "#CC79A7", "#E69F00", "#56B4E9", "#000000", "#999999"};

std::string num(double v) {
  char buf[32];
  std::snprintf(buf, sizeof buf, "%.2f", v);
  return buf;
}
std::string exact(double v) {
  char buf[40];
  std::snprintf(buf, sizeof buf, "%.17g", v);
  return buf;
}

pugi::xml_node add(pugi::xml_node parent, const char* name, std::initializer_list<std::pair<const char*, std::string>> attrs) {
  pugi::xml_node n = parent.append_child(name);
  for (const auto& [k, v] : attrs) n.append_attribute(k) = v.c_str();
  return n;
}

pugi::xml_node add_text(pugi::xml_node parent, double x, double y, const std::string& text, const char* anchor,
                        const std::string& extra_transform = "", const char* cls = nullptr) {
  pugi::xml_node t = add(parent, "text", {{"x", num(x)}, {"y", num(y)}, {"text-anchor", anchor}});
  if (!extra_transform.empty()) t.append_attribute("transform") = extra_transform.c_str();
  if (cls) t.append_attribute("class") = cls;
  t.text().set(text.c_str());
  return t;
}

bool usable(double y, bool log) { return std::isfinite(y) && (!log || y > 0); }

}  // namespace

std::string format_tick(double value, double step) {
  char buf[48];
  if (value == 0) return "0";
  const double a = std::fabs(value);
  if (a >= 1e6 || a < 1e-4 || step < 1e-5) {
    std::snprintf(buf, sizeof buf, "%g", value);
  } else {
    const int decimals = std::max(0, static_cast<int>(-std::floor(std::log10(step) + 1e-9)));
    std::snprintf(buf, sizeof buf, "%.*f", decimals, value);
  }
  return buf;
}

PlotAxis linear_axis(double lo, double hi, int target_ticks) {
  if (!(lo <= hi) || !std::isfinite(lo) || !std::isfinite(hi)) throw std::invalid_argument("linear_axis: bad range");
  if (hi == lo) {
    const double pad = lo != 0 ? 0.1 * std::fabs(lo) : 1.0;
    lo -= pad;
    hi += pad;
  }
  const double raw = (hi - lo) / std::max(1, target_ticks);
  const double mag = std::pow(10.0, std::floor(std::log10(raw)));
  const double r = raw / mag;
  const double step = (r < 1.5 ? 1 : r < 3 ? 2 : r < 7 ? 5 : 10) * mag;
  // Ticks at whole multiples k * step; the range is widened to them (never narrower than the
  // data, whatever the rounding of k * step).
  const double k0 = std::floor(lo / step + 1e-9), k1 = std::ceil(hi / step - 1e-9);
  PlotAxis axis;
  axis.lo = std::min(k0 * step, lo);
  axis.hi = std::max(k1 * step, hi);
  for (double k = k0; k <= k1 + 0.5; k += 1) axis.ticks.push_back(k == 0 ? 0.0 : k * step);
  return axis;
}

PlotAxis log_axis(double lo, double hi) {
  if (!(lo > 0) || !(hi >= lo) || !std::isfinite(hi)) throw std::invalid_argument("log_axis: needs 0 < lo <= hi");
  int k0 = static_cast<int>(std::floor(std::log10(lo) + 1e-12));
  int k1 = static_cast<int>(std::ceil(std::log10(hi) - 1e-12));
  if (k1 <= k0) k1 = k0 + 1;
  PlotAxis axis;
  axis.log = true;
  axis.lo = std::pow(10.0, k0);
  axis.hi = std::pow(10.0, k1);
  for (int k = k0; k <= k1; ++k) {
    const double d = std::pow(10.0, k);
    axis.ticks.push_back(d);
    if (k1 - k0 <= 2 && k < k1) {
      axis.ticks.push_back(2 * d);
      axis.ticks.push_back(5 * d);
    }
  }
  return axis;
}

std::string render_svg_plot(const std::vector<PlotSeries>& series, const PlotOptions& o) {
  // Data ranges over the points that will be drawn.
  double xmin = std::numeric_limits<double>::infinity(), xmax = -xmin, ymin = xmin, ymax = -xmin;
  size_t drawn = 0;
  for (const PlotSeries& s : series) {
    if (s.x.size() != s.y.size()) throw std::invalid_argument("render_svg_plot: series '" + s.name + "' has x and y of different sizes");
    for (size_t i = 0; i < s.x.size(); ++i) {
      if (!std::isfinite(s.x[i]) || !usable(s.y[i], o.log_y)) continue;
      xmin = std::min(xmin, s.x[i]), xmax = std::max(xmax, s.x[i]);
      ymin = std::min(ymin, s.y[i]), ymax = std::max(ymax, s.y[i]);
      ++drawn;
    }
  }
  if (drawn == 0) throw std::invalid_argument("render_svg_plot: '" + o.title + "' has no finite" +
                                              (o.log_y ? " positive" : "") + " values to draw");
  const PlotAxis xa = linear_axis(xmin, xmax, 8);
  const PlotAxis ya = o.log_y ? log_axis(ymin, ymax) : linear_axis(ymin, ymax, 6);

  // Layout (pixels): plot area inside margins, legend column on the right.
  const double left = 78, right = 170, top = 42, bottom = 56;
  const double W = o.width, H = o.height, pw = W - left - right, ph = H - top - bottom;
  const auto ty = [&](double y) { return ya.log ? std::log10(y) : y; };
  const auto px = [&](double x) { return left + (x - xa.lo) / (xa.hi - xa.lo) * pw; };
  const auto py = [&](double y) { return top + ph - (ty(y) - ty(ya.lo)) / (ty(ya.hi) - ty(ya.lo)) * ph; };

  pugi::xml_document doc;
  pugi::xml_node svg = add(doc, "svg", {{"xmlns", "http://www.w3.org/2000/svg"}, {"width", std::to_string(o.width)},
                                        {"height", std::to_string(o.height)},
                                        {"viewBox", "0 0 " + std::to_string(o.width) + " " + std::to_string(o.height)},
                                        {"font-family", "sans-serif"}, {"font-size", "12"}});
  add(svg, "rect", {{"width", "100%"}, {"height", "100%"}, {"fill", "#ffffff"}});
  add_text(svg, left + pw / 2, 24, o.title, "middle", "", "title").append_attribute("font-size") = "15";

  pugi::xml_node area = add(svg, "g", {{"class", "plot-area"}, {"data-left", num(left)}, {"data-top", num(top)},
                                       {"data-width", num(pw)}, {"data-height", num(ph)}, {"data-x-min", exact(xa.lo)},
                                       {"data-x-max", exact(xa.hi)}, {"data-y-min", exact(ya.lo)},
                                       {"data-y-max", exact(ya.hi)}, {"data-y-scale", ya.log ? "log" : "linear"}});
  // Grid and ticks.
  pugi::xml_node grid = add(area, "g", {{"class", "grid"}, {"stroke", "#e4e6ea"}, {"stroke-width", "1"}});
  pugi::xml_node xt = add(area, "g", {{"class", "x-ticks"}, {"fill", "#333"}});
  pugi::xml_node yt = add(area, "g", {{"class", "y-ticks"}, {"fill", "#333"}});
  const double xstep = xa.ticks.size() > 1 ? xa.ticks[1] - xa.ticks[0] : 1;
  for (double t : xa.ticks) {
    add(grid, "line", {{"x1", num(px(t))}, {"x2", num(px(t))}, {"y1", num(top)}, {"y2", num(top + ph)}});
    add_text(xt, px(t), top + ph + 17, format_tick(t, xstep), "middle");
  }
  const double ystep = ya.ticks.size() > 1 ? ya.ticks[1] - ya.ticks[0] : 1;
  for (double t : ya.ticks) {
    add(grid, "line", {{"x1", num(left)}, {"x2", num(left + pw)}, {"y1", num(py(t))}, {"y2", num(py(t))}});
    add_text(yt, left - 7, py(t) + 4, ya.log ? format_tick(t, t) : format_tick(t, ystep), "end");
  }
  add(area, "rect", {{"x", num(left)}, {"y", num(top)}, {"width", num(pw)}, {"height", num(ph)}, {"fill", "none"},
                     {"stroke", "#888"}});
  // Series.
  pugi::xml_node legend = add(svg, "g", {{"class", "legend"}});
  for (size_t k = 0; k < series.size(); ++k) {
    const PlotSeries& s = series[k];
    const std::string colour = kPalette[k % (sizeof kPalette / sizeof kPalette[0])];
    std::ostringstream pts;
    size_t n = 0, last = 0;
    for (size_t i = 0; i < s.x.size(); ++i) {
      if (!std::isfinite(s.x[i]) || !usable(s.y[i], o.log_y)) continue;
      pts << (n++ ? " " : "") << num(px(s.x[i])) << ',' << num(py(s.y[i]));
      last = i;
    }
    add(area, "polyline", {{"class", "series"}, {"data-column", s.name}, {"points", pts.str()}, {"fill", "none"},
                           {"stroke", colour}, {"stroke-width", "1.8"}, {"stroke-linejoin", "round"}});
    // A single point draws no line: mark it.
    if (n == 1) add(area, "circle", {{"cx", num(px(s.x[last]))}, {"cy", num(py(s.y[last]))}, {"r", "3"}, {"fill", colour}});
    const double ly = top + 10 + 20.0 * k;
    add(legend, "line", {{"x1", num(left + pw + 14)}, {"x2", num(left + pw + 38)}, {"y1", num(ly)}, {"y2", num(ly)},
                         {"stroke", colour}, {"stroke-width", "2.5"}});
    add_text(legend, left + pw + 44, ly + 4, s.name + (n ? "" : " (no values)"), "start");
  }
  // Axis labels.
  add_text(svg, left + pw / 2, H - 14, o.x_label, "middle", "", "x-label");
  if (!o.y_label.empty())
    add_text(svg, 18, top + ph / 2, o.y_label + (ya.log ? " (log)" : ""), "middle",
             "rotate(-90 18 " + num(top + ph / 2) + ")", "y-label");

  std::ostringstream out;
  doc.save(out, "  ", pugi::format_default, pugi::encoding_utf8);
  return out.str();
}

}  // namespace mf::viz
