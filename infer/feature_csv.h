// Feature-frame CSV files as `moreflow infer` and examples/embed.c read and write them: a header
// line of channel names (the feature layout's, "p.Spine.x,...,c.Foot_R"), then one line per frame
// of comma-separated floats; written with "%.9g" so every float reads back to the same bits.
// Header-only C++ for the CLI and tests (the C example has its own reader with the same rules).
#pragma once
#include <cstdio>
#include <fstream>
#include <sstream>
#include <stdexcept>
#include <string>
#include <vector>

namespace mf::infer {

struct FeatureCsv {
  std::vector<std::string> channels;
  std::vector<float> values;  // [frames, channels]
  int64_t frames() const { return channels.empty() ? 0 : int64_t(values.size() / channels.size()); }
};

inline FeatureCsv read_feature_csv(const std::string& path) {
  std::ifstream in(path);
  if (!in) throw std::runtime_error(path + ": cannot open");
  FeatureCsv csv;
  std::string line;
  if (!std::getline(in, line)) throw std::runtime_error(path + ": empty (expected a header of channel names)");
  std::stringstream hs(line);
  for (std::string name; std::getline(hs, name, ',');) csv.channels.push_back(name);
  for (int lineno = 2; std::getline(in, line); ++lineno) {
    if (line.empty()) continue;
    std::stringstream ls(line);
    size_t n = 0;
    for (std::string cell; std::getline(ls, cell, ','); ++n) {
      char* end = nullptr;
      const float v = std::strtof(cell.c_str(), &end);
      if (end == cell.c_str()) throw std::runtime_error(path + ": line " + std::to_string(lineno) + " column " + std::to_string(n + 1) + ": '" + cell + "' is not a number");
      csv.values.push_back(v);
    }
    if (n != csv.channels.size())
      throw std::runtime_error(path + ": line " + std::to_string(lineno) + " has " + std::to_string(n) + " values, the header " +
                               std::to_string(csv.channels.size()) + " channels");
  }
  return csv;
}

inline void write_feature_csv(const std::string& path, const std::vector<std::string>& channels, const float* values,
                              int64_t frames) {
  std::FILE* f = std::fopen(path.c_str(), "w");
  if (!f) throw std::runtime_error(path + ": cannot create");
  for (size_t c = 0; c < channels.size(); ++c) std::fprintf(f, "%s%s", c ? "," : "", channels[c].c_str());
  std::fprintf(f, "\n");
  const size_t D = channels.size();
  for (int64_t t = 0; t < frames; ++t) {
    for (size_t c = 0; c < D; ++c) std::fprintf(f, "%s%.9g", c ? "," : "", double(values[t * D + c]));
    std::fprintf(f, "\n");
  }
  if (std::fclose(f) != 0) throw std::runtime_error(path + ": write failed");
}

}  // namespace mf::infer
