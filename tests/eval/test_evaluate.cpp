// End to end on tiny synthetic data: synth -> prepare (human source+eval, small-humanoid
// target by IK) -> evaluate with the IK and NN baselines and a randomly initialised flow
// model (human -> small-humanoid) -> the table. Checks the table's shape and the metrics'
// invariants (the source row is FID 0 / ALI 1, every value in range), not quality, and that the
// field metrics leave every other value as it was. Under MF_SANITIZED (the ASan/UBSan CI run)
// it evaluates one clip per category instead of two.
#include <doctest/doctest.h>

#include <cmath>
#include <cstdlib>
#include <filesystem>
#include <unistd.h>

#include "core/rng.h"
#include "eval/evaluate.h"
#include "kinematics/dataset/dataset_prepare.h"
#include "kinematics/character/skeleton_character.h"
#include "kinematics/synth/synth.h"
#include "tests/support/random_flow_run.h"
#include "vq/config.h"

using namespace mf;
using namespace mf::eval;

namespace {

std::shared_ptr<flow::FlowRun> random_flow(const kin::Dataset& sds, const kin::Dataset& tds) {
  return test::random_flow_run("human", "small-humanoid", sds.stats(), tds.stats(), {"null", "root-vel"}, 6);
}

}  // namespace

TEST_CASE("eval: end to end on synthetic clips with both baselines and a flow model") {
  namespace fs = std::filesystem;
  const fs::path dir = fs::temp_directory_path() / ("mf-eval-e2e-" + std::to_string(::getpid()));
  fs::remove_all(dir);
  const kin::LoadedCharacter human = kin::load_character_by_name("human");
  const kin::LoadedCharacter robot = kin::load_character_by_name("small-humanoid");
  const auto* sk = dynamic_cast<const kin::SkeletonCharacter*>(human.character.get());
  REQUIRE(sk != nullptr);
  const auto clips = kin::synthesize_clips(*sk, 10, 5, kin::parse_synth_kinds("walk,wave-left,run,wave-right"), 2.5);
  kin::write_synth_clips(*sk, clips, dir);
  kin::PrepareOptions po;
  for (const auto& c : clips) po.categories[c.name] = kin::synth_category_name(c.category);
  po.split = kin::parse_split_option("ratio=0.3:0.3:0.4,seed=1");
  const std::vector<std::string> files = kin::collect_motion_files(dir.string());
  po.keep = {kin::SplitPart::Source, kin::SplitPart::Eval};
  const kin::Dataset sds = kin::prepare_dataset(human, human, files, po);
  po.keep = {kin::SplitPart::Target};
  const kin::Dataset tds = kin::prepare_dataset(human, robot, files, po);
  REQUIRE(!sds.clip_indices(kin::SplitPart::Eval, "locomotion").empty());
  REQUIRE(!sds.clip_indices(kin::SplitPart::Eval, "upper-body").empty());

  std::vector<EvalTarget> targets(1);
  targets[0].dataset = tds;
  targets[0].character = kin::load_character_by_name("small-humanoid");
  std::vector<EvalMethod> methods(5);
  methods[0].kind = EvalMethod::Kind::Ik, methods[0].label = "ik";
  methods[1].kind = EvalMethod::Kind::Nn, methods[1].label = "nn";
  methods[2].kind = EvalMethod::Kind::Flow, methods[2].label = "flow-random";
  methods[2].run = random_flow(sds, tds);
  methods[3].kind = EvalMethod::Kind::Still, methods[3].label = "still";
  methods[4].kind = EvalMethod::Kind::Tokenizer, methods[4].label = "tokenizer";
  methods[4].run = methods[2].run;  // its target tokenizer
  EvalOptions o;
  o.condition = "root-vel";
  o.guidance = 2.0;
  o.steps = 4;
  o.max_clips = std::getenv("MF_SANITIZED") ? 1 : 2;  // under ASan/UBSan: one clip per category
  int progress_calls = 0;
  o.progress = [&](const std::string&) { ++progress_calls; };
  const EvalTable t = evaluate(sds, human, targets, methods, o);
  fs::remove_all(dir);

  CHECK(t.categories == std::vector<std::string>{"locomotion", "upper-body"});
  REQUIRE(t.rows.size() == 6);
  CHECK(t.rows[0].method == "source");
  CHECK(t.rows[1].method == "ik");
  CHECK(t.rows[2].method == "nn");
  CHECK(t.rows[3].method == "flow-random");
  CHECK(t.rows[4].method == "still");
  CHECK(t.rows[5].method == "tokenizer");
  const int64_t clips_used = t.meta.at("source_clips").get<int64_t>();
  CHECK(progress_calls == 5 * clips_used);
  for (const TableRow& r : t.rows) {
    CHECK(r.target == "small-humanoid");
    for (const std::string& cat : t.categories) {
      const CategoryMetrics& m = r.metrics.at(cat);
      CHECK(m.clips >= 1);
      CHECK(m.windows >= 2);
      CHECK(m.frames == t.rows[0].metrics.at(cat).frames);  // same clips, same frame counts
      CHECK(std::isfinite(m.fid));
      CHECK(m.fid >= 0);
      if (r.method == "still")
        CHECK(m.div < 1e-9);  // every window the same pose
      else
        CHECK(m.div > 0);
      CHECK(m.ali > 0);
      CHECK(m.ali <= 1);
      CHECK(m.nat >= 0);
      CHECK(m.nat <= 100);
    }
  }
  for (const std::string& cat : t.categories) {
    CHECK(t.rows[0].metrics.at(cat).fid < 1e-9);
    CHECK(t.rows[0].metrics.at(cat).ali == 1.0);
    CHECK(t.rows[0].metrics.at(cat).speed_ratio == doctest::Approx(1.0));
    CHECK(t.rows[0].metrics.at(cat).speed_corr == doctest::Approx(1.0));
    for (const TableRow& r : t.rows) CHECK(r.metrics.at(cat).speed_source == t.rows[0].metrics.at(cat).speed);
    // IK moves the root by the leg-length ratio, in step with the source (with one clip per
    // category, under the sanitizers, the windows' speeds vary little: correlation 0.67-0.86)
    CHECK(t.rows[1].metrics.at(cat).speed_ratio > 0.3);
    CHECK(t.rows[1].metrics.at(cat).speed_corr > 0.5);
    // standing still: no forward speed, no correlation to measure
    CHECK(std::fabs(t.rows[4].metrics.at(cat).speed) < 1e-6);
    CHECK(std::isnan(t.rows[4].metrics.at(cat).speed_corr));
    // the random model's output is no retargeting: further from the source than IK
    CHECK(t.rows[3].metrics.at(cat).fid > t.rows[1].metrics.at(cat).fid);
  }
  // coverage of the held-out windows by the target data, per category, and its text line
  const nlohmann::json& cov = t.meta.at("targets").at(0).at("coverage");
  CHECK(cov.at("radius_sigma") == 0.5);
  for (const std::string& cat : t.categories) {
    const double share = cov.at(cat).at("share").get<double>();
    CHECK(share >= 0);
    CHECK(share <= 1);
    CHECK(cov.at(cat).at("median_distance_sigma").get<double>() >= 0);
  }
  CHECK(coverage_text(t).find("small-humanoid: Loco. ") == 0);
  // the JSON written is the table read back
  CHECK(table_to_json(table_from_json(table_to_json(t), "mem")) == table_to_json(t));

  // the field metrics (field_metrics.h): defined where they apply, in range
  for (const TableRow& r : t.rows)
    for (const std::string& cat : t.categories) {
      const CategoryMetrics& m = r.metrics.at(cat);
      const bool skeleton = r.method == "source";  // the human; every other row is the small humanoid
      for (double v : {m.field_penetration, m.field_slide, m.field_contact_kept, m.field_joint_velocity}) {
        CHECK(v >= 0);
        CHECK(v <= 100);
      }
      CHECK(m.field_penetration_max >= 0);
      CHECK(m.field_slide_max >= 0);
      CHECK(std::isnan(m.field_joint_limit) == skeleton);
      CHECK(std::isnan(m.field_self_collision) == skeleton);
      if (r.method == "ik") CHECK(m.field_joint_limit == 0.0);  // IK clamps into the ranges
      if (r.method == "still") {  // standing in the reference pose
        CHECK(m.field_slide == 0.0);
        CHECK(m.field_joint_velocity == 0.0);
        CHECK(m.field_self_collision == 0.0);
      }
    }
  CHECK(t.meta.at("targets").at(0).at("field_foot_pairs") == 2);

  // Adding the field metrics changed nothing else: the same evaluation without them gives the
  // same JSON once the field entries are removed (rows compared by method).
  const std::vector<EvalMethod> plain_methods(methods.begin(), methods.begin() + 2);  // ik, nn
  EvalOptions without = o;
  without.field_metrics = false;
  const EvalTable u = evaluate(sds, human, targets, plain_methods, without);
  REQUIRE(u.rows.size() == 3);
  auto strip = [](nlohmann::json j) {
    for (auto& [cat, m] : j.at("metrics").items())
      for (auto it = m.begin(); it != m.end();)
        it = it.key().rfind("field_", 0) == 0 ? m.erase(it) : std::next(it);
    return j;
  };
  const nlohmann::json jt = table_to_json(t), ju = table_to_json(u);
  for (size_t i = 0; i < u.rows.size(); ++i) {
    CHECK(u.rows[i].method == t.rows[i].method);
    CHECK(strip(ju.at("rows").at(i)) == strip(jt.at("rows").at(i)));
    for (const std::string& cat : u.categories) CHECK(std::isnan(u.rows[i].metrics.at(cat).field_penetration));
  }
  CHECK(table_markdown(t).rfind(table_markdown(u), 0) == 0);  // its rows: the first three of t's
  CHECK(jerk_markdown(t).rfind(jerk_markdown(u), 0) == 0);
}
