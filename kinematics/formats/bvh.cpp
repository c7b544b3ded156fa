// BVH reader (a line-aware tokenizer and an explicit stack, no recursion), writer and
// file-frame forward kinematics. See bvh.h for the conventions.
#include "kinematics/formats/bvh.h"

#include <algorithm>
#include <cctype>
#include <charconv>
#include <cmath>
#include <cstdio>
#include <fstream>
#include <functional>
#include <sstream>


namespace mf::kin {

namespace {

constexpr double kDegToRad = 3.14159265358979323846 / 180.0;

// Splits the text into whitespace-separated tokens, remembering each token's line.
class Tokenizer {
 public:
  Tokenizer(std::string_view text, const std::string& source) : text_(text), source_(source) {}

  // Next token, or an empty view at the end of the text.
  std::string_view next() {
    skip_space();
    const size_t start = pos_;
    while (pos_ < text_.size() && !is_space(text_[pos_])) ++pos_;
    // At the end of the text, errors point at the last line that had a token.
    token_line_ = pos_ > start ? line_ : last_token_line_;
    if (pos_ > start) last_token_line_ = line_;
    return text_.substr(start, pos_ - start);
  }
  std::string_view peek() {
    const size_t pos = pos_;
    const int line = line_, token_line = token_line_, last = last_token_line_;
    std::string_view t = next();
    pos_ = pos;
    line_ = line;
    token_line_ = token_line;
    last_token_line_ = last;
    return t;
  }
  bool at_end() {
    skip_space();
    return pos_ >= text_.size();
  }
  // The rest of the current line (after the last token), trimmed; consumes it.
  std::string_view rest_of_line() {
    while (pos_ < text_.size() && (text_[pos_] == ' ' || text_[pos_] == '\t' || text_[pos_] == '\r')) ++pos_;
    const size_t start = pos_;
    while (pos_ < text_.size() && text_[pos_] != '\n') ++pos_;
    size_t end = pos_;
    while (end > start && is_space(text_[end - 1])) --end;
    token_line_ = line_;
    if (end > start) last_token_line_ = line_;
    return text_.substr(start, end - start);
  }
  int line() const { return token_line_; }
  int last_token_line() const { return last_token_line_; }
  int current_line() {
    skip_space();
    return line_;
  }

  [[noreturn]] void fail(const std::string& what) const { fail_at(token_line_, what); }
  [[noreturn]] void fail_at(int line, const std::string& what) const {
    throw BvhError(source_ + ":" + std::to_string(line) + ": " + what);
  }

  std::string_view expect_token(const char* what) {
    std::string_view t = next();
    if (t.empty()) fail("file ends where " + std::string(what) + " was expected (truncated file)");
    return t;
  }
  void expect(std::string_view keyword) {
    std::string_view t = next();
    if (t.empty()) fail("file ends where '" + std::string(keyword) + "' was expected (truncated file)");
    if (t != keyword) fail("expected '" + std::string(keyword) + "', found '" + std::string(t) + "'");
  }
  double number(const char* what) {
    std::string_view t = expect_token(what);
    double v = 0;
    if (!parse_double(t, v)) fail("expected a number for " + std::string(what) + ", found '" + std::string(t) + "'");
    return v;
  }
  long integer(const char* what) {
    std::string_view t = expect_token(what);
    long v = 0;
    const char* b = t.data();
    const char* e = t.data() + t.size();
    auto [p, ec] = std::from_chars(b, e, v);
    if (ec != std::errc() || p != e)
      fail("expected an integer for " + std::string(what) + ", found '" + std::string(t) + "'");
    return v;
  }

  // Finite decimal number (accepts a leading '+' and forms like ".5", "-.0083").
  static bool parse_double(std::string_view t, double& v) {
    if (!t.empty() && t[0] == '+') t.remove_prefix(1);
    if (t.empty()) return false;
    const char* b = t.data();
    const char* e = t.data() + t.size();
    auto [p, ec] = std::from_chars(b, e, v, std::chars_format::general);
    return ec == std::errc() && p == e && std::isfinite(v);
  }

 private:
  static bool is_space(char c) { return c == ' ' || c == '\t' || c == '\n' || c == '\r' || c == '\f' || c == '\v'; }
  void skip_space() {
    while (pos_ < text_.size() && is_space(text_[pos_])) {
      if (text_[pos_] == '\n') ++line_;
      ++pos_;
    }
  }

  std::string_view text_;
  const std::string& source_;
  size_t pos_ = 0;
  int line_ = 1;
  int token_line_ = 1;
  int last_token_line_ = 1;
};

bool channel_from_name(std::string_view s, BvhChannel& c) {
  static const char* names[] = {"Xposition", "Yposition", "Zposition", "Xrotation", "Yrotation", "Zrotation"};
  for (int i = 0; i < 6; ++i) {
    // BVH files in the wild differ in case ("XPOSITION", "xrotation").
    if (s.size() == std::char_traits<char>::length(names[i]) &&
        std::equal(s.begin(), s.end(), names[i], [](char a, char b) {
          return std::tolower(static_cast<unsigned char>(a)) == std::tolower(static_cast<unsigned char>(b));
        })) {
      c = static_cast<BvhChannel>(i);
      return true;
    }
  }
  return false;
}

void append_number(std::string& out, double v) {
  char buf[64];
  if (v == 0) v = 0;  // no "-0"
  auto [p, ec] = std::to_chars(buf, buf + sizeof(buf), v);
  out.append(buf, p);
}

}  // namespace

const char* bvh_channel_name(BvhChannel c) {
  static const char* names[] = {"Xposition", "Yposition", "Zposition", "Xrotation", "Yrotation", "Zrotation"};
  return names[static_cast<int>(c)];
}

int Bvh::find_joint(const std::string& name) const {
  for (size_t i = 0; i < joints.size(); ++i)
    if (joints[i].name == name) return static_cast<int>(i);
  return -1;
}

std::vector<int> Bvh::children(int joint) const {
  std::vector<int> c;
  for (size_t i = 0; i < joints.size(); ++i)
    if (joints[i].parent == joint) c.push_back(static_cast<int>(i));
  return c;
}

Bvh parse_bvh(std::string_view text, const std::string& source_name) {
  Tokenizer tok(text, source_name);
  Bvh bvh;
  bvh.source = source_name;
  tok.expect("HIERARCHY");

  // Explicit stack of open blocks: a joint index, or -2 for an End Site.
  std::vector<int> open;
  std::string_view t = tok.expect_token("'ROOT'");
  if (t != "ROOT") tok.fail("expected 'ROOT', found '" + std::string(t) + "'");
  // Reads "<name> { OFFSET x y z CHANNELS n ..." for a ROOT or JOINT keyword already consumed.
  auto read_joint_header = [&](int parent) {
    BvhJoint j;
    j.parent = parent;
    std::string_view name = tok.rest_of_line();
    // "JOINT name {" on one line: the brace is not part of the name.
    const bool brace_on_line = !name.empty() && name.back() == '{';
    if (brace_on_line) {
      name.remove_suffix(1);
      while (!name.empty() && (name.back() == ' ' || name.back() == '\t')) name.remove_suffix(1);
    }
    if (name.empty()) tok.fail("joint without a name");
    j.name = std::string(name);
    if (bvh.find_joint(j.name) >= 0) tok.fail("duplicate joint name '" + j.name + "'");
    if (!brace_on_line) tok.expect("{");
    tok.expect("OFFSET");
    for (int a = 0; a < 3; ++a) j.offset[a] = tok.number("OFFSET");
    // CHANNELS is optional in some exporters for joints without motion.
    if (tok.peek() == "CHANNELS") {
      tok.next();
      const long n = tok.integer("the channel count");
      if (n < 0 || n > 6) tok.fail("CHANNELS count must be 0..6, found " + std::to_string(n));
      for (long c = 0; c < n; ++c) {
        std::string_view cn = tok.expect_token("a channel name");
        BvhChannel ch;
        if (!channel_from_name(cn, ch))
          tok.fail("unknown channel '" + std::string(cn) + "' (expected Xposition..Zrotation)");
        if (std::find(j.channels.begin(), j.channels.end(), ch) != j.channels.end())
          tok.fail("channel '" + std::string(cn) + "' listed twice for joint '" + j.name + "'");
        j.channels.push_back(ch);
      }
    }
    j.channel_offset = bvh.num_channels;
    bvh.num_channels += static_cast<int>(j.channels.size());
    bvh.joints.push_back(std::move(j));
    open.push_back(static_cast<int>(bvh.joints.size()) - 1);
  };
  read_joint_header(-1);

  while (!open.empty()) {
    std::string_view k = tok.expect_token("'JOINT', 'End Site' or '}'");
    if (k == "}") {
      open.pop_back();
    } else if (k == "JOINT") {
      if (open.back() < 0) tok.fail("JOINT inside an End Site block");
      read_joint_header(open.back());
    } else if (k == "End") {
      if (open.back() < 0) tok.fail("End Site inside an End Site block");
      tok.expect("Site");
      tok.expect("{");
      tok.expect("OFFSET");
      Eigen::Vector3d o;
      for (int a = 0; a < 3; ++a) o[a] = tok.number("End Site OFFSET");
      bvh.joints[open.back()].end_sites.push_back(o);
      open.push_back(-2);
    } else if (k == "ROOT") {
      tok.fail("a second ROOT inside the hierarchy (missing '}'?)");
    } else if (k == "MOTION") {
      tok.fail("MOTION before the hierarchy was closed (missing '}')");
    } else {
      tok.fail("expected 'JOINT', 'End Site' or '}', found '" + std::string(k) + "'");
    }
  }

  std::string_view m = tok.expect_token("'MOTION'");
  if (m == "ROOT") tok.fail("more than one ROOT hierarchy is not supported");
  if (m != "MOTION") tok.fail("expected 'MOTION' after the hierarchy, found '" + std::string(m) + "'");
  tok.expect("Frames:");
  const long frames = tok.integer("the frame count");
  if (frames < 0) tok.fail("negative frame count " + std::to_string(frames));
  tok.expect("Frame");
  tok.expect("Time:");
  bvh.frame_time = tok.number("the frame time");
  if (!(bvh.frame_time > 0)) tok.fail("frame time must be positive");

  // One frame per line with exactly num_channels numbers. Storage grows with what is read,
  // never with the declared count.
  const int nc = bvh.num_channels;
  for (long f = 0; f < frames && nc > 0; ++f) {
    if (tok.at_end()) {
      tok.fail_at(tok.last_token_line(), "file ends after " + std::to_string(f) + " of " + std::to_string(frames) +
                                          " frames (truncated file)");
    }
    const int line = tok.current_line();
    for (int c = 0; c < nc; ++c) {
      if (tok.at_end() || tok.current_line() != line) {
        tok.fail_at(line, "frame " + std::to_string(f) + " has " + std::to_string(c) + " values, expected " +
                              std::to_string(nc));
      }
      std::string_view v = tok.next();
      double x = 0;
      if (!Tokenizer::parse_double(v, x))
        tok.fail("frame " + std::to_string(f) + ": expected a number, found '" + std::string(v) + "'");
      bvh.values.push_back(x);
    }
    if (!tok.at_end() && tok.current_line() == line) {
      tok.fail_at(line, "frame " + std::to_string(f) + " has more than the " + std::to_string(nc) + " values expected");
    }
  }
  if (!tok.at_end()) {
    tok.next();
    tok.fail("unexpected data after the " + std::to_string(frames) + " declared frames");
  }
  bvh.num_frames = static_cast<int>(frames);
  return bvh;
}

Bvh read_bvh(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  if (!in) throw BvhError(path + ": cannot open the file");
  std::ostringstream ss;
  ss << in.rdbuf();
  if (in.bad()) throw BvhError(path + ": read error");
  return parse_bvh(ss.str(), path);
}

std::string format_bvh(const Bvh& bvh) {
  std::string out;
  out.reserve(256 + static_cast<size_t>(bvh.values.size()) * 12);
  out += "HIERARCHY\n";
  const int n = static_cast<int>(bvh.joints.size());
  std::vector<std::vector<int>> children(n);
  for (int j = 0; j < n; ++j)
    if (bvh.joints[j].parent >= 0) children[bvh.joints[j].parent].push_back(j);
  auto indent = [&](int depth) { out.append(static_cast<size_t>(depth), '\t'); };
  auto offset_line = [&](const Eigen::Vector3d& o, int depth) {
    indent(depth);
    out += "OFFSET";
    for (int a = 0; a < 3; ++a) {
      out += ' ';
      append_number(out, o[a]);
    }
    out += '\n';
  };
  // Depth-first, iterative; children listed in index order reproduces the file order.
  std::function<void(int, int)> write_joint = [&](int j, int depth) {
    const BvhJoint& jt = bvh.joints[j];
    indent(depth);
    out += (jt.parent < 0 ? "ROOT " : "JOINT ") + jt.name + "\n";
    indent(depth);
    out += "{\n";
    offset_line(jt.offset, depth + 1);
    indent(depth + 1);
    out += "CHANNELS " + std::to_string(jt.channels.size());
    for (BvhChannel c : jt.channels) out += std::string(" ") + bvh_channel_name(c);
    out += '\n';
    for (int c : children[j]) write_joint(c, depth + 1);
    for (const auto& e : jt.end_sites) {
      indent(depth + 1);
      out += "End Site\n";
      indent(depth + 1);
      out += "{\n";
      offset_line(e, depth + 2);
      indent(depth + 1);
      out += "}\n";
    }
    indent(depth);
    out += "}\n";
  };
  for (int j = 0; j < n; ++j)
    if (bvh.joints[j].parent < 0) write_joint(j, 0);
  out += "MOTION\nFrames: " + std::to_string(bvh.num_frames) + "\nFrame Time: ";
  append_number(out, bvh.frame_time);
  out += '\n';
  for (int f = 0; f < bvh.num_frames; ++f) {
    const double* row = bvh.frame(f);
    for (int c = 0; c < bvh.num_channels; ++c) {
      if (c) out += ' ';
      append_number(out, row[c]);
    }
    out += '\n';
  }
  return out;
}

void write_bvh(const Bvh& bvh, const std::string& path) {
  std::ofstream out(path, std::ios::binary);
  if (!out) throw BvhError(path + ": cannot open the file for writing");
  const std::string text = format_bvh(bvh);
  out.write(text.data(), static_cast<std::streamsize>(text.size()));
  if (!out) throw BvhError(path + ": write error");
}

// t = offset with position channels substituted; R = prod over rotation channels in order
void bvh_local_transform(const Bvh& bvh, int joint, const double* frame_row, Eigen::Vector3d& translation,
                         Eigen::Quaterniond& rotation) {
  const BvhJoint& j = bvh.joints[joint];
  translation = j.offset;
  rotation = Eigen::Quaterniond::Identity();
  for (size_t c = 0; c < j.channels.size(); ++c) {
    const double v = frame_row ? frame_row[j.channel_offset + c] : 0.0;
    const BvhChannel ch = j.channels[c];
    if (is_rotation(ch)) {
      rotation = rotation * Eigen::Quaterniond(Eigen::AngleAxisd(v * kDegToRad, Eigen::Vector3d::Unit(channel_axis(ch))));
    } else if (frame_row) {
      translation[channel_axis(ch)] = v;
    }
  }
  rotation.normalize();
}

// p_j = p_parent + R_parent t_j, R_j = R_parent R_local
void bvh_forward_kinematics(const Bvh& bvh, const double* frame_row, std::vector<Eigen::Vector3d>& position,
                            std::vector<Eigen::Quaterniond>& rotation) {
  const size_t n = bvh.joints.size();
  position.resize(n);
  rotation.resize(n);
  for (size_t j = 0; j < n; ++j) {
    Eigen::Vector3d t;
    Eigen::Quaterniond r;
    bvh_local_transform(bvh, static_cast<int>(j), frame_row, t, r);
    const int p = bvh.joints[j].parent;
    if (p < 0) {
      position[j] = t;
      rotation[j] = r;
    } else {
      position[j] = position[p] + rotation[p] * t;
      rotation[j] = rotation[p] * r;
    }
  }
}

// Tree diameter with edge weights |offset| (end sites count as leaves).
double bvh_skeleton_extent(const Bvh& bvh) {
  const int n = static_cast<int>(bvh.joints.size());
  std::vector<double> down(n, 0.0);  // longest path from joint j down to a leaf below it
  double best = 0;
  for (int j = n - 1; j >= 0; --j) {  // children have larger indices
    double first = 0, second = 0;
    auto consider = [&](double len) {
      if (len > first) {
        second = first;
        first = len;
      } else if (len > second) {
        second = len;
      }
    };
    for (const auto& e : bvh.joints[j].end_sites) consider(e.norm());
    for (int c = j + 1; c < n; ++c)
      if (bvh.joints[c].parent == j) consider(down[c] + bvh.joints[c].offset.norm());
    down[j] = first;
    best = std::max(best, first + second);
  }
  return best;
}

double infer_bvh_metres_per_unit(const Bvh& bvh) {
  const double extent = bvh_skeleton_extent(bvh);
  if (extent > 1000.0) return 0.001;            // millimetres
  if (extent > 100.0) return 0.01;              // centimetres
  if (extent > 55.0) return kInchMetres;        // a human in inches (about 83)
  if (extent > 15.0) return kCmuMetresPerUnit;  // a human in CMU ASF units (about 38 units)
  if (extent > 3.0) return 0.01;                // a small skeleton in centimetres
  return 1.0;
}

std::string describe_bvh_units_inference(const Bvh& bvh) {
  const double extent = bvh_skeleton_extent(bvh);
  const char* band = extent > 1000.0 ? "over 1000 -> mm"
                     : extent > 100.0 ? "100-1000 -> cm"
                     : extent > 55.0  ? "55-100 -> inches"
                     : extent > 15.0  ? "15-55 -> CMU units"
                     : extent > 3.0   ? "3-15 -> cm"
                                      : "up to 3 -> m";
  char buf[160];
  std::snprintf(buf, sizeof(buf), "%s (skeleton extent %.4g units: %s)", bvh_units_name(infer_bvh_metres_per_unit(bvh)).c_str(),
                extent, band);
  return buf;
}

namespace {

// A frame row of the rest pose: position channels = the offsets (so joints keep their bones),
// rotations zero.
std::vector<double> bvh_rest_row(const Bvh& bvh) {
  std::vector<double> row(static_cast<size_t>(bvh.num_channels), 0.0);
  for (const BvhJoint& j : bvh.joints)
    for (size_t c = 0; c < j.channels.size(); ++c)
      if (!is_rotation(j.channels[c])) row[j.channel_offset + c] = j.offset[channel_axis(j.channels[c])];
  return row;
}

double median(std::vector<double> v) {
  if (v.empty()) return 0;
  std::nth_element(v.begin(), v.begin() + v.size() / 2, v.end());
  return v[v.size() / 2];
}

}  // namespace

BvhUpAxisGuess infer_bvh_up_axis(const Bvh& bvh) {
  BvhUpAxisGuess g;
  std::vector<int> frames;
  const int S = std::min(bvh.num_frames, 64);
  for (int i = 0; i < S; ++i) frames.push_back(S == 1 ? 0 : int((int64_t(i) * (bvh.num_frames - 1)) / (S - 1)));
  g.frames = S;
  // The body: the subtree of the first joint with two or more children (Bandai's joint_Root, a
  // floor-level parent of Hips, stays behind while the body walks away from it).
  const int nj = static_cast<int>(bvh.joints.size());
  int body = 0;
  for (int j = 0; j < nj; ++j)
    if (bvh.children(j).size() >= 2) {
      body = j;
      break;
    }
  std::vector<char> in_body(nj, 0);
  for (int j = 0; j < nj; ++j) in_body[j] = j == body || (bvh.joints[j].parent >= 0 && in_body[bvh.joints[j].parent]);
  const std::vector<double> rest = bvh_rest_row(bvh);
  std::vector<double> ey, ez;
  std::vector<Eigen::Vector3d> pos;
  std::vector<Eigen::Quaterniond> rot;
  Eigen::Vector3d root_lo = Eigen::Vector3d::Constant(1e300), root_hi = Eigen::Vector3d::Constant(-1e300);
  for (int k = 0; k < std::max(S, 1); ++k) {
    bvh_forward_kinematics(bvh, S == 0 ? rest.data() : bvh.frame(frames[k]), pos, rot);
    Eigen::Vector3d lo = Eigen::Vector3d::Constant(1e300), hi = Eigen::Vector3d::Constant(-1e300);
    for (size_t j = 0; j < pos.size(); ++j) {
      if (!in_body[j]) continue;
      lo = lo.cwiseMin(pos[j]), hi = hi.cwiseMax(pos[j]);
      for (const Eigen::Vector3d& e : bvh.joints[j].end_sites) {
        const Eigen::Vector3d p = pos[j] + rot[j] * e;
        lo = lo.cwiseMin(p), hi = hi.cwiseMax(p);
      }
    }
    ey.push_back(hi.y() - lo.y());
    ez.push_back(hi.z() - lo.z());
    if (!pos.empty()) root_lo = root_lo.cwiseMin(pos[body]), root_hi = root_hi.cwiseMax(pos[body]);
  }
  g.extent_y = median(ey);
  g.extent_z = median(ez);
  if (!pos.empty()) {
    g.travel_y = root_hi.y() - root_lo.y();
    g.travel_z = root_hi.z() - root_lo.z();
  }
  if (g.extent_z > 1.25 * g.extent_y) {
    g.axis = 'z', g.rule = 1;
  } else if (g.extent_y > 1.25 * g.extent_z) {
    g.axis = 'y', g.rule = 1;
  } else {
    const double body = std::max(g.extent_y, g.extent_z);
    const double lo = std::min(g.travel_y, g.travel_z), hi = std::max(g.travel_y, g.travel_z);
    if (hi > 2 * lo && hi > 0.5 * body) {
      g.axis = g.travel_y < g.travel_z ? 'y' : 'z', g.rule = 2;
    } else {
      g.axis = 'y', g.rule = 3;
    }
  }
  return g;
}

std::string BvhUpAxisGuess::describe() const {
  char buf[240];
  const std::string over = frames > 0 ? "median of " + std::to_string(frames) + " frames" : std::string("rest pose");
  if (rule == 1)
    std::snprintf(buf, sizeof(buf), "%c (posed extent y %.4g, z %.4g units, %s)", axis, extent_y, extent_z, over.c_str());
  else if (rule == 2)
    std::snprintf(buf, sizeof(buf), "%c (posed extent y %.4g, z %.4g units, too close; root travel y %.4g, z %.4g)", axis,
                  extent_y, extent_z, travel_y, travel_z);
  else
    std::snprintf(buf, sizeof(buf), "y, ambiguous (posed extent y %.4g, z %.4g units, root travel y %.4g, z %.4g): the BVH convention",
                  extent_y, extent_z, travel_y, travel_z);
  return buf;
}

std::string bvh_units_name(double metres_per_unit) {
  if (metres_per_unit == 1.0) return "metres";
  if (metres_per_unit == 0.01) return "centimetres";
  if (metres_per_unit == 0.001) return "millimetres";
  if (metres_per_unit == kInchMetres) return "inches";
  if (metres_per_unit == kCmuMetresPerUnit) return "CMU units (0.05644 m)";
  char buf[64];
  std::snprintf(buf, sizeof(buf), "%g m per unit", metres_per_unit);
  return buf;
}

}  // namespace mf::kin
