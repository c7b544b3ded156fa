// Training curves of a run (training_plots.h).
#include "viz/training_plots.h"

#include <algorithm>
#include <cctype>
#include <cmath>
#include <filesystem>
#include <fstream>
#include <stdexcept>

#include "viz/svg_plot.h"

namespace mf::viz {

namespace fs = std::filesystem;

namespace {

bool is_loss_column(const std::string& c) {
  return c == "loss" || c == "recon" || c == "commit" || c == "position" || c == "acceleration" || c.rfind("l_", 0) == 0 ||
         c.find("loss") != std::string::npos;
}

// A column name as a file stem: anything but letters, digits, '-', '_' and '.' becomes '_'.
std::string file_stem(const std::string& name) {
  std::string out = name;
  for (char& c : out)
    if (!std::isalnum(static_cast<unsigned char>(c)) && c != '-' && c != '_' && c != '.') c = '_';
  return out.empty() || out[0] == '.' ? "_" + out : out;
}

}  // namespace

std::vector<PlotGroup> plot_groups(const std::vector<std::string>& columns) {
  std::vector<PlotGroup> groups;
  std::vector<bool> used(columns.size(), false);
  for (size_t i = 0; i < columns.size(); ++i)
    if (columns[i] == "step" || columns[i] == "condition") used[i] = true;
  PlotGroup by_condition{"l_fm_by_condition", "L_FM per condition", "L_FM", {}, true};  // train-flow's log_conditions.csv
  for (size_t i = 0; i < columns.size(); ++i)
    if (!used[i] && columns[i].rfind("l_fm:", 0) == 0) by_condition.columns.push_back(columns[i]), used[i] = true;
  if (!by_condition.columns.empty()) groups.push_back(by_condition);
  PlotGroup losses{"losses", "losses", "loss", {}, true};
  for (size_t i = 0; i < columns.size(); ++i)
    if (!used[i] && is_loss_column(columns[i])) losses.columns.push_back(columns[i]), used[i] = true;
  if (!losses.columns.empty()) groups.push_back(losses);
  const std::pair<const char*, const char*> known[] = {{"perplexity", "codebook perplexity"},
                                                       {"codes_used", "codes used"},
                                                       {"lr", "learning rate"},
                                                       {"grad_norm", "gradient norm"},
                                                       {"coupling_cost", "coupling cost"}};
  for (const auto& [name, title] : known) {
    for (size_t i = 0; i < columns.size(); ++i)
      if (!used[i] && columns[i] == name) groups.push_back({name, title, name, {name}, false}), used[i] = true;
  }
  for (size_t i = 0; i < columns.size(); ++i)
    if (!used[i]) groups.push_back({file_stem(columns[i]), columns[i], columns[i], {columns[i]}, false});
  return groups;
}

std::vector<WrittenPlot> write_training_plots(const TrainingLog& log, const std::string& out_dir,
                                              const TrainingPlotOptions& options) {
  std::error_code ec;
  fs::create_directories(out_dir, ec);
  if (ec) throw std::runtime_error(out_dir + ": cannot create the plot folder (" + ec.message() + ")");
  const int step_col = log.column("step");
  std::vector<double> x(log.rows.size());
  for (size_t r = 0; r < x.size(); ++r) x[r] = step_col >= 0 ? log.rows[r][step_col] : static_cast<double>(r + 1);

  std::vector<WrittenPlot> written;
  for (const PlotGroup& g : plot_groups(log.columns)) {
    std::vector<PlotSeries> series;
    bool all_positive = true, any_finite = false;
    for (const std::string& c : g.columns) {
      PlotSeries s{c, x, log.values(log.column(c))};
      for (double v : s.y) {
        if (!std::isfinite(v)) continue;
        any_finite = true;
        if (v <= 0) all_positive = false;
      }
      series.push_back(std::move(s));
    }
    WrittenPlot w;
    w.columns = g.columns;
    w.rows = static_cast<int>(log.rows.size());
    if (!any_finite) {
      w.note = "skipped: no finite values";
      written.push_back(w);
      continue;
    }
    PlotOptions po;
    po.title = (options.run_name.empty() ? "" : options.run_name + ": ") + g.title;
    po.x_label = step_col >= 0 ? "step" : "row";
    po.y_label = g.y_label;
    po.log_y = g.is_losses && options.log_losses && all_positive;
    if (g.is_losses && options.log_losses && !all_positive) w.note = "linear axis: a loss is <= 0, no log scale";
    w.log_y = po.log_y;
    w.path = (fs::path(out_dir) / (g.stem + ".svg")).string();
    const std::string svg = render_svg_plot(series, po);
    std::ofstream f(w.path, std::ios::binary);
    if (!f) throw std::runtime_error(w.path + ": cannot open for writing");
    f << svg;
    f.close();
    if (!f) throw std::runtime_error(w.path + ": write error");
    written.push_back(w);
  }
  return written;
}

}  // namespace mf::viz
