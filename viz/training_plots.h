// `moreflow plot`: a run's log.csv (training_log.h) as SVG charts (svg_plot.h), one file per
// group of columns:
//   l_fm_by_condition.svg  train-flow's per-condition L_FM (log_conditions.csv: l_fm:NAME columns)
//   losses.svg      loss and its parts (recon, commit, position, acceleration; l_fm, l_feat; any
//                   column whose name contains "loss" or starts with "l_"), log y axis on request
//   perplexity.svg, codes_used.svg, lr.svg, grad_norm.svg, coupling_cost.svg  when present
//   <column>.svg    every other numeric column
// against the `step` column (the row number when there is none). `condition` (train-flow's
// index of the condition drawn at that step) is a label, not a curve, and is not plotted.
#pragma once
#include <string>
#include <vector>

#include "viz/training_log.h"

namespace mf::viz {

struct PlotGroup {
  std::string stem;     // file name without .svg
  std::string title;
  std::string y_label;
  std::vector<std::string> columns;
  bool is_losses = false;
};

// The groups above for a header, in a fixed order (losses first); columns keep file order.
std::vector<PlotGroup> plot_groups(const std::vector<std::string>& columns);

struct TrainingPlotOptions {
  bool log_losses = false;  // log y axis for losses.svg (linear when a loss is <= 0, with a note)
  std::string run_name;     // prefix of every title ("vq-human: losses"); "" = none
};

struct WrittenPlot {
  std::string path;
  std::vector<std::string> columns;
  int rows = 0;          // log rows plotted (points per series, before non-finite values are left out)
  bool log_y = false;
  std::string note;      // e.g. why a requested log axis fell back to linear; "" = none
};

// Creates out_dir and writes every group's SVG into it. Throws std::runtime_error naming the
// folder or file it cannot write.
std::vector<WrittenPlot> write_training_plots(const TrainingLog& log, const std::string& out_dir,
                                              const TrainingPlotOptions& options = {});

}  // namespace mf::viz
