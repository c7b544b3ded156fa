// The table writer: JSON round trip (NaN as null), the Markdown shape, malformed input named.
#include <doctest/doctest.h>

#include <cmath>
#include <filesystem>
#include <unistd.h>
#include <fstream>

#include "eval/table.h"

using namespace mf::eval;

namespace {
EvalTable sample_table() {
  EvalTable t;
  t.condition = "root-vel";
  t.guidance = 2.0;
  t.seed = 42;
  t.categories = {"locomotion", "upper-body"};
  t.meta = {{"source_dataset", "human.mfd"}};
  TableRow a;
  a.method = "ik";
  a.target = "t1";
  CategoryMetrics m;
  m.fid = 1.25, m.div = 3.5, m.ali = 0.8125, m.nat = 97.5, m.clips = 3, m.windows = 40, m.frames = 600;
  m.slide = 10, m.penetration = 2, m.jerk = 3, m.joint_limit = 0;
  m.ali_feature_error = {0.25, 0.5};
  a.metrics["locomotion"] = m;
  m.ali = std::nan("");
  m.fid = 0.1;
  a.metrics["upper-body"] = m;
  t.rows = {a};
  TableRow b = a;
  b.method = "flow";
  b.metrics.erase("upper-body");
  t.rows.push_back(b);
  return t;
}
}  // namespace

TEST_CASE("table: JSON round-trips with NaN included") {
  const EvalTable t = sample_table();
  const std::string text = table_to_json(t).dump();
  const EvalTable u = table_from_json(nlohmann::json::parse(text), "mem");
  CHECK(u.condition == t.condition);
  CHECK(u.guidance == t.guidance);
  CHECK(u.seed == t.seed);
  CHECK(u.categories == t.categories);
  CHECK(u.meta == t.meta);
  REQUIRE(u.rows.size() == 2);
  CHECK(u.rows[1].metrics.size() == 1);
  const CategoryMetrics& x = u.rows[0].metrics.at("locomotion");
  CHECK(x.fid == 1.25);
  CHECK(x.div == 3.5);
  CHECK(x.ali == 0.8125);
  CHECK(x.nat == 97.5);
  CHECK(x.windows == 40);
  CHECK(x.slide == 10);
  CHECK(x.ali_feature_error == std::vector<double>{0.25, 0.5});
  CHECK(std::isnan(u.rows[0].metrics.at("upper-body").ali));
  CHECK(table_to_json(u) == table_to_json(t));
  const auto path = std::filesystem::temp_directory_path() / ("mf-eval-table-" + std::to_string(::getpid()) + ".json");
  write_table_json(t, path.string());
  CHECK(table_to_json(read_table_json(path.string())) == table_to_json(t));
  std::filesystem::remove(path);
}

TEST_CASE("table: Markdown has one row per method and target") {
  const std::string md = table_markdown(sample_table());
  CHECK(md.find("| Method | Target | Loco. FID | Loco. DIV | Loco. ALI | Loco. NAT | Upper. FID |") == 0);
  CHECK(md.find("| ik | t1 | 1.250 | 3.500 | 0.812 | 97.5 | 0.100 | 3.500 | — | 97.5 |") != std::string::npos);
  CHECK(md.find("| flow | t1 | 1.250 | 3.500 | 0.812 | 97.5 | — | — | — | — |") != std::string::npos);
}

TEST_CASE("table: the jerk percentiles round-trip through JSON and print as their own table") {
  EvalTable t = sample_table();
  CategoryMetrics& m = t.rows[0].metrics.at("locomotion");
  m.jerk_p50 = 415.4, m.jerk_p99 = 2047.0, m.jerk_p50_distal = 500.0, m.jerk_p99_distal = 2500.0;
  m.jerk_p50_proximal = 300.0, m.jerk_p99_proximal = 1500.0;
  m.frames = 200, m.jerk = 3;
  const EvalTable u = table_from_json(table_to_json(t), "t.json");
  CHECK(u.rows[0].metrics.at("locomotion").jerk_p99_distal == 2500.0);
  CHECK(std::isnan(u.rows[0].metrics.at("upper-body").jerk_p50));
  const std::string md = jerk_markdown(t);
  CHECK(md.find("| Method | Target | Loco. jerk p50 / p99 | Loco. distal p50 / p99 |") == 0);
  CHECK(md.find("| 415 / 2047 | 500 / 2500 | 300 / 1500 | 1.5 % |") != std::string::npos);
  // a table written before the fields existed still reads (NaN)
  nlohmann::json j = table_to_json(sample_table());
  j["rows"][0]["metrics"]["locomotion"].erase("jerk_p50");
  CHECK(std::isnan(table_from_json(j, "old.json").rows[0].metrics.at("locomotion").jerk_p50));
}

TEST_CASE("table: the forward-speed columns round-trip through JSON and print as their own table") {
  EvalTable t = sample_table();
  CategoryMetrics& m = t.rows[0].metrics.at("locomotion");
  m.speed_source = 1.25, m.speed = 1.0, m.speed_ratio = 0.8, m.speed_corr = 0.9375;
  const EvalTable u = table_from_json(table_to_json(t), "t.json");
  CHECK(u.rows[0].metrics.at("locomotion").speed_ratio == 0.8);
  CHECK(u.rows[0].metrics.at("locomotion").speed_corr == 0.9375);
  CHECK(std::isnan(u.rows[0].metrics.at("upper-body").speed));
  const std::string md = speed_markdown(t);
  CHECK(md.find("| Method | Target | Loco. speed (m/s) | Loco. speed ratio | Loco. speed corr. |") == 0);
  CHECK(md.find("| ik | t1 | 1.00 | 0.80 | 0.94 | — | — | — |") != std::string::npos);
  nlohmann::json j = table_to_json(sample_table());  // written before the fields existed
  j["rows"][0]["metrics"]["locomotion"].erase("speed_ratio");
  CHECK(std::isnan(table_from_json(j, "old.json").rows[0].metrics.at("locomotion").speed_ratio));
}

TEST_CASE("table: ALI's per-feature error prints one column per condition feature") {
  const std::string md = feature_error_markdown(sample_table(), {"vx", "vy", "vz"});
  CHECK(md.find("| Method | Target | Loco. vx | Loco. vy | Loco. vz | Upper. vx |") == 0);
  CHECK(md.find("| ik | t1 | 0.25 | 0.50 | — | 0.25 | 0.50 | — |") != std::string::npos);  // 2 of 3 errors known
}

TEST_CASE("table: malformed documents name the field") {
  nlohmann::json j = table_to_json(sample_table());
  j["rows"][0]["metrics"]["locomotion"].erase("nat");
  try {
    table_from_json(j, "x.json");
    FAIL("expected a throw");
  } catch (const std::runtime_error& e) {
    CHECK(std::string(e.what()).find("x.json: rows[0].metrics.locomotion: field 'nat'") != std::string::npos);
  }
  CHECK_THROWS_AS(table_from_json(nlohmann::json{{"format", "other"}}, "y.json"), std::runtime_error);
}
