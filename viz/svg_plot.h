// Line charts as SVG (written with pugixml, so every name is escaped and the file is XML): a
// title, a frame with "nice" ticks and grid lines on both axes (1-2-5 steps, or decades on a
// log y axis), axis labels, one polyline per series and a legend beside the plot.
//
// The file is meant to be read back too (tests, scripts): the plot area is
// <g class="plot-area" data-left data-top data-width data-height data-x-min data-x-max
// data-y-min data-y-max data-y-scale="linear|log">, and each series is
// <polyline class="series" data-column="NAME" points="x,y ..."> with one point per finite
// value (and, on a log axis, per positive value), in pixels, y growing downwards.
#pragma once
#include <string>
#include <vector>

namespace mf::viz {

struct PlotSeries {
  std::string name;
  std::vector<double> x, y;  // [n] each; non-finite points are left out
};

struct PlotOptions {
  std::string title;
  std::string x_label = "step";
  std::string y_label;
  bool log_y = false;  // every plotted y must then be > 0 (non-positive ones are left out)
  int width = 760, height = 420;
};

struct PlotAxis {
  double lo = 0, hi = 1;      // the drawn range (data range widened to whole ticks)
  bool log = false;
  std::vector<double> ticks;  // lo <= tick <= hi
};

// Data range [lo, hi] -> ticks every 1, 2 or 5 x 10^k, about `target_ticks` of them, and the
// range widened to the ticks around it. An empty range (lo == hi) is widened by 10 % of |lo| (or 1).
PlotAxis linear_axis(double lo, double hi, int target_ticks = 6);
// 0 < lo <= hi -> whole decades around them, ticks at each decade (plus 2 and 5 within a
// range of at most two decades). Throws std::invalid_argument for lo <= 0.
PlotAxis log_axis(double lo, double hi);

// Throws std::invalid_argument when no series has a point to draw, or x and y differ in size.
std::string render_svg_plot(const std::vector<PlotSeries>& series, const PlotOptions& options);

// Tick labels: as short as the step allows ("0.25", "1500", "1e-05").
std::string format_tick(double value, double step);

}  // namespace mf::viz
