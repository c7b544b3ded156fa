// Utilities every trainer uses: the progress line, the CSV log, non-finite checks and the run
// directory layout. Nothing here touches the model or the optimizer.
//
//   RunDir run("runs/vq-human");                       // creates it (and checkpoints/)
//   CsvLog log(run.log_csv(), {"step", "loss", "lr"}, resume ? ckpt.step : -1);
//   ProgressPrinter progress(total_steps);
//   progress.start(first_step);
//   for (step = first_step; step < total; ++step) {
//     ... loss = ...; check_finite(loss_value, "loss", step + 1); backward; check_finite_gradients(params, step + 1);
//     progress.update(step + 1, {{"loss", loss_value}, {"ppl", ppl}});
//     log.write_row({double(step + 1), loss_value, lr});
//   }
//   progress.finish();
#pragma once
#include <cstdint>
#include <cstdio>
#include <functional>
#include <optional>
#include <string>
#include <utility>
#include <vector>

#include "core/tensor.h"
#include "nn/module.h"

namespace mf {

using NamedValues = std::vector<std::pair<std::string, double>>;
// A trainer's per-step report to its caller (the Python module's callbacks): `step` steps done
// of `total`, with the values of the progress line. Called on rank 0 after every step, outside
// any parallel region; an exception thrown from it ends the training run (no checkpoint of the
// unfinished steps) and propagates to the trainer's caller.
using ProgressCallback = std::function<void(int64_t step, int64_t total, const NamedValues& values)>;

struct ProgressOptions {
  int64_t print_every = 100;         // when not a terminal
  double min_redraw_seconds = 0.1;   // when a terminal
  std::optional<bool> tty;           // default: isatty(fileno(out))
  std::function<double()> clock;     // seconds; default: steady_clock (tests inject one)
};

// One progress line: "step 1200/100000 | loss 0.0123 ppl 312.4 | 41.7 it/s | ETA 39m55s".
// On a terminal it rewrites one line in place (\r, at most every min_redraw_seconds and at the
// last step); otherwise it prints a full line every `print_every` steps and at the last step.
class ProgressPrinter {
 public:
  using Options = ProgressOptions;
  explicit ProgressPrinter(int64_t total_steps, std::FILE* out = stderr, Options options = {});
  // Starts timing; `first_step` is the number of steps already done (a resumed run's step).
  void start(int64_t first_step = 0);
  // Reports that `step` steps are done (1-based), with named values (loss parts, perplexity...).
  void update(int64_t step, const NamedValues& values);
  // Ends the in-place line (newline) on a terminal.
  void finish();
  bool is_tty() const { return tty_; }
  // The line itself (no \r or newline); it_per_s <= 0 or eta_seconds < 0 print "-".
  static std::string format_line(int64_t step, int64_t total, const NamedValues& values, double it_per_s,
                                 double eta_seconds);
  // "2h03m04s", "3m04s", "4s"
  static std::string format_duration(double seconds);

 private:
  double now() const;
  int64_t total_;
  std::FILE* out_;
  Options options_;
  bool tty_;
  int64_t first_step_ = 0;
  double start_time_ = 0;
  double last_draw_ = -1e300;
  bool line_open_ = false;
};

// A CSV log: a header of column names, one row per call, flushed after every row.
// resume_from_step < 0 starts a new file (truncating). resume_from_step >= 0 continues an
// existing file: its header must equal `columns` (else std::runtime_error naming both), rows
// whose first column (the step) is greater than resume_from_step are dropped (a crashed run
// logged them after its last checkpoint; the resumed run logs them again), and new rows are
// appended. A missing file on resume starts a new one.
class CsvLog {
 public:
  CsvLog(const std::string& path, std::vector<std::string> columns, int64_t resume_from_step = -1);
  ~CsvLog();
  CsvLog(const CsvLog&) = delete;
  CsvLog& operator=(const CsvLog&) = delete;
  // values.size() must equal the column count. Integral values print as integers, others
  // with 9 significant digits.
  void write_row(const std::vector<double>& values);
  const std::vector<std::string>& columns() const { return columns_; }
  const std::string& path() const { return path_; }

 private:
  std::string path_;
  std::vector<std::string> columns_;
  std::FILE* file_ = nullptr;
};

// Throws std::runtime_error("step 1234: non-finite values in <name>") (followed by the count
// and the first bad index for tensors) when a value is NaN or +-Inf.
void check_finite(double value, const std::string& name, int64_t step);
void check_finite(const Tensor& t, const std::string& name, int64_t step);
// Checks the gradient of every parameter that has one; the name is "<parameter>.grad".
void check_finite_gradients(const std::vector<NamedTensor>& params, int64_t step);
// Number of NaN/Inf elements of x[n] (parallel, deterministic).
int64_t count_non_finite(const float* x, int64_t n);

// The layout of a training run directory:
//   <run>/config.json, <run>/log.csv, <run>/checkpoints/latest.mfckpt, step_00012000.mfckpt
class RunDir {
 public:
  // Creates the directory and its checkpoints/ folder unless create is false (throws
  // std::runtime_error naming the path when it cannot).
  explicit RunDir(std::string path, bool create = true);
  const std::string& path() const { return path_; }
  std::string file(const std::string& name) const;  // <run>/<name>
  std::string log_csv() const { return file("log.csv"); }
  std::string config_json() const { return file("config.json"); }
  std::string checkpoint_dir() const { return file("checkpoints"); }
  std::string checkpoint(int64_t step) const;  // checkpoints/step_%08d.mfckpt
  std::string latest_checkpoint() const;       // checkpoints/latest.mfckpt
  // The checkpoint a --resume should load: latest.mfckpt if present, else the highest
  // step_*.mfckpt, else nothing.
  std::optional<std::string> find_resume_checkpoint() const;

 private:
  std::string path_;
};

// mkdir -p; throws std::runtime_error naming the path and the reason.
void make_directories(const std::string& path);

}  // namespace mf
