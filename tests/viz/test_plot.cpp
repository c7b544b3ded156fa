// moreflow plot: log.csv reading, axes, and the SVG files read back with pugixml (one polyline
// point per log row, a y range that follows the data, log axes), and the errors for missing and
// malformed logs.
#include <doctest/doctest.h>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <fstream>
#include <pugixml.hpp>
#include <sstream>
#include <string>
#include <vector>

#include "viz/svg_plot.h"
#include "viz/training_log.h"
#include "viz/training_plots.h"
#include "viz_test_util.h"

using namespace mf::viz;
using mf::viz::test::ScratchDir;

namespace {

struct Pt {
  double x, y;
};

// The points of <polyline data-column="name"> in `svg_path` and the plot area's attributes.
struct ReadBack {
  std::vector<Pt> points;
  double left = 0, top = 0, width = 0, height = 0, ymin = 0, ymax = 0, xmin = 0, xmax = 0;
  std::string scale;
};

ReadBack read_series(const std::string& svg_path, const std::string& column) {
  pugi::xml_document doc;
  const pugi::xml_parse_result ok = doc.load_file(svg_path.c_str());
  REQUIRE_MESSAGE(ok, svg_path << ": not XML: " << ok.description());
  const pugi::xml_node area = doc.select_node("/svg/g[@class='plot-area']").node();
  REQUIRE(area);
  ReadBack r;
  r.left = area.attribute("data-left").as_double();
  r.top = area.attribute("data-top").as_double();
  r.width = area.attribute("data-width").as_double();
  r.height = area.attribute("data-height").as_double();
  r.xmin = area.attribute("data-x-min").as_double();
  r.xmax = area.attribute("data-x-max").as_double();
  r.ymin = area.attribute("data-y-min").as_double();
  r.ymax = area.attribute("data-y-max").as_double();
  r.scale = area.attribute("data-y-scale").as_string();
  const pugi::xml_node line = area.find_child_by_attribute("polyline", "data-column", column.c_str());
  REQUIRE_MESSAGE(line, svg_path << ": no polyline for column " << column);
  std::stringstream ss(line.attribute("points").as_string());
  for (std::string tok; ss >> tok;) {
    Pt p{};
    REQUIRE(std::sscanf(tok.c_str(), "%lf,%lf", &p.x, &p.y) == 2);
    r.points.push_back(p);
  }
  return r;
}

// A train-vq style log with `rows` rows: decaying losses with a deterministic wiggle.
std::string vq_log(int rows, std::vector<double>& loss) {
  std::ostringstream s;
  s << "step,lr,loss,recon,commit,position,perplexity,codes_used,grad_norm\n";
  loss.clear();
  for (int i = 0; i < rows; ++i) {
    const int step = 100 * (i + 1);
    const double l = 0.05 + 0.4 * std::exp(-i / 7.0) + 0.01 * std::sin(1.7 * i);
    loss.push_back(l);
    s << step << ',' << 2e-4 * std::min(1.0, (i + 1) / 5.0) << ',' << l << ',' << 0.7 * l << ',' << 0.01 + 0.001 * i << ','
      << 0.2 * l << ',' << 150 + 3 * i << ',' << 200 + (i * 7) % 31 << ',' << 0.3 + 0.05 * std::cos(i) << '\n';
  }
  return s.str();
}

void write_text(const std::string& path, const std::string& text) {
  std::ofstream f(path, std::ios::binary);
  f << text;
}

std::string error_of(const std::string& path) {
  try {
    read_training_log(path);
  } catch (const std::exception& e) {
    return e.what();
  }
  return "";
}

}  // namespace

TEST_CASE("plot: linear axis has 1-2-5 ticks around the data") {
  const double ranges[][2] = {{0, 1}, {0.13, 0.77}, {-3.2, 41}, {100, 6000}, {1e-5, 3e-5}, {5, 5}, {-2, -2}, {0, 0}};
  for (const auto& r : ranges) {
    const PlotAxis a = linear_axis(r[0], r[1]);
    CAPTURE(r[0]);
    CAPTURE(r[1]);
    REQUIRE(a.ticks.size() >= 2);
    CHECK(a.lo <= r[0]);
    CHECK(a.hi >= r[1]);
    CHECK(a.ticks.front() == doctest::Approx(a.lo));
    CHECK(a.ticks.back() == doctest::Approx(a.hi));
    const double step = a.ticks[1] - a.ticks[0];
    const double mant = step / std::pow(10.0, std::floor(std::log10(step) + 1e-9));
    CHECK((std::fabs(mant - 1) < 1e-6 || std::fabs(mant - 2) < 1e-6 || std::fabs(mant - 5) < 1e-6));
    CHECK(a.ticks.size() <= 13);
    // Not widened by more than a step on each side (beyond the empty-range padding).
    if (r[1] > r[0]) CHECK(a.hi - a.lo <= r[1] - r[0] + 2 * step + 1e-12);
  }
}

TEST_CASE("plot: log axis spans whole decades around the data") {
  const PlotAxis a = log_axis(0.037, 4.2);
  CHECK(a.log);
  CHECK(a.lo == doctest::Approx(0.01));
  CHECK(a.hi == doctest::Approx(10));
  CHECK(std::find_if(a.ticks.begin(), a.ticks.end(), [](double t) { return std::fabs(t - 0.1) < 1e-12; }) != a.ticks.end());
  const PlotAxis b = log_axis(2, 2);
  CHECK(b.lo == doctest::Approx(1));
  CHECK(b.hi == doctest::Approx(10));
  CHECK_THROWS_AS(log_axis(0, 1), std::invalid_argument);
}

TEST_CASE("plot: train-vq log gives one point per row and a y range that follows the data") {
  ScratchDir dir("plot_vq");
  std::vector<double> loss;
  const int rows = 37;
  write_text(dir.file("log.csv"), vq_log(rows, loss));
  const TrainingLog log = read_training_log(dir.file("log.csv"));
  REQUIRE(log.rows.size() == rows);
  const auto written = write_training_plots(log, dir.file("plots"));
  std::vector<std::string> stems;
  for (const auto& w : written) stems.push_back(std::filesystem::path(w.path).stem().string());
  CHECK(stems == std::vector<std::string>{"losses", "perplexity", "codes_used", "lr", "grad_norm"});
  REQUIRE(written[0].columns == std::vector<std::string>{"loss", "recon", "commit", "position"});

  const ReadBack r = read_series(dir.file("plots/losses.svg"), "loss");
  REQUIRE(r.points.size() == rows);
  CHECK(r.scale == "linear");
  const double lo = *std::min_element(loss.begin(), loss.end()), hi = *std::max_element(loss.begin(), loss.end());
  // The losses plot also holds commit (smaller than loss): its range covers every series.
  CHECK(r.ymin <= lo);
  CHECK(r.ymax >= hi);
  CHECK(r.ymax <= hi + 0.5 * (hi - r.ymin));
  CHECK(r.xmin <= 100);
  CHECK(r.xmax >= 100 * rows);
  // Pixels: inside the plot area, x increasing with the step, y the data's linear image.
  for (int i = 0; i < rows; ++i) {
    const double ex = r.left + (100.0 * (i + 1) - r.xmin) / (r.xmax - r.xmin) * r.width;
    const double ey = r.top + r.height - (loss[i] - r.ymin) / (r.ymax - r.ymin) * r.height;
    CHECK(std::fabs(r.points[i].x - ex) < 0.01);
    CHECK(std::fabs(r.points[i].y - ey) < 0.01);
    CHECK(r.points[i].y >= r.top - 1e-6);
    CHECK(r.points[i].y <= r.top + r.height + 1e-6);
  }
  // The largest loss is the highest point (smallest y on screen).
  const size_t imax = std::max_element(loss.begin(), loss.end()) - loss.begin();
  const auto top = std::min_element(r.points.begin(), r.points.end(), [](Pt a, Pt b) { return a.y < b.y; });
  CHECK(static_cast<size_t>(top - r.points.begin()) == imax);

  const ReadBack cu = read_series(dir.file("plots/codes_used.svg"), "codes_used");
  CHECK(cu.points.size() == rows);
  CHECK(cu.ymin <= 200);
  CHECK(cu.ymax >= 230);
}

TEST_CASE("plot: log y axis for the losses maps log10 linearly") {
  ScratchDir dir("plot_log");
  std::vector<double> loss;
  write_text(dir.file("log.csv"), vq_log(12, loss));
  TrainingPlotOptions o;
  o.log_losses = true;
  const auto written = write_training_plots(read_training_log(dir.file("log.csv")), dir.file("p"), o);
  CHECK(written[0].log_y);
  CHECK_FALSE(written[1].log_y);  // perplexity stays linear
  const ReadBack r = read_series(dir.file("p/losses.svg"), "loss");
  CHECK(r.scale == "log");
  REQUIRE(r.points.size() == 12);
  for (size_t i = 0; i < loss.size(); ++i) {
    const double ey = r.top + r.height - (std::log10(loss[i]) - std::log10(r.ymin)) / (std::log10(r.ymax) - std::log10(r.ymin)) * r.height;
    CHECK(std::fabs(r.points[i].y - ey) < 0.01);
  }
  // A loss <= 0 falls back to a linear axis, with a note.
  write_text(dir.file("neg.csv"), "step,loss\n1,0.5\n2,-0.1\n3,0.2\n");
  const auto w2 = write_training_plots(read_training_log(dir.file("neg.csv")), dir.file("q"), o);
  REQUIRE(w2.size() == 1);
  CHECK_FALSE(w2[0].log_y);
  CHECK(w2[0].note.find("<= 0") != std::string::npos);
  const ReadBack r2 = read_series(dir.file("q/losses.svg"), "loss");
  CHECK(r2.points.size() == 3);
  CHECK(r2.ymin <= -0.1);
}

TEST_CASE("plot: train-flow log groups its columns and leaves out the condition index") {
  ScratchDir dir("plot_flow");
  std::ostringstream s;
  s << "step,lr,loss,l_fm,l_feat,coupling_cost,condition,grad_norm\n";
  for (int i = 1; i <= 9; ++i)
    s << 100 * i << ",0.0005," << 12.0 / i << ',' << 11.0 / i << ',' << 2.8 - 0.1 * i << ',' << 1.1 + 0.02 * i << ',' << i % 5
      << ',' << 2.0 + std::sin(i) << '\n';
  write_text(dir.file("log.csv"), s.str());
  const auto groups = plot_groups(read_training_log(dir.file("log.csv")).columns);
  std::vector<std::string> stems;
  for (const auto& g : groups) stems.push_back(g.stem);
  CHECK(stems == std::vector<std::string>{"losses", "lr", "grad_norm", "coupling_cost"});
  CHECK(groups[0].columns == std::vector<std::string>{"loss", "l_fm", "l_feat"});
  const auto written = write_training_plots(read_training_log(dir.file("log.csv")), dir.file("plots"));
  CHECK(written.size() == 4);
  CHECK(read_series(dir.file("plots/losses.svg"), "l_feat").points.size() == 9);
  // train-flow's log_conditions.csv: the per-condition L_FM columns in one file of their own
  const auto by = plot_groups({"step", "l_fm:null", "l_fm:root-vel"});
  REQUIRE(by.size() == 1);
  CHECK(by[0].stem == "l_fm_by_condition");
  CHECK(by[0].columns == std::vector<std::string>{"l_fm:null", "l_fm:root-vel"});
  CHECK(plot_groups({"step", "loss", "acceleration"}).front().columns == std::vector<std::string>{"loss", "acceleration"});
  // An unknown column gets its own file.
  CHECK(plot_groups({"step", "loss", "accuracy"}).back().stem == "accuracy");
  CHECK(plot_groups({"step", "../x y"}).back().stem == "_.._x_y");
}

TEST_CASE("plot: non-finite values are left out of the polyline") {
  ScratchDir dir("plot_nan");
  write_text(dir.file("log.csv"), "step,loss\n1,0.5\n2,nan\n3,0.3\n4,inf\n5,0.2\n");
  write_training_plots(read_training_log(dir.file("log.csv")), dir.file("p"));
  const ReadBack r = read_series(dir.file("p/losses.svg"), "loss");
  CHECK(r.points.size() == 3);
  CHECK(std::isfinite(r.ymax));
  CHECK(r.ymax < 1.0);
}

TEST_CASE("plot: missing or malformed log.csv names the file and line") {
  ScratchDir dir("plot_bad");
  CHECK(error_of(dir.file("absent.csv")).find("absent.csv: cannot open") != std::string::npos);
  write_text(dir.file("short.csv"), "step,loss,lr\n100,0.5,0.1\n200,0.4,0.1\n300,0.3\n");
  const std::string e1 = error_of(dir.file("short.csv"));
  CHECK_MESSAGE(e1.find("short.csv line 4: expected 3 fields") != std::string::npos, e1);
  CHECK(e1.find("found 2") != std::string::npos);
  write_text(dir.file("word.csv"), "step,loss\n100,0.5\n200,abc\n");
  const std::string e2 = error_of(dir.file("word.csv"));
  CHECK_MESSAGE(e2.find("word.csv line 3: column 'loss': expected a number, found 'abc'") != std::string::npos, e2);
  write_text(dir.file("header.csv"), "step,loss\n");
  CHECK(error_of(dir.file("header.csv")).find("header.csv: header only") != std::string::npos);
  write_text(dir.file("empty.csv"), "");
  CHECK(error_of(dir.file("empty.csv")).find("empty.csv: empty file") != std::string::npos);
  write_text(dir.file("dup.csv"), "step,loss,loss\n1,2,3\n");
  CHECK(error_of(dir.file("dup.csv")).find("dup.csv line 1: header names column 'loss' twice") != std::string::npos);
  // A run folder without log.csv: write_training_plots is never reached; the reader's message is what the user sees.
  CHECK(error_of(dir.file("log.csv")).find("log.csv: cannot open") != std::string::npos);
}
