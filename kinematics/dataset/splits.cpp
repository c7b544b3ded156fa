// Splits (ratio and name lists), the --split option and category CSVs (see splits.h).
#include "kinematics/dataset/splits.h"

#include <algorithm>
#include <charconv>
#include <cmath>
#include <filesystem>
#include <fstream>
#include <set>
#include <stdexcept>

#include "core/rng.h"

namespace mf::kin {

namespace {

std::string trim(const std::string& s) {
  size_t a = 0, b = s.size();
  while (a < b && (s[a] == ' ' || s[a] == '\t' || s[a] == '\r' || s[a] == '\n')) ++a;
  while (b > a && (s[b - 1] == ' ' || s[b - 1] == '\t' || s[b - 1] == '\r' || s[b - 1] == '\n')) --b;
  return s.substr(a, b - a);
}

bool looks_like_path(const std::string& s) {
  if (s.find('/') != std::string::npos || s.find('\\') != std::string::npos) return true;
  const std::string ext = std::filesystem::path(s).extension().string();
  return ext == ".bvh" || ext == ".BVH" || ext == ".csv" || ext == ".CSV";
}

// Splits one CSV line on commas; double-quoted fields may hold commas and "" for a quote.
std::vector<std::string> split_csv_line(const std::string& line) {
  std::vector<std::string> out;
  std::string cur;
  bool quoted = false;
  for (size_t i = 0; i < line.size(); ++i) {
    const char c = line[i];
    if (quoted) {
      if (c == '"' && i + 1 < line.size() && line[i + 1] == '"') {
        cur += '"';
        ++i;
      } else if (c == '"') {
        quoted = false;
      } else {
        cur += c;
      }
    } else if (c == '"') {
      quoted = true;
    } else if (c == ',') {
      out.push_back(trim(cur));
      cur.clear();
    } else {
      cur += c;
    }
  }
  out.push_back(trim(cur));
  return out;
}

const char* list_name(SplitPart p) {
  switch (p) {
    case SplitPart::Source: return "source";
    case SplitPart::Target: return "target";
    case SplitPart::Eval: return "eval";
    default: return "?";
  }
}

}  // namespace

const char* split_part_name(SplitPart part) {
  switch (part) {
    case SplitPart::All: return "all";
    case SplitPart::Source: return "source";
    case SplitPart::Target: return "target";
    case SplitPart::Eval: return "eval";
    case SplitPart::Train: return "train";
    case SplitPart::Unassigned: return "unassigned";
  }
  return "?";
}

SplitPart parse_split_part(const std::string& name) {
  for (SplitPart p : {SplitPart::All, SplitPart::Source, SplitPart::Target, SplitPart::Eval, SplitPart::Train,
                      SplitPart::Unassigned})
    if (name == split_part_name(p)) return p;
  throw std::invalid_argument("split part '" + name + "': expected one of all, source, target, eval, train, unassigned");
}

void validate_split(const DatasetSplit& split, const std::string& context) {
  std::map<std::string, SplitPart> seen;
  for (SplitPart part : {SplitPart::Source, SplitPart::Target, SplitPart::Eval}) {
    const auto& list = part == SplitPart::Source ? split.source : part == SplitPart::Target ? split.target : split.eval;
    for (const std::string& n : list) {
      if (n.empty()) throw std::invalid_argument(context + ": the " + std::string(list_name(part)) + " list has an empty name");
      auto [it, inserted] = seen.emplace(n, part);
      if (!inserted) {
        if (it->second == part)
          throw std::invalid_argument(context + ": clip '" + n + "' appears twice in the " + list_name(part) + " list");
        throw std::invalid_argument(context + ": clip '" + n + "' is in both the " + list_name(it->second) + " and the " +
                                    list_name(part) + " list (the lists must be disjoint)");
      }
    }
  }
}

SplitPart split_part_of(const DatasetSplit& split, const std::string& name) {
  auto in = [&](const std::vector<std::string>& v) { return std::find(v.begin(), v.end(), name) != v.end(); };
  if (in(split.source)) return SplitPart::Source;
  if (in(split.target)) return SplitPart::Target;
  if (in(split.eval)) return SplitPart::Eval;
  return SplitPart::Unassigned;
}

DatasetSplit split_by_ratio(const std::vector<ClipTag>& clips, const SplitRatios& r, uint64_t seed, bool stratify) {
  if (!(r.source >= 0) || !(r.target >= 0) || !(r.eval >= 0) || !(r.source + r.target + r.eval > 0) ||
      !std::isfinite(r.source + r.target + r.eval))
    throw std::invalid_argument("split_by_ratio: ratios must be finite, >= 0 and not all 0 (got source " +
                                std::to_string(r.source) + ", target " + std::to_string(r.target) + ", eval " +
                                std::to_string(r.eval) + ")");
  const double sum = r.source + r.target + r.eval;
  const double share_source = r.source / sum, share_eval = r.eval / sum;

  std::vector<ClipTag> sorted = clips;
  std::sort(sorted.begin(), sorted.end(), [](const ClipTag& a, const ClipTag& b) { return a.name < b.name; });
  for (size_t i = 0; i + 1 < sorted.size(); ++i)
    if (sorted[i].name == sorted[i + 1].name)
      throw std::invalid_argument("split_by_ratio: clip '" + sorted[i].name + "' appears twice");
  std::map<std::string, std::vector<std::string>> groups;  // sorted by category
  for (const ClipTag& c : sorted) groups[stratify ? c.category : std::string()].push_back(c.name);

  DatasetSplit s;
  const Rng base(seed);
  uint64_t k = 0;
  for (auto& [category, names] : groups) {
    Rng rng = base.split(k++);
    for (size_t i = names.size(); i > 1; --i) std::swap(names[i - 1], names[rng.below(i)]);
    const size_t n = names.size();
    const size_t n_eval = std::min(n, static_cast<size_t>(std::llround(share_eval * static_cast<double>(n))));
    const size_t n_source =
        std::min(n - n_eval, static_cast<size_t>(std::llround(share_source * static_cast<double>(n))));
    for (size_t i = 0; i < n; ++i) {
      auto& dst = i < n_eval ? s.eval : i < n_eval + n_source ? s.source : s.target;
      dst.push_back(names[i]);
    }
  }
  std::sort(s.source.begin(), s.source.end());
  std::sort(s.target.begin(), s.target.end());
  std::sort(s.eval.begin(), s.eval.end());
  s.method = {{"kind", "ratio"}, {"ratios", {r.source, r.target, r.eval}}, {"seed", seed}, {"stratify", stratify}};
  return s;
}

DatasetSplit split_by_lists(const std::vector<std::string>& clip_names, const SplitLists& lists) {
  const std::set<std::string> known(clip_names.begin(), clip_names.end());
  auto check_known = [&](const std::optional<std::vector<std::string>>& list, const std::string& origin) {
    if (!list) return;
    for (const std::string& n : *list)
      if (!known.count(n))
        throw std::invalid_argument("split_by_lists: " + origin + " names clip '" + n + "', which is not among the " +
                                    std::to_string(known.size()) + " clips");
  };
  check_known(lists.source, lists.source_origin);
  check_known(lists.target, lists.target_origin);
  check_known(lists.eval, lists.eval_origin);

  DatasetSplit s;
  if (lists.source) s.source = *lists.source;
  if (lists.target) s.target = *lists.target;
  if (lists.eval) s.eval = *lists.eval;
  validate_split(s, "split_by_lists (" + lists.source_origin + ", " + lists.target_origin + ", " + lists.eval_origin + ")");
  std::vector<std::string>* rest = !lists.target ? &s.target : !lists.source ? &s.source : nullptr;
  if (rest) {
    std::set<std::string> used(s.source.begin(), s.source.end());
    used.insert(s.target.begin(), s.target.end());
    used.insert(s.eval.begin(), s.eval.end());
    for (const std::string& n : clip_names)
      if (!used.count(n)) {
        rest->push_back(n);
        used.insert(n);
      }
  }
  nlohmann::json files = nlohmann::json::object();
  if (lists.source) files["source"] = lists.source_origin;
  if (lists.target) files["target"] = lists.target_origin;
  if (lists.eval) files["eval"] = lists.eval_origin;
  s.method = {{"kind", "lists"}, {"files", files}};
  return s;
}

std::string clip_name_from_path(const std::string& path) { return std::filesystem::path(path).stem().string(); }

std::vector<ClipTag> tag_clip_files(const std::string& context, const std::vector<std::string>& files,
                                    const CategoryTable& categories, const std::string& default_category,
                                    bool require_category) {
  std::vector<ClipTag> tags;
  std::map<std::string, size_t> first_file;
  for (size_t i = 0; i < files.size(); ++i) {
    const std::string name = clip_name_from_path(files[i]);
    auto [it, inserted] = first_file.emplace(name, i);
    if (!inserted)
      throw std::invalid_argument(context + ": clip name '" + name + "' comes from both '" + files[it->second] +
                                  "' and '" + files[i] + "' (clip names are file stems and must be unique)");
    std::string category = default_category;
    if (auto c = categories.find(name); c != categories.end()) category = c->second;
    else if (require_category)
      throw std::invalid_argument(context + ": clip '" + name + "' (" + files[i] + ") has no category in the category list");
    tags.push_back({name, category});
  }
  return tags;
}

std::vector<std::string> read_name_list(const std::string& path) {
  std::ifstream in(path);
  if (!in) throw std::runtime_error(path + ": cannot open the clip name list");
  std::vector<std::string> names;
  std::map<std::string, int> line_of;
  std::string line;
  int line_no = 0;
  while (std::getline(in, line)) {
    ++line_no;
    std::string t = trim(line);
    if (t.empty() || t[0] == '#') continue;
    if (looks_like_path(t)) t = clip_name_from_path(t);
    auto [it, inserted] = line_of.emplace(t, line_no);
    if (!inserted)
      throw std::runtime_error(path + ":" + std::to_string(line_no) + ": clip '" + t + "' already listed on line " +
                               std::to_string(it->second));
    names.push_back(t);
  }
  if (in.bad()) throw std::runtime_error(path + ": read error");
  return names;
}

SplitRequest parse_split_option(const std::string& text) {
  auto fail = [&](const std::string& what) -> void {
    throw std::invalid_argument("--split '" + text + "': " + what +
                                " (expected ratio=S:T:E[,seed=N][,stratify=0|1] or source=FILE[,target=FILE][,eval=FILE])");
  };
  SplitRequest r;
  if (trim(text).empty()) fail("empty");
  bool have_ratio = false, have_list = false, have_seed = false, have_stratify = false;
  size_t pos = 0;
  while (pos <= text.size()) {
    size_t comma = text.find(',', pos);
    if (comma == std::string::npos) comma = text.size();
    const std::string item = trim(text.substr(pos, comma - pos));
    pos = comma + 1;
    const size_t eq = item.find('=');
    if (eq == std::string::npos) fail("item '" + item + "' is not key=value");
    const std::string key = trim(item.substr(0, eq)), value = trim(item.substr(eq + 1));
    if (value.empty()) fail("item '" + item + "' has no value");
    if (key == "ratio") {
      if (have_ratio) fail("ratio given twice");
      have_ratio = true;
      double v[3];
      size_t p = 0;
      for (int i = 0; i < 3; ++i) {
        size_t colon = value.find(':', p);
        if ((i < 2) != (colon != std::string::npos)) fail("ratio '" + value + "' must be three numbers S:T:E");
        if (colon == std::string::npos) colon = value.size();
        const std::string num = value.substr(p, colon - p);
        const auto res = std::from_chars(num.data(), num.data() + num.size(), v[i]);
        if (res.ec != std::errc() || res.ptr != num.data() + num.size() || !(v[i] >= 0) || !std::isfinite(v[i]))
          fail("ratio '" + value + "': '" + num + "' is not a number >= 0");
        p = colon + 1;
      }
      if (!(v[0] + v[1] + v[2] > 0)) fail("ratio '" + value + "' is all zero");
      r.ratios = {v[0], v[1], v[2]};
    } else if (key == "seed") {
      if (have_seed) fail("seed given twice");
      have_seed = true;
      const auto res = std::from_chars(value.data(), value.data() + value.size(), r.seed);
      if (res.ec != std::errc() || res.ptr != value.data() + value.size()) fail("seed '" + value + "' is not an integer >= 0");
    } else if (key == "stratify") {
      if (have_stratify) fail("stratify given twice");
      have_stratify = true;
      if (value != "0" && value != "1") fail("stratify must be 0 or 1");
      r.stratify = value == "1";
    } else if (key == "source" || key == "target" || key == "eval") {
      auto& slot = key == "source" ? r.source_file : key == "target" ? r.target_file : r.eval_file;
      if (slot) fail(key + " given twice");
      slot = value;
      have_list = true;
    } else {
      fail("unknown key '" + key + "'");
    }
    if (comma == text.size()) break;
  }
  if (have_ratio && have_list) fail("give either ratio=... or list files, not both");
  if (!have_ratio && !have_list) fail("no ratio= and no list file");
  if (have_list && (have_seed || have_stratify)) fail("seed and stratify apply to ratio splits only");
  if (have_list && !r.source_file && !r.target_file) fail("name a source or a target list");
  r.kind = have_ratio ? SplitRequest::Kind::Ratio : SplitRequest::Kind::Lists;
  return r;
}

DatasetSplit make_split(const SplitRequest& request, const std::vector<ClipTag>& clips) {
  switch (request.kind) {
    case SplitRequest::Kind::None: return DatasetSplit{};
    case SplitRequest::Kind::Ratio: return split_by_ratio(clips, request.ratios, request.seed, request.stratify);
    case SplitRequest::Kind::Lists: {
      std::vector<std::string> names;
      for (const ClipTag& c : clips) names.push_back(c.name);
      SplitLists lists;
      if (request.source_file) lists.source = read_name_list(*request.source_file), lists.source_origin = *request.source_file;
      if (request.target_file) lists.target = read_name_list(*request.target_file), lists.target_origin = *request.target_file;
      if (request.eval_file) lists.eval = read_name_list(*request.eval_file), lists.eval_origin = *request.eval_file;
      return split_by_lists(names, lists);
    }
  }
  return DatasetSplit{};
}

CategoryTable read_category_csv(const std::string& path, const std::map<std::string, std::string>& aliases) {
  std::ifstream in(path);
  if (!in) throw std::runtime_error(path + ": cannot open the category list");
  std::string line;
  int line_no = 0;
  std::vector<std::string> header;
  while (std::getline(in, line)) {
    ++line_no;
    if (!trim(line).empty()) {
      header = split_csv_line(line);
      break;
    }
  }
  if (header.empty()) throw std::runtime_error(path + ": empty file (expected a CSV header with a 'category' column)");
  auto column = [&](const char* name) -> int {
    for (size_t i = 0; i < header.size(); ++i)
      if (header[i] == name) return static_cast<int>(i);
    return -1;
  };
  const int category_col = column("category");
  int name_col = column("name");
  if (name_col < 0) name_col = column("clip");
  bool name_is_path = false;
  if (name_col < 0) {
    name_col = column("file");
    if (name_col < 0) name_col = column("path");
    name_is_path = name_col >= 0;
  }
  if (category_col < 0 || name_col < 0)
    throw std::runtime_error(path + ":" + std::to_string(line_no) + ": header has no '" +
                             (category_col < 0 ? "category" : "name") +
                             "' column (expected 'category' and one of 'name', 'clip', 'file', 'path')");
  const size_t need = static_cast<size_t>(std::max(category_col, name_col)) + 1;
  CategoryTable table;
  std::map<std::string, int> line_of;
  while (std::getline(in, line)) {
    ++line_no;
    if (trim(line).empty()) continue;
    const std::vector<std::string> f = split_csv_line(line);
    const std::string where = path + ":" + std::to_string(line_no) + ": ";
    if (f.size() < need)
      throw std::runtime_error(where + std::to_string(f.size()) + " fields, expected at least " + std::to_string(need));
    std::string name = name_is_path ? clip_name_from_path(f[name_col]) : f[name_col];
    std::string tag = f[category_col];
    if (auto a = aliases.find(tag); a != aliases.end()) tag = a->second;
    if (name.empty()) throw std::runtime_error(where + "empty clip name");
    if (tag.empty()) throw std::runtime_error(where + "clip '" + name + "' has an empty category");
    auto [it, inserted] = table.emplace(name, tag);
    if (!inserted && it->second != tag)
      throw std::runtime_error(where + "clip '" + name + "' is tagged '" + tag + "', but line " +
                               std::to_string(line_of[name]) + " tags it '" + it->second + "'");
    line_of.emplace(name, line_no);
  }
  if (in.bad()) throw std::runtime_error(path + ": read error");
  return table;
}

}  // namespace mf::kin
