// moreflow view without a browser: motion -> world positions (skeleton FK for the human, MuJoCo
// FK for a robot read from a qpos CSV written here), body sides, the page's embedded JSON read
// back, escaping, self-containment, and the errors for bad input.
#include <doctest/doctest.h>

#include <algorithm>
#include <cmath>
#include <fstream>
#include <nlohmann/json.hpp>
#include <string>

#include "kinematics/character/qpos_csv.h"
#include "viz/view_inputs.h"
#include "viz/viewer_page.h"
#include "viz/viewer_template.h"
#include "viz_test_util.h"

using namespace mf;
using namespace mf::viz;
using mf::viz::test::ScratchDir;

namespace {

double dist(const float* a, const float* b) { return std::sqrt((a[0] - b[0]) * (a[0] - b[0]) + (a[1] - b[1]) * (a[1] - b[1]) + (a[2] - b[2]) * (a[2] - b[2])); }

// The JSON between <script id="mf-data" ...> and </script>.
nlohmann::json page_data(const std::string& html) {
  const std::string open = "<script id=\"mf-data\" type=\"application/json\">";
  const size_t a = html.find(open);
  REQUIRE(a != std::string::npos);
  const size_t b = html.find("</script>", a);
  REQUIRE(b != std::string::npos);
  return nlohmann::json::parse(html.substr(a + open.size(), b - a - open.size()));
}

size_t count(const std::string& s, const std::string& what) {
  size_t n = 0;
  for (size_t at = s.find(what); at != std::string::npos; at = s.find(what, at + 1)) ++n;
  return n;
}

}  // namespace

TEST_CASE("viewer: body sides from names") {
  CHECK(body_side("Hand_L") == "left");
  CHECK(body_side("UpperLeg_R") == "right");
  CHECK(body_side("left_shoulder_pitch_link") == "left");
  CHECK(body_side("rear_right_foot") == "right");
  CHECK(body_side("fl_hip") == "left");
  CHECK(body_side("RR_calf") == "right");
  CHECK(body_side("LeftArm") == "left");
  CHECK(body_side("Hips") == "centre");
  CHECK(body_side("arm_gripper_jaw") == "centre");
  CHECK(body_side("Head") == "centre");
}

TEST_CASE("viewer: human stick figure keeps bone lengths and walks on the ground") {
  const kin::LoadedCharacter lc = kin::load_character_by_name("human");
  const kin::SkeletonCharacter& h = test::human(lc);
  const kin::Motion m = test::human_walk(h, 2.0, 1.2);
  const StickFigure f = sample_stick_figure(h, m, "source", "walk.bvh");
  REQUIRE(f.frames == static_cast<int>(m.frames.size()));
  REQUIRE(f.num_bodies() == h.num_bodies());
  REQUIRE(f.positions.size() == static_cast<size_t>(f.frames) * f.num_bodies() * 3);
  CHECK(f.parent[0] == -1);
  for (int b = 1; b < f.num_bodies(); ++b) {
    REQUIRE(f.parent[b] >= 0);
    REQUIRE(f.parent[b] < f.num_bodies());
    // A skeleton's bones are rigid: the parent -> body distance is the offset length in every frame.
    const double len = h.body_offsets()[b].norm();
    for (int t = 0; t < f.frames; t += 7) CHECK(std::fabs(dist(f.at(t, b), f.at(t, f.parent[b])) - len) < 1e-5);
  }
  // The root is the pose's root; the walk advances about speed x duration; toes touch z = 0.
  for (int t = 0; t < f.frames; t += 11)
    for (int k = 0; k < 3; ++k) CHECK(std::fabs(f.at(t, 0)[k] - m.frames[t].root_position[k]) < 1e-5);
  const double travelled = std::hypot(f.at(f.frames - 1, 0)[0] - f.at(0, 0)[0], f.at(f.frames - 1, 0)[1] - f.at(0, 0)[1]);
  CHECK(travelled > 0.6 * 1.2 * m.duration());
  CHECK(travelled < 1.4 * 1.2 * m.duration());
  float zmin = 1e9f;
  for (int t = 0; t < f.frames; ++t)
    for (int b = 0; b < f.num_bodies(); ++b) zmin = std::min(zmin, f.at(t, b)[2]);
  CHECK(zmin > -0.03f);
  CHECK(zmin < 0.05f);
  CHECK(std::count(f.side.begin(), f.side.end(), "left") == std::count(f.side.begin(), f.side.end(), "right"));
}

TEST_CASE("viewer: robot stick figure from a qpos CSV written in the test") {
  ScratchDir dir("robot");
  const kin::LoadedCharacter lc = kin::load_character_by_name("small-humanoid");
  const kin::Character& mc = *lc.character;
  const kin::Motion m = test::robot_motion(mc, 45, 30.0);
  const std::string csv = dir.file("robot.csv");
  mc.write_motion_file(m, csv);
  CHECK(infer_motion_character(csv, {}) == "small-humanoid");
  const kin::Motion back = read_view_motion(lc, csv);
  REQUIRE(back.frames.size() == m.frames.size());
  const StickFigure f = sample_stick_figure(mc, back, "target");
  REQUIRE(f.frames == 45);
  REQUIRE(f.num_bodies() == mc.num_bodies());
  // Body 0 is the free root body: its position is the qpos root translation; every other body
  // hangs below its parent in MuJoCo's body order; the rest-pose feet touch the ground.
  for (int t = 0; t < f.frames; ++t)
    for (int k = 0; k < 3; ++k) CHECK(std::fabs(f.at(t, 0)[k] - m.frames[t].root_position[k]) < 1e-5);
  for (int b = 1; b < f.num_bodies(); ++b) CHECK(f.parent[b] < b);
  CHECK(f.at(44, 0)[0] - f.at(0, 0)[0] == doctest::Approx(0.5 * 44 / 30.0).epsilon(1e-4));
  const StickFigure rest = sample_stick_figure(mc, kin::Motion{30.0, {mc.rest_pose()}}, "rest");
  float zmin = 1e9f;
  for (int b = 0; b < rest.num_bodies(); ++b) zmin = std::min(zmin, rest.at(0, b)[2]);
  CHECK(zmin > -0.01f);
  CHECK(zmin < 0.15f);
  // Joints move the limbs: some body other than the root moves relative to the root.
  double moved = 0;
  for (int b = 1; b < f.num_bodies(); ++b) {
    float a[3], c[3];
    for (int k = 0; k < 3; ++k) a[k] = f.at(0, b)[k] - f.at(0, 0)[k], c[k] = f.at(20, b)[k] - f.at(20, 0)[k];
    moved = std::max(moved, dist(a, c));
  }
  CHECK(moved > 0.02);
}

TEST_CASE("viewer: the page embeds both figures and needs no network") {
  const kin::LoadedCharacter hl = kin::load_character_by_name("human");
  const kin::LoadedCharacter rl = kin::load_character_by_name("small-humanoid");
  const kin::Motion hm = test::human_walk(test::human(hl), 2.0);
  const kin::Motion rm = test::robot_motion(*rl.character, 40, 30.0);
  ViewerPage page;
  page.title = "walk <b>&</b> \"x\" </script>";
  page.condition = "root-vel";
  page.figures.push_back(sample_stick_figure(*hl.character, hm, "source", "walk.bvh"));
  page.figures.push_back(sample_stick_figure(*rl.character, rm, "target", "walk_sh.csv"));
  const std::string html = render_viewer_page(page);
  CHECK(html.find("{{MF_") == std::string::npos);
  CHECK(html.find("id=\"frame\"") != std::string::npos);
  CHECK(html.find("<title>walk &lt;b&gt;&amp;&lt;/b&gt; &quot;x&quot; &lt;/script&gt;</title>") != std::string::npos);
  // The title's "</script>" must not end the data element: two script elements, two closers.
  CHECK(count(html, "<script") == 2);
  CHECK(count(html, "</script>") == 2);
  // Self-contained: nothing loaded from elsewhere.
  CHECK(html.find("src=") == std::string::npos);
  CHECK(html.find("<link") == std::string::npos);
  CHECK(html.find("@import") == std::string::npos);
  CHECK(html.find("url(") == std::string::npos);

  const nlohmann::json d = page_data(html);
  CHECK(d["title"] == page.title);
  CHECK(d["condition"] == "root-vel");
  CHECK(d["fps"].get<double>() == doctest::Approx(30.0));
  CHECK(d["frames"].get<int>() == std::max(page.figures[0].frames, 40));
  REQUIRE(d["figures"].size() == 2);
  for (int i = 0; i < 2; ++i) {
    const StickFigure& f = page.figures[i];
    const auto& j = d["figures"][i];
    CHECK(j["label"] == f.label);
    CHECK(j["character"] == f.character);
    CHECK(j["bodies"].get<std::vector<std::string>>() == f.bodies);
    CHECK(j["parent"].get<std::vector<int>>() == f.parent);
    const auto pos = j["pos"].get<std::vector<double>>();
    REQUIRE(pos.size() == f.positions.size());
    double worst = 0;
    for (size_t k = 0; k < pos.size(); ++k) worst = std::max(worst, std::fabs(pos[k] - f.positions[k]));
    CHECK(worst <= 0.5e-4 + 1e-7);  // rounded to 0.1 mm
  }
}

TEST_CASE("viewer: bad input is refused with the file named") {
  ScratchDir dir("bad");
  const kin::LoadedCharacter rl = kin::load_character_by_name("small-humanoid");
  const kin::LoadedCharacter hl = kin::load_character_by_name("human");
  // A BVH for a robot, a CSV for a skeleton.
  try {
    read_view_motion(rl, dir.file("walk.bvh"));
    FAIL("no error");
  } catch (const std::exception& e) {
    CHECK(std::string(e.what()).find("walk.bvh: character 'small-humanoid' is an MJCF model") != std::string::npos);
  }
  try {
    read_view_motion(hl, dir.file("walk.csv"));
    FAIL("no error");
  } catch (const std::exception& e) {
    CHECK(std::string(e.what()).find("walk.csv: character 'human' is a BVH skeleton") != std::string::npos);
  }
  CHECK_THROWS_WITH_AS(infer_motion_character(dir.file("clip.npz"), {}), doctest::Contains("clip.npz: cannot tell"),
                       std::runtime_error);
  {
    std::ofstream f(dir.file("other.csv"));
    f << "time,a,b\n0,1,2\n";
  }
  CHECK_THROWS_WITH_AS(infer_motion_character(dir.file("other.csv"), {}), doctest::Contains("other.csv: its columns match none"),
                       std::runtime_error);
  CHECK(infer_motion_character("x.BVH", {}) == "human");
  // Figures at different rates, or none.
  const kin::Motion rm = test::robot_motion(*rl.character, 10, 30.0);
  ViewerPage page;
  CHECK_THROWS_AS(render_viewer_page(page), std::invalid_argument);
  page.figures.push_back(sample_stick_figure(*rl.character, rm, "a"));
  kin::Motion slow = rm;
  slow.fps = 25;
  page.figures.push_back(sample_stick_figure(*rl.character, slow, "b"));
  CHECK_THROWS_WITH_AS(render_viewer_page(page), doctest::Contains("resample to one rate"), std::invalid_argument);
  CHECK_THROWS_AS(sample_stick_figure(*rl.character, kin::Motion{}, "empty"), std::invalid_argument);
  // The template is compiled in and holds both placeholders once.
  const std::string_view tpl = viewer_template();
  CHECK(count(std::string(tpl), "{{MF_TITLE}}") == 1);
  CHECK(count(std::string(tpl), "{{MF_DATA}}") == 1);
}
