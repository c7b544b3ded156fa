// The evaluation table (shaped like the MoReFlow paper's Table 1): rows = method x target
// character, columns = FID, DIV, ALI, NAT for each category (Loco., Upper.), as Markdown and
// as JSON. Undefined values (ALI of the null condition, DIV of fewer than 2 windows) are NaN
// in memory, "—" in Markdown and null in JSON.
//
// JSON: {"format": "moreflow-eval", "version": 1, "condition", "guidance", "seed",
//        "categories": [...], "meta": {...},
//        "rows": [{"method", "target", "metrics": {"<category>": {"fid", "div", "ali", "nat",
//                  "clips", "windows", "frames", "slide", "penetration", "jerk", "joint_limit",
//                  "ali_feature_error": [...], "jerk_p50", "jerk_p99", "jerk_p50_distal",
//                  "jerk_p99_distal", "jerk_p50_proximal", "jerk_p99_proximal",
//                  "speed_source", "speed", "speed_ratio", "speed_corr",
//                  "field_penetration", "field_penetration_max_m", "field_slide", "field_slide_max_m",
//                  "field_contact_kept", "field_joint_limit", "field_joint_velocity",
//                  "field_joint_speed_max", "field_self_collision"}}}]}
// (the field_ entries: field_metrics.h, percentages and metres, null where n/a; optional on read)
#pragma once
#include <cmath>
#include <cstdint>
#include <map>
#include <string>
#include <vector>

#include <nlohmann/json.hpp>

namespace mf::eval {

struct CategoryMetrics {
  double fid = 0, div = 0, ali = 0, nat = 0;     // nat in percent
  int64_t clips = 0, windows = 0, frames = 0;
  int64_t slide = 0, penetration = 0, jerk = 0, joint_limit = 0;  // frames with each NAT flag
  std::vector<double> ali_feature_error;  // [d] ALI's E per condition feature (E = their mean)
  // The largest body jerk per frame (m/s^3, naturalness.h), p50 and p99 over the category's
  // frames: all bodies, the distal ones (end effectors, feet) and the proximal rest. NaN when
  // absent (tables written before these fields).
  double jerk_p50 = NAN, jerk_p99 = NAN;
  double jerk_p50_distal = NAN, jerk_p99_distal = NAN, jerk_p50_proximal = NAN, jerk_p99_proximal = NAN;
  // Forward speed per metric window (root-vel's vx: the mean root velocity along the heading,
  // m/s), whatever the condition: the mean over the category's windows of the source clips and of
  // this row's output, output / source, and the Pearson correlation of the two over windows
  // (NaN when either side has no variance or the table predates these fields).
  double speed_source = NAN, speed = NAN, speed_ratio = NAN, speed_corr = NAN;
  // The field metrics (field_metrics.h) over the category's frames: penetration and slide as
  // the percentage of frames and the maximum (m); contact kept as the percentage of source contact
  // frames; joint limit, joint velocity and self-collision as percentages of frames. NaN where
  // undefined (n/a for the character: skeletons have no joint limits or collision geometry) or
  // absent (tables written before these fields).
  double field_penetration = NAN, field_penetration_max = NAN;
  double field_slide = NAN, field_slide_max = NAN;
  double field_contact_kept = NAN;
  double field_joint_limit = NAN, field_joint_velocity = NAN, field_self_collision = NAN;
  double field_joint_speed_max = NAN;  // rad/s (m/s for slide joints), the fastest joint step
};

struct TableRow {
  std::string method;  // "source", "ik", "nn", or a model's label
  std::string target;  // target character name
  std::map<std::string, CategoryMetrics> metrics;  // by category
};

struct EvalTable {
  std::string condition;
  double guidance = 1.0;
  uint64_t seed = 0;
  std::vector<std::string> categories;  // column groups, in order
  std::vector<TableRow> rows;
  nlohmann::json meta = nlohmann::json::object();  // datasets, runs, thresholds, descriptor
};

nlohmann::json table_to_json(const EvalTable& table);
// Throws std::runtime_error("<origin>: field '...': ...") for a malformed document.
EvalTable table_from_json(const nlohmann::json& j, const std::string& origin);
void write_table_json(const EvalTable& table, const std::string& path);  // throws naming the path
EvalTable read_table_json(const std::string& path);

// "locomotion" -> "Loco.", "upper-body" -> "Upper.", others as they are.
std::string category_label(const std::string& category);
// | Method | Target | Loco. FID | Loco. DIV | Loco. ALI | Loco. NAT | Upper. FID | ... |
std::string table_markdown(const EvalTable& table);
// | Method | Target | Loco. jerk p50 / p99 | Loco. distal p50 / p99 | Loco. proximal p50 / p99 | Loco. frames > threshold | ...
// (m/s^3, 0 decimals; the share of frames the NAT jerk test flags, in percent).
std::string jerk_markdown(const EvalTable& table);
// One line per target whose meta has a "coverage" object (evaluate; eval/coverage.h): "t1: Loco.
// 63.2 % (median 0.41 sigma), Upper. 91.0 % (0.22 sigma)"; empty when no target has one.
std::string coverage_text(const EvalTable& table);
// | Method | Target | Loco. speed (m/s) | Loco. speed ratio | Loco. speed corr. | ...
std::string speed_markdown(const EvalTable& table);
// | Method | Target | Loco. <column> | ... : ALI's per-feature error E_j (ali_feature_error), one
// column per condition feature (`columns`, e.g. vx vy vz wx wy wz), 2 decimals. E_j = 1 is the
// error of predicting the source windows' mean; it shows which features decide ALI.
// | Method | Target | Loco. pen. % / max cm | Loco. slide % / max cm | Loco. contact kept % |
// Loco. joint limit % | Loco. joint vel. % / max rad/s | Loco. self-coll. % | ... (field_metrics.h; "n/a" where
// the character has no joint limits or collision geometry, "—" where absent).
std::string field_markdown(const EvalTable& table);
std::string feature_error_markdown(const EvalTable& table, const std::vector<std::string>& columns);

}  // namespace mf::eval
