// `moreflow plot RUN_DIR`: the training curves of a train-vq or train-flow run (RUN_DIR/log.csv)
// as SVG files in RUN_DIR/plots/ (or --out DIR): losses, perplexity, codes used, learning rate,
// gradient norm, coupling cost, and any other logged column (viz/training_plots.h); for a
// train-flow run also RUN_DIR/log_conditions.csv (L_FM per condition). Prints one line per file
// written.
#include <cstdio>
#include <filesystem>
#include <memory>
#include <string>

#include "cli/command_registry.h"
#include "viz/training_log.h"
#include "viz/training_plots.h"

namespace {

using namespace mf;
namespace fs = std::filesystem;

struct PlotArgs {
  std::string run_dir;
  std::string out_dir;
  bool log_y = false;
};

void run_plot(const PlotArgs& a) {
  const bool is_file = fs::is_regular_file(a.run_dir);
  const fs::path log_path = is_file ? fs::path(a.run_dir) : fs::path(a.run_dir) / "log.csv";
  const fs::path run = is_file ? fs::path(a.run_dir).parent_path() : fs::path(a.run_dir);
  const viz::TrainingLog log = viz::read_training_log(log_path.string());
  viz::TrainingPlotOptions opts;
  opts.log_losses = a.log_y;
  fs::path run_abs = fs::absolute(run).lexically_normal();
  if (run_abs.filename().empty()) run_abs = run_abs.parent_path();  // "runs/x/" -> "runs/x"
  opts.run_name = run_abs.filename().string();
  const std::string dir = a.out_dir.empty() ? (run / "plots").string() : a.out_dir;
  int files = 0;
  for (const viz::WrittenPlot& w : viz::write_training_plots(log, dir, opts)) {
    std::string cols;
    for (const std::string& c : w.columns) cols += (cols.empty() ? "" : ", ") + c;
    if (w.path.empty()) {
      std::printf("%-14s %s (%s)\n", "(none)", cols.c_str(), w.note.c_str());
      continue;
    }
    ++files;
    std::printf("wrote %s: %s, %d steps%s%s%s\n", w.path.c_str(), cols.c_str(), w.rows, w.log_y ? ", log y" : "",
                w.note.empty() ? "" : "; ", w.note.c_str());
  }
  std::printf("%d SVG files from %s (%zu rows)\n", files, log_path.string().c_str(), log.rows.size());
  // train-flow's per-condition L_FM, beside log.csv
  const fs::path cond_path = log_path.parent_path() / "log_conditions.csv";
  if (!is_file && fs::exists(cond_path)) {
    const viz::TrainingLog cond = viz::read_training_log(cond_path.string());
    for (const viz::WrittenPlot& w : viz::write_training_plots(cond, dir, opts))
      if (!w.path.empty()) std::printf("wrote %s: L_FM of %zu conditions, %d steps\n", w.path.c_str(), w.columns.size(), w.rows);
  }
}

void add_plot(CLI::App& app) {
  auto [cmd, a] = mf::cli::add_command<PlotArgs>(
      app, "plot", "Write a training run's curves (RUN_DIR/log.csv) as SVG", run_plot);
  cmd->add_option("run_dir", a->run_dir, "run folder of train-vq / train-flow (holds log.csv), or a log .csv file")->required();
  cmd->add_option("-o,--out", a->out_dir, "folder for the SVG files (default: RUN_DIR/plots)");
  cmd->add_flag("--log-y", a->log_y, "logarithmic y axis for the losses");
}

}  // namespace

MF_REGISTER_COMMAND(add_plot);
