// qpos CSV writer and reader (see qpos_csv.h).
#include "kinematics/character/qpos_csv.h"

#include <charconv>
#include <fstream>
#include <map>
#include <sstream>

#include "kinematics/character/mjcf_character.h"

namespace mf::kin {
namespace {

void append_number(std::string& s, double v) {
  char buf[32];
  auto r = std::to_chars(buf, buf + sizeof(buf), v);  // shortest round-trip form
  s.append(buf, r.ptr);
}

// Splits one CSV line on commas (numbers and names only: no quoting).
std::vector<std::string_view> split(std::string_view line) {
  std::vector<std::string_view> out;
  size_t start = 0;
  for (;;) {
    const size_t comma = line.find(',', start);
    std::string_view f = line.substr(start, comma == std::string_view::npos ? std::string_view::npos : comma - start);
    while (!f.empty() && (f.front() == ' ' || f.front() == '\t')) f.remove_prefix(1);
    while (!f.empty() && (f.back() == ' ' || f.back() == '\t' || f.back() == '\r')) f.remove_suffix(1);
    out.push_back(f);
    if (comma == std::string_view::npos) break;
    start = comma + 1;
  }
  return out;
}

}  // namespace

std::vector<std::string> qpos_column_names(const MjcfModel& model) {
  std::vector<std::string> names(model.nq());
  const int root = model.first_body_below_world();
  for (size_t id = 0; id < model.joints().size(); ++id) {
    const MjcfJoint& j = model.joints()[id];
    const std::string base = j.name.empty() ? "joint" + std::to_string(id) : j.name;
    switch (j.type) {
      case MjcfJointType::Free: {
        const std::string p = j.body == root ? "root" : base;
        const char* suffix[7] = {"_x", "_y", "_z", "_qw", "_qx", "_qy", "_qz"};
        for (int k = 0; k < 7; ++k) names[j.qpos_adr + k] = p + suffix[k];
        break;
      }
      case MjcfJointType::Ball: {
        const char* suffix[4] = {"_qw", "_qx", "_qy", "_qz"};
        for (int k = 0; k < 4; ++k) names[j.qpos_adr + k] = base + suffix[k];
        break;
      }
      default: names[j.qpos_adr] = base;
    }
  }
  return names;
}

void write_qpos_csv(std::ostream& out, const MjcfModel& model, const double* qpos, int frames, double fps) {
  if (!(fps > 0)) throw MjcfError("write_qpos_csv: fps must be positive, got " + std::to_string(fps));
  const int nq = model.nq();
  std::string line = "time";
  for (const auto& n : qpos_column_names(model)) line += "," + n;
  out << line << "\n";
  for (int f = 0; f < frames; ++f) {
    line.clear();
    append_number(line, f / fps);
    for (int i = 0; i < nq; ++i) {
      line += ',';
      append_number(line, qpos[static_cast<size_t>(f) * nq + i]);
    }
    out << line << "\n";
  }
}

void write_qpos_csv(const std::string& path, const MjcfModel& model, const double* qpos, int frames, double fps) {
  std::ofstream out(path, std::ios::binary);
  if (!out) throw MjcfError("write_qpos_csv: " + path + ": cannot open for writing");
  write_qpos_csv(out, model, qpos, frames, fps);
  out.flush();
  if (!out) throw MjcfError("write_qpos_csv: " + path + ": write failed");
}

QposTrack read_qpos_csv(std::istream& in, const std::string& label, const MjcfModel& model) {
  const std::string who = "read_qpos_csv: " + label;
  auto fail = [&](int line, const std::string& what) -> void {
    throw MjcfError(who + " line " + std::to_string(line) + ": " + what);
  };
  const std::vector<std::string> expected = qpos_column_names(model);
  const int nq = model.nq();
  std::string text;
  int line_no = 0;
  // Header.
  std::vector<int> column_to_qpos;  // [columns - 1]: qpos index of each data column
  for (;;) {
    if (!std::getline(in, text)) fail(line_no + 1, "empty file (expected a header: time," + expected.front() + ",...)");
    ++line_no;
    if (text.find_first_not_of(" \t\r") != std::string::npos) break;
  }
  {
    const auto cols = split(text);
    if (cols.front() != "time") fail(line_no, "the first column must be 'time', found '" + std::string(cols.front()) + "'");
    std::map<std::string, int, std::less<>> index;
    for (int i = 0; i < nq; ++i) index.emplace(expected[i], i);
    std::vector<bool> seen(nq, false);
    for (size_t c = 1; c < cols.size(); ++c) {
      auto it = index.find(cols[c]);
      if (it == index.end())
        fail(line_no, "unknown column '" + std::string(cols[c]) + "' (not a qpos entry of " + model.label() + ")");
      if (seen[it->second]) fail(line_no, "duplicate column '" + std::string(cols[c]) + "'");
      seen[it->second] = true;
      column_to_qpos.push_back(it->second);
    }
    for (int i = 0; i < nq; ++i)
      if (!seen[i]) fail(line_no, "missing column '" + expected[i] + "' (" + model.label() + " has " + std::to_string(nq) + " qpos entries)");
  }
  // Rows.
  QposTrack track;
  track.nq = nq;
  std::vector<double> times;
  const size_t width = column_to_qpos.size() + 1;
  std::vector<double> row(nq);
  while (std::getline(in, text)) {
    ++line_no;
    if (text.find_first_not_of(" \t\r") == std::string::npos) continue;
    const auto fields = split(text);
    if (fields.size() != width)
      fail(line_no, "expected " + std::to_string(width) + " fields, found " + std::to_string(fields.size()));
    double t = 0;
    for (size_t c = 0; c < width; ++c) {
      double v = 0;
      const std::string_view f = fields[c];
      auto r = std::from_chars(f.data(), f.data() + f.size(), v);
      if (f.empty() || r.ec != std::errc() || r.ptr != f.data() + f.size())
        fail(line_no, "field " + std::to_string(c + 1) + " is not a number: '" + std::string(f) + "'");
      if (c == 0)
        t = v;
      else
        row[column_to_qpos[c - 1]] = v;
    }
    if (!times.empty() && !(t > times.back()))
      fail(line_no, "time " + std::string(fields[0]) + " does not increase");
    times.push_back(t);
    track.qpos.insert(track.qpos.end(), row.begin(), row.end());
  }
  if (times.size() >= 2) track.fps = (times.size() - 1) / (times.back() - times.front());
  return track;
}

QposTrack read_qpos_csv(const std::string& path, const MjcfModel& model) {
  std::ifstream in(path, std::ios::binary);
  if (!in) throw MjcfError("read_qpos_csv: " + path + ": cannot open the file");
  return read_qpos_csv(in, path, model);
}

void write_motion_qpos_csv(const std::string& path, const MjcfCharacter& character, const Motion& motion) {
  const int nq = character.model().nq();
  std::vector<double> qpos(motion.frames.size() * static_cast<size_t>(nq));
  for (size_t f = 0; f < motion.frames.size(); ++f) character.pose_to_qpos(motion.frames[f], qpos.data() + f * nq);
  write_qpos_csv(path, character.model(), qpos.data(), static_cast<int>(motion.frames.size()), motion.fps);
}

Motion read_motion_qpos_csv(const std::string& path, const MjcfCharacter& character) {
  const QposTrack t = read_qpos_csv(path, character.model());
  Motion m;
  m.fps = t.fps;
  m.frames.reserve(t.frames());
  for (int f = 0; f < t.frames(); ++f) m.frames.push_back(character.qpos_to_pose(t.row(f)));
  return m;
}

}  // namespace mf::kin
