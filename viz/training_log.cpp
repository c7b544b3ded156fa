// log.csv reader (training_log.h).
#include "viz/training_log.h"

#include <cerrno>
#include <cstdlib>
#include <fstream>
#include <stdexcept>

namespace mf::viz {

namespace {

std::vector<std::string> split_commas(const std::string& line) {
  std::vector<std::string> out(1);
  for (char c : line) {
    if (c == ',') out.emplace_back();
    else out.back() += c;
  }
  return out;
}

std::string trim(const std::string& s) {
  size_t a = 0, b = s.size();
  while (a < b && (s[a] == ' ' || s[a] == '\t')) ++a;
  while (b > a && (s[b - 1] == ' ' || s[b - 1] == '\t')) --b;
  return s.substr(a, b - a);
}

}  // namespace

int TrainingLog::column(const std::string& name) const {
  for (size_t i = 0; i < columns.size(); ++i)
    if (columns[i] == name) return static_cast<int>(i);
  return -1;
}

std::vector<double> TrainingLog::values(int col) const {
  std::vector<double> v;
  v.reserve(rows.size());
  for (const auto& r : rows) v.push_back(r.at(col));
  return v;
}

TrainingLog read_training_log(const std::string& path) {
  std::ifstream f(path);
  if (!f) throw std::runtime_error(path + ": cannot open (is this a training run folder with a log.csv?)");
  TrainingLog log;
  log.path = path;
  std::string line;
  int line_no = 0;
  bool have_header = false;
  while (std::getline(f, line)) {
    ++line_no;
    if (!line.empty() && line.back() == '\r') line.pop_back();
    if (trim(line).empty()) continue;
    const std::vector<std::string> fields = split_commas(line);
    const std::string at = path + " line " + std::to_string(line_no) + ": ";
    if (!have_header) {
      for (size_t i = 0; i < fields.size(); ++i) {
        const std::string name = trim(fields[i]);
        if (name.empty()) throw std::runtime_error(at + "header column " + std::to_string(i + 1) + " has no name");
        for (const std::string& seen : log.columns)
          if (seen == name) throw std::runtime_error(at + "header names column '" + name + "' twice");
        log.columns.push_back(name);
      }
      have_header = true;
      continue;
    }
    if (fields.size() != log.columns.size())
      throw std::runtime_error(at + "expected " + std::to_string(log.columns.size()) + " fields (" +
                               std::to_string(log.columns.size()) + " columns in the header), found " +
                               std::to_string(fields.size()));
    std::vector<double> row(fields.size());
    for (size_t i = 0; i < fields.size(); ++i) {
      const std::string s = trim(fields[i]);
      char* end = nullptr;
      errno = 0;
      const double v = s.empty() ? 0.0 : std::strtod(s.c_str(), &end);
      if (s.empty() || end != s.c_str() + s.size())
        throw std::runtime_error(at + "column '" + log.columns[i] + "': expected a number, found '" + s + "'");
      row[i] = v;
    }
    log.rows.push_back(std::move(row));
  }
  if (!have_header) throw std::runtime_error(path + ": empty file, expected a CSV header (step,loss,...)");
  if (log.rows.empty()) throw std::runtime_error(path + ": header only, no logged steps to plot yet");
  return log;
}

}  // namespace mf::viz
