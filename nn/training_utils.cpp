// Progress line, CSV log, non-finite checks, run directory (see training_utils.h).
#include "nn/training_utils.h"

#include <unistd.h>

#include <chrono>
#include <cinttypes>
#include <cmath>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <sstream>
#include <stdexcept>
#include <system_error>

#include "core/parallel.h"

namespace mf {

// --- ProgressPrinter ---

ProgressPrinter::ProgressPrinter(int64_t total_steps, std::FILE* out, Options options)
    : total_(total_steps), out_(out), options_(std::move(options)) {
  if (total_steps < 0) throw std::invalid_argument("ProgressPrinter: negative total_steps");
  if (options_.print_every < 1) throw std::invalid_argument("ProgressPrinter: print_every must be >= 1");
  tty_ = options_.tty ? *options_.tty : (out_ && ::isatty(::fileno(out_)) == 1);
}

double ProgressPrinter::now() const {
  if (options_.clock) return options_.clock();
  using namespace std::chrono;
  return duration<double>(steady_clock::now().time_since_epoch()).count();
}

void ProgressPrinter::start(int64_t first_step) {
  first_step_ = first_step;
  start_time_ = now();
  last_draw_ = -1e300;
}

std::string ProgressPrinter::format_duration(double seconds) {
  if (!(seconds >= 0) || !std::isfinite(seconds)) return "-";
  const int64_t s = static_cast<int64_t>(std::llround(seconds));
  char buf[64];
  if (s >= 3600)
    std::snprintf(buf, sizeof buf, "%" PRId64 "h%02" PRId64 "m%02" PRId64 "s", s / 3600, (s / 60) % 60, s % 60);
  else if (s >= 60)
    std::snprintf(buf, sizeof buf, "%" PRId64 "m%02" PRId64 "s", s / 60, s % 60);
  else
    std::snprintf(buf, sizeof buf, "%" PRId64 "s", s);
  return buf;
}

std::string ProgressPrinter::format_line(int64_t step, int64_t total, const NamedValues& values, double it_per_s,
                                         double eta_seconds) {
  std::string line = "step " + std::to_string(step) + "/" + std::to_string(total);
  if (!values.empty()) {
    line += " |";
    char buf[64];
    for (const auto& [name, v] : values) {
      std::snprintf(buf, sizeof buf, " %.4g", v);
      line += " " + name + buf;
    }
  }
  char rate[64];
  if (it_per_s > 0 && std::isfinite(it_per_s)) std::snprintf(rate, sizeof rate, "%.3g it/s", it_per_s);
  else std::snprintf(rate, sizeof rate, "- it/s");
  line += std::string(" | ") + rate + " | ETA " + (eta_seconds >= 0 ? format_duration(eta_seconds) : "-");
  return line;
}

void ProgressPrinter::update(int64_t step, const NamedValues& values) {
  if (!out_) return;
  const double t = now();
  const bool last = step >= total_;
  if (tty_) {
    if (!last && t - last_draw_ < options_.min_redraw_seconds) return;
  } else if (!last && step % options_.print_every != 0) {
    return;
  }
  last_draw_ = t;
  const double elapsed = t - start_time_;
  const int64_t done = step - first_step_;
  const double rate = (elapsed > 0 && done > 0) ? static_cast<double>(done) / elapsed : 0.0;
  const double eta = rate > 0 ? static_cast<double>(total_ - step) / rate : -1.0;
  const std::string line = format_line(step, total_, values, rate, eta);
  if (tty_) {
    std::fprintf(out_, "\r%s\033[K", line.c_str());
    line_open_ = true;
  } else {
    std::fprintf(out_, "%s\n", line.c_str());
  }
  std::fflush(out_);
}

void ProgressPrinter::finish() {
  if (out_ && tty_ && line_open_) {
    std::fputc('\n', out_);
    std::fflush(out_);
  }
  line_open_ = false;
}

// --- CsvLog ---

namespace {

[[noreturn]] void csv_fail(const std::string& path, const std::string& what) {
  throw std::runtime_error("CsvLog '" + path + "': " + what);
}

std::string join(const std::vector<std::string>& v) {
  std::string s;
  for (size_t i = 0; i < v.size(); ++i) s += (i ? "," : "") + v[i];
  return s;
}

std::vector<std::string> split_csv_line(const std::string& line) {
  std::vector<std::string> out;
  std::string cur;
  for (char ch : line) {
    if (ch == ',') {
      out.push_back(cur);
      cur.clear();
    } else {
      cur += ch;
    }
  }
  out.push_back(cur);
  return out;
}

}  // namespace

CsvLog::CsvLog(const std::string& path, std::vector<std::string> columns, int64_t resume_from_step)
    : path_(path), columns_(std::move(columns)) {
  if (columns_.empty()) csv_fail(path_, "no columns");
  for (const auto& c : columns_)
    if (c.empty() || c.find_first_of(",\"\n\r") != std::string::npos)
      csv_fail(path_, "column name '" + c + "' is empty or contains a comma, quote or newline");
  const std::string header = join(columns_);
  std::vector<std::string> kept;  // rows to keep when resuming
  bool resume = false;
  if (resume_from_step >= 0 && std::filesystem::exists(path_)) {
    std::ifstream in(path_);
    if (!in) csv_fail(path_, "cannot read it to resume");
    std::string line;
    if (std::getline(in, line)) {
      if (line != header) csv_fail(path_, "header is '" + line + "', this run writes '" + header + "'");
      resume = true;
      while (std::getline(in, line)) {
        if (line.empty()) continue;
        const auto cells = split_csv_line(line);
        char* end = nullptr;
        const double step = std::strtod(cells[0].c_str(), &end);
        if (end == cells[0].c_str()) continue;  // a partly written last row
        if (cells.size() != columns_.size()) continue;
        if (step <= static_cast<double>(resume_from_step)) kept.push_back(line);
      }
    }
  }
  if (resume) {
    // Rewrite without the dropped rows (through a temp file and rename), then append.
    const std::string tmp = path_ + ".tmp." + std::to_string(static_cast<long>(::getpid()));
    {
      std::ofstream out(tmp, std::ios::trunc);
      if (!out) csv_fail(path_, "cannot write '" + tmp + "'");
      out << header << "\n";
      for (const auto& r : kept) out << r << "\n";
      out.flush();
      if (!out) csv_fail(path_, "write to '" + tmp + "' failed");
    }
    std::error_code ec;
    std::filesystem::rename(tmp, path_, ec);
    if (ec) csv_fail(path_, "cannot replace it: " + ec.message());
    file_ = std::fopen(path_.c_str(), "a");
    if (!file_) csv_fail(path_, std::string("cannot append: ") + std::strerror(errno));
  } else {
    file_ = std::fopen(path_.c_str(), "w");
    if (!file_) csv_fail(path_, std::string("cannot create: ") + std::strerror(errno));
    std::fprintf(file_, "%s\n", header.c_str());
    std::fflush(file_);
  }
}

CsvLog::~CsvLog() {
  if (file_) std::fclose(file_);
}

void CsvLog::write_row(const std::vector<double>& values) {
  if (values.size() != columns_.size())
    csv_fail(path_, "row has " + std::to_string(values.size()) + " values, the header has " +
                        std::to_string(columns_.size()) + " columns");
  std::string row;
  char buf[64];
  for (size_t i = 0; i < values.size(); ++i) {
    const double v = values[i];
    if (std::isfinite(v) && v == std::floor(v) && std::fabs(v) < 9007199254740992.0)
      std::snprintf(buf, sizeof buf, "%" PRId64, static_cast<int64_t>(v));
    else
      std::snprintf(buf, sizeof buf, "%.9g", v);
    if (i) row += ',';
    row += buf;
  }
  row += '\n';
  if (std::fputs(row.c_str(), file_) < 0 || std::fflush(file_) != 0)
    csv_fail(path_, std::string("write failed: ") + std::strerror(errno));
}

// --- non-finite checks ---

int64_t count_non_finite(const float* x, int64_t n) {
  int64_t bad = 0;
  // Exponent bits all ones <=> NaN or Inf; integer count, so the reduction is exact.
#pragma omp parallel for schedule(static) reduction(+ : bad) if (worth_parallel(n))
  for (int64_t i = 0; i < n; ++i) {
    uint32_t bits;
    std::memcpy(&bits, x + i, 4);
    bad += (bits & 0x7f800000u) == 0x7f800000u;
  }
  return bad;
}

void check_finite(double value, const std::string& name, int64_t step) {
  if (!std::isfinite(value)) {
    std::ostringstream os;
    os << "step " << step << ": non-finite values in " << name << " (value " << value << ")";
    throw std::runtime_error(os.str());
  }
}

void check_finite(const Tensor& t_in, const std::string& name, int64_t step) {
  if (!t_in.defined()) return;
  const Tensor t = t_in.contiguous();
  const int64_t bad = count_non_finite(t.data(), t.numel());
  if (bad == 0) return;
  int64_t first = 0;
  while (first < t.numel() && std::isfinite(t.data()[first])) ++first;
  std::ostringstream os;
  os << "step " << step << ": non-finite values in " << name << " (" << bad << " of " << t.numel()
     << " elements of " << t.shape().str() << ", first at index " << first << ": " << t.data()[first] << ")";
  throw std::runtime_error(os.str());
}

void check_finite_gradients(const std::vector<NamedTensor>& params, int64_t step) {
  for (const auto& p : params) {
    const Tensor g = p.tensor.grad();
    if (g.defined()) check_finite(g, p.name + ".grad", step);
  }
}

// --- RunDir ---

void make_directories(const std::string& path) {
  std::error_code ec;
  std::filesystem::create_directories(path, ec);
  if (ec) throw std::runtime_error("cannot create directory '" + path + "': " + ec.message());
  if (!std::filesystem::is_directory(path)) throw std::runtime_error("'" + path + "' exists and is not a directory");
}

RunDir::RunDir(std::string path, bool create) : path_(std::move(path)) {
  if (path_.empty()) throw std::invalid_argument("RunDir: empty path");
  while (path_.size() > 1 && path_.back() == '/') path_.pop_back();
  if (create) {
    make_directories(path_);
    make_directories(checkpoint_dir());
  }
}

std::string RunDir::file(const std::string& name) const { return path_ + "/" + name; }

std::string RunDir::checkpoint(int64_t step) const {
  char buf[64];
  std::snprintf(buf, sizeof buf, "step_%08" PRId64 ".mfckpt", step);
  return checkpoint_dir() + "/" + buf;
}

std::string RunDir::latest_checkpoint() const { return checkpoint_dir() + "/latest.mfckpt"; }

std::optional<std::string> RunDir::find_resume_checkpoint() const {
  if (std::filesystem::exists(latest_checkpoint())) return latest_checkpoint();
  std::error_code ec;
  if (!std::filesystem::is_directory(checkpoint_dir(), ec)) return std::nullopt;
  int64_t best = -1;
  std::string best_path;
  for (const auto& entry : std::filesystem::directory_iterator(checkpoint_dir(), ec)) {
    const std::string name = entry.path().filename().string();
    int64_t step = -1;
    char tail[16] = {0};
    if (std::sscanf(name.c_str(), "step_%" SCNd64 ".%15s", &step, tail) == 2 && std::string(tail) == "mfckpt" &&
        step > best) {
      best = step;
      best_path = entry.path().string();
    }
  }
  if (best < 0) return std::nullopt;
  return best_path;
}

}  // namespace mf
