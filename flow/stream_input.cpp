// Parser of `moreflow retarget --stream` input lines (flow/stream_input.h).
#include "flow/stream_input.h"

#include <cctype>
#include <sstream>
#include <stdexcept>
#include <vector>

namespace mf::flow {

kin::Pose parse_stream_frame_line(const kin::LoadedCharacter& lc, const std::string& line, int64_t lineno) {
  std::string s = line;
  for (char& ch : s)
    if (ch == ',') ch = ' ';
  std::istringstream is(s);
  std::vector<double> v;
  double x;
  while (is >> x) v.push_back(x);
  const kin::Character& c = *lc.character;
  const int width = static_cast<int>(c.motion_row_columns().size());
  const std::string where = "stdin line " + std::to_string(lineno);
  if (c.motion_file_format() == kin::MotionFileFormat::Bvh) {
    if (int(v.size()) != width)
      throw std::runtime_error(where + ": " + std::to_string(v.size()) + " values, expected " + std::to_string(width) +
                               " BVH channels");
  } else {
    if (int(v.size()) == width + 1) v.erase(v.begin());  // a qpos CSV row with its leading time column
    if (int(v.size()) != width)
      throw std::runtime_error(where + ": " + std::to_string(v.size()) + " values, expected nq = " + std::to_string(width) +
                               " (or time + nq)");
  }
  return c.motion_from_rows(v.data(), 1, /*fps, unused for one pose=*/30.0, kin::MotionRows::File, where).frames.at(0);
}

bool is_stream_frame_line(const std::string& line) {
  const size_t p = line.find_first_not_of(" \t");
  return p != std::string::npos && (std::isdigit(static_cast<unsigned char>(line[p])) || line[p] == '-' || line[p] == '.');
}

}  // namespace mf::flow
