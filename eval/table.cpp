// Table 1 as Markdown and JSON (see table.h).
#include "eval/table.h"

#include <cmath>
#include <cstdio>
#include <fstream>
#include <functional>
#include <limits>
#include <stdexcept>

#include "kinematics/formats/json_file.h"

namespace mf::eval {

namespace {

nlohmann::json number(double v) { return std::isfinite(v) ? nlohmann::json(v) : nlohmann::json(nullptr); }

double read_number(const nlohmann::json& j, const char* key, const std::string& where) {
  if (!j.contains(key)) throw std::runtime_error(where + ": field '" + key + "' is missing");
  const auto& v = j.at(key);
  if (v.is_null()) return std::numeric_limits<double>::quiet_NaN();
  if (!v.is_number()) throw std::runtime_error(where + ": field '" + key + "': expected a number or null");
  return v.get<double>();
}

double read_optional_number(const nlohmann::json& j, const char* key, const std::string& where) {
  return j.contains(key) ? read_number(j, key, where) : std::numeric_limits<double>::quiet_NaN();
}

int64_t read_count(const nlohmann::json& j, const char* key, const std::string& where) {
  if (!j.contains(key) || !j.at(key).is_number_integer())
    throw std::runtime_error(where + ": field '" + key + "': expected an integer");
  return j.at(key).get<int64_t>();
}

std::string cell(double v, int decimals) {
  if (!std::isfinite(v)) return "—";
  char buf[64];
  std::snprintf(buf, sizeof buf, "%.*f", decimals, v);
  return buf;
}

}  // namespace

nlohmann::json table_to_json(const EvalTable& t) {
  nlohmann::json rows = nlohmann::json::array();
  for (const TableRow& r : t.rows) {
    nlohmann::json m = nlohmann::json::object();
    for (const auto& [cat, c] : r.metrics) {
      m[cat] = {{"fid", number(c.fid)},       {"div", number(c.div)},     {"ali", number(c.ali)},
                {"nat", number(c.nat)},       {"clips", c.clips},         {"windows", c.windows},
                {"frames", c.frames},         {"slide", c.slide},         {"penetration", c.penetration},
                {"jerk", c.jerk},             {"joint_limit", c.joint_limit}};
      nlohmann::json fe = nlohmann::json::array();
      for (double v : c.ali_feature_error) fe.push_back(number(v));
      m[cat]["ali_feature_error"] = fe;
      m[cat]["jerk_p50"] = number(c.jerk_p50), m[cat]["jerk_p99"] = number(c.jerk_p99);
      m[cat]["jerk_p50_distal"] = number(c.jerk_p50_distal), m[cat]["jerk_p99_distal"] = number(c.jerk_p99_distal);
      m[cat]["jerk_p50_proximal"] = number(c.jerk_p50_proximal);
      m[cat]["jerk_p99_proximal"] = number(c.jerk_p99_proximal);
      m[cat]["speed_source"] = number(c.speed_source), m[cat]["speed"] = number(c.speed);
      m[cat]["speed_ratio"] = number(c.speed_ratio), m[cat]["speed_corr"] = number(c.speed_corr);
      m[cat]["field_penetration"] = number(c.field_penetration);
      m[cat]["field_penetration_max_m"] = number(c.field_penetration_max);
      m[cat]["field_slide"] = number(c.field_slide), m[cat]["field_slide_max_m"] = number(c.field_slide_max);
      m[cat]["field_contact_kept"] = number(c.field_contact_kept);
      m[cat]["field_joint_limit"] = number(c.field_joint_limit);
      m[cat]["field_joint_velocity"] = number(c.field_joint_velocity);
      m[cat]["field_joint_speed_max"] = number(c.field_joint_speed_max);
      m[cat]["field_self_collision"] = number(c.field_self_collision);
    }
    rows.push_back({{"method", r.method}, {"target", r.target}, {"metrics", m}});
  }
  return {{"format", "moreflow-eval"}, {"version", 1},          {"condition", t.condition},
          {"guidance", t.guidance},    {"seed", t.seed},        {"categories", t.categories},
          {"meta", t.meta},            {"rows", rows}};
}

EvalTable table_from_json(const nlohmann::json& j, const std::string& origin) {
  if (!j.is_object() || j.value("format", "") != "moreflow-eval")
    throw std::runtime_error(origin + ": field 'format': expected \"moreflow-eval\"");
  if (j.value("version", 0) != 1) throw std::runtime_error(origin + ": field 'version': expected 1");
  EvalTable t;
  try {
    t.condition = j.at("condition").get<std::string>();
    t.guidance = j.at("guidance").get<double>();
    t.seed = j.at("seed").get<uint64_t>();
    t.categories = j.at("categories").get<std::vector<std::string>>();
    t.meta = j.value("meta", nlohmann::json::object());
  } catch (const nlohmann::json::exception& e) {
    throw std::runtime_error(origin + ": " + e.what());
  }
  if (!j.contains("rows") || !j.at("rows").is_array()) throw std::runtime_error(origin + ": field 'rows': expected an array");
  size_t i = 0;
  for (const auto& r : j.at("rows")) {
    const std::string where = origin + ": rows[" + std::to_string(i++) + "]";
    TableRow row;
    if (!r.contains("method") || !r.at("method").is_string() || !r.contains("target") || !r.at("target").is_string())
      throw std::runtime_error(where + ": fields 'method' and 'target': expected strings");
    row.method = r.at("method").get<std::string>();
    row.target = r.at("target").get<std::string>();
    if (!r.contains("metrics") || !r.at("metrics").is_object()) throw std::runtime_error(where + ": field 'metrics': expected an object");
    for (const auto& [cat, m] : r.at("metrics").items()) {
      const std::string w = where + ".metrics." + cat;
      CategoryMetrics c;
      c.fid = read_number(m, "fid", w);
      c.div = read_number(m, "div", w);
      c.ali = read_number(m, "ali", w);
      c.nat = read_number(m, "nat", w);
      c.clips = read_count(m, "clips", w);
      c.windows = read_count(m, "windows", w);
      c.frames = read_count(m, "frames", w);
      c.slide = read_count(m, "slide", w);
      c.penetration = read_count(m, "penetration", w);
      c.jerk = read_count(m, "jerk", w);
      c.joint_limit = read_count(m, "joint_limit", w);
      // optional (tables written before the jerk percentiles): absent -> NaN
      c.jerk_p50 = read_optional_number(m, "jerk_p50", w), c.jerk_p99 = read_optional_number(m, "jerk_p99", w);
      c.jerk_p50_distal = read_optional_number(m, "jerk_p50_distal", w);
      c.jerk_p99_distal = read_optional_number(m, "jerk_p99_distal", w);
      c.jerk_p50_proximal = read_optional_number(m, "jerk_p50_proximal", w);
      c.jerk_p99_proximal = read_optional_number(m, "jerk_p99_proximal", w);
      c.speed_source = read_optional_number(m, "speed_source", w), c.speed = read_optional_number(m, "speed", w);
      c.speed_ratio = read_optional_number(m, "speed_ratio", w), c.speed_corr = read_optional_number(m, "speed_corr", w);
      // optional (tables written before the field metrics)
      c.field_penetration = read_optional_number(m, "field_penetration", w);
      c.field_penetration_max = read_optional_number(m, "field_penetration_max_m", w);
      c.field_slide = read_optional_number(m, "field_slide", w);
      c.field_slide_max = read_optional_number(m, "field_slide_max_m", w);
      c.field_contact_kept = read_optional_number(m, "field_contact_kept", w);
      c.field_joint_limit = read_optional_number(m, "field_joint_limit", w);
      c.field_joint_velocity = read_optional_number(m, "field_joint_velocity", w);
      c.field_joint_speed_max = read_optional_number(m, "field_joint_speed_max", w);
      c.field_self_collision = read_optional_number(m, "field_self_collision", w);
      if (m.contains("ali_feature_error")) {
        if (!m.at("ali_feature_error").is_array()) throw std::runtime_error(w + ": field 'ali_feature_error': expected an array");
        for (const auto& v : m.at("ali_feature_error"))
          c.ali_feature_error.push_back(v.is_number() ? v.get<double>() : std::numeric_limits<double>::quiet_NaN());
      }
      row.metrics[cat] = c;
    }
    t.rows.push_back(std::move(row));
  }
  return t;
}

void write_table_json(const EvalTable& table, const std::string& path) {
  const std::string tmp = path + ".tmp";
  {
    std::ofstream out(tmp);
    if (!out) throw std::runtime_error(path + ": cannot open for writing");
    out << table_to_json(table).dump(2) << "\n";
    if (!out) throw std::runtime_error(path + ": write failed");
  }
  if (std::rename(tmp.c_str(), path.c_str()) != 0) throw std::runtime_error(path + ": cannot rename " + tmp + " onto it");
}

EvalTable read_table_json(const std::string& path) {
  return table_from_json(kin::read_json_file(path, "the eval table"), path);
}

std::string category_label(const std::string& c) {
  if (c == "locomotion") return "Loco.";
  if (c == "upper-body") return "Upper.";
  return c.empty() ? "(untagged)" : c;
}

namespace {

// One Markdown table: | Method | Target | then, per category, a column per title ("Loco. FID");
// each row's cells for a category from `cells` (one per title), "—" where the row lacks it.
std::string category_table(const EvalTable& t, const std::vector<std::string>& titles,
                           const std::function<std::vector<std::string>(const CategoryMetrics&)>& cells) {
  std::string s = "| Method | Target |";
  std::string rule = "|---|---|";
  for (const std::string& c : t.categories) {
    const std::string l = category_label(c);
    for (const std::string& title : titles) s += " " + l + " " + title + " |", rule += "--:|";
  }
  s += "\n" + rule + "\n";
  for (const TableRow& r : t.rows) {
    s += "| " + r.method + " | " + r.target + " |";
    for (const std::string& c : t.categories) {
      auto it = r.metrics.find(c);
      if (it == r.metrics.end()) {
        for (size_t k = 0; k < titles.size(); ++k) s += " — |";
        continue;
      }
      for (const std::string& v : cells(it->second)) s += " " + v + " |";
    }
    s += "\n";
  }
  return s;
}

}  // namespace

std::string table_markdown(const EvalTable& t) {
  return category_table(t, {"FID", "DIV", "ALI", "NAT"}, [](const CategoryMetrics& m) {
    return std::vector<std::string>{cell(m.fid, 3), cell(m.div, 3), cell(m.ali, 3), cell(m.nat, 1)};
  });
}

std::string jerk_markdown(const EvalTable& t) {
  auto pair = [](double a, double b) { return cell(a, 0) + " / " + cell(b, 0); };
  return category_table(t, {"jerk p50 / p99", "distal p50 / p99", "proximal p50 / p99", "frames > threshold"},
                        [&](const CategoryMetrics& m) {
                          const double share = m.frames ? 100.0 * double(m.jerk) / double(m.frames)
                                                        : std::numeric_limits<double>::quiet_NaN();
                          return std::vector<std::string>{pair(m.jerk_p50, m.jerk_p99),
                                                          pair(m.jerk_p50_distal, m.jerk_p99_distal),
                                                          pair(m.jerk_p50_proximal, m.jerk_p99_proximal),
                                                          cell(share, 1) + " %"};
                        });
}

std::string coverage_text(const EvalTable& t) {
  std::string out;
  if (!t.meta.contains("targets")) return out;
  for (const nlohmann::json& target : t.meta.at("targets")) {
    const nlohmann::json cov = target.value("coverage", nlohmann::json());
    if (!cov.is_object()) continue;
    std::string line = target.value("character", std::string("?")) + ":";
    for (const std::string& cat : t.categories) {
      if (!cov.contains(cat)) continue;
      const nlohmann::json& c = cov.at(cat);
      char buf[96];
      auto value = [&](const char* key) { return c.at(key).is_number() ? c.at(key).get<double>() : std::nan(""); };
      std::snprintf(buf, sizeof buf, " %s %.1f %% (median %.2f sigma),", category_label(cat).c_str(), 100 * value("share"),
                    value("median_distance_sigma"));
      line += buf;
    }
    if (line.back() == ',') line.pop_back();
    out += line + "\n";
  }
  return out;
}

std::string speed_markdown(const EvalTable& t) {
  return category_table(t, {"speed (m/s)", "speed ratio", "speed corr."}, [](const CategoryMetrics& m) {
    return std::vector<std::string>{cell(m.speed, 2), cell(m.speed_ratio, 2), cell(m.speed_corr, 2)};
  });
}

std::string field_markdown(const EvalTable& t) {
  // a NaN share whose row has other field values is n/a for the character; all NaN: absent
  auto share = [](double v, bool present) { return std::isfinite(v) ? cell(v, 1) : present ? "n/a" : "—"; };
  return category_table(t, {"pen. % / max cm", "slide % / max cm", "contact kept %", "joint limit %",
                            "joint vel. % / max rad/s", "self-coll. %"},
                        [&](const CategoryMetrics& m) {
                          const bool present = std::isfinite(m.field_penetration);
                          return std::vector<std::string>{
                              cell(m.field_penetration, 1) + " / " + cell(100 * m.field_penetration_max, 1),
                              cell(m.field_slide, 1) + " / " + cell(100 * m.field_slide_max, 1),
                              cell(m.field_contact_kept, 1),
                              share(m.field_joint_limit, present),
                              share(m.field_joint_velocity, present) + " / " + cell(m.field_joint_speed_max, 1),
                              share(m.field_self_collision, present)};
                        });
}

std::string feature_error_markdown(const EvalTable& t, const std::vector<std::string>& columns) {
  return category_table(t, columns, [&](const CategoryMetrics& m) {
    std::vector<std::string> cells;
    for (size_t j = 0; j < columns.size(); ++j)
      cells.push_back(j < m.ali_feature_error.size() ? cell(m.ali_feature_error[j], 2) : "—");
    return cells;
  });
}

}  // namespace mf::eval
