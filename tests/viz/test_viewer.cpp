// moreflow view without a browser: motion -> world positions (skeleton FK for the human, MuJoCo
// FK for a robot read from a qpos CSV written here), body sides, the page's embedded JSON read
// back, escaping, self-containment, the errors for bad input, and the robots' own geometry
// (geoms and meshes from the compiled model, the page's mesh encoding, mesh simplification).
#include <doctest/doctest.h>

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <cstdlib>
#include <fstream>
#include <nlohmann/json.hpp>
#include <string>
#include <vector>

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

namespace {

std::vector<uint8_t> unbase64(const std::string& s) {
  const std::string alphabet = "ABCDEFGHIJKLMNOPQRSTUVWXYZabcdefghijklmnopqrstuvwxyz0123456789+/";
  std::vector<uint8_t> out;
  uint32_t acc = 0;
  int bits = 0;
  for (char c : s) {
    if (c == '=') break;
    const size_t v = alphabet.find(c);
    REQUIRE(v != std::string::npos);
    acc = (acc << 6) | static_cast<uint32_t>(v);
    bits += 6;
    if (bits >= 8) {
      bits -= 8;
      out.push_back(static_cast<uint8_t>((acc >> bits) & 0xff));
    }
  }
  return out;
}

// A robot written for this test: a box body with a visual mesh (a unit cube given by its 8
// vertices: MuJoCo builds the hull) and a collision box, and a leg with only collision geoms
// (group 3), one of them a capsule; a hidden (alpha 0) geom and a material colour.
const char* kMeshRobot = R"(<mujoco model="mesh_robot">
  <asset>
    <material name="orange" rgba="0.9 0.5 0.1 1"/>
    <mesh name="cube" vertex="-0.1 -0.1 -0.1  0.1 -0.1 -0.1  -0.1 0.1 -0.1  0.1 0.1 -0.1  -0.1 -0.1 0.1  0.1 -0.1 0.1  -0.1 0.1 0.1  0.1 0.1 0.1"/>
  </asset>
  <worldbody>
    <geom name="floor" type="plane" size="2 2 0.1"/>
    <body name="base" pos="0 0 0.5">
      <freejoint/>
      <geom name="base_visual" type="mesh" mesh="cube" material="orange" group="2" contype="0" conaffinity="0"/>
      <geom name="base_collision" type="box" size="0.1 0.1 0.1" group="3"/>
      <geom name="ghost" type="sphere" size="0.05" rgba="1 1 1 0"/>
      <body name="leg" pos="0 0 -0.1">
        <joint name="hip" type="hinge" axis="0 1 0" range="-1 1"/>
        <geom name="leg_capsule" type="capsule" fromto="0 0 0 0 0 -0.3" size="0.03" group="3" rgba="0.2 0.3 0.8 1"/>
        <geom name="foot" type="sphere" size="0.04" pos="0 0 -0.33" group="3"/>
      </body>
    </body>
  </worldbody>
</mujoco>
)";

}  // namespace

TEST_CASE("viewer: robot geometry comes from the compiled model") {
  SUBCASE("built-in small-humanoid: every geom of the model, on its own body, with its offset") {
    const kin::LoadedCharacter rl = kin::load_character_by_name("small-humanoid");
    StickFigure fig = sample_stick_figure(*rl.character, test::robot_motion(*rl.character, 3, 30.0), "target");
    REQUIRE(attach_robot_geometry(fig, *rl.character));
    const RobotGeometry& g = *fig.geometry;
    const auto& mc = dynamic_cast<const kin::MjcfCharacter&>(*rl.character);
    CHECK(static_cast<int>(g.geoms.size()) == mc.model().ngeom());  // all primitives, group 0, opaque
    CHECK(g.meshes.empty());
    bool head = false;
    for (const GeomShape& s : g.geoms) {
      CHECK(fig.bodies[s.body] == mc.model().body_name(mc.model().geom_body(mc.model().geom_id(s.name))));
      if (s.name == "head") {
        head = true;
        CHECK(s.type == "sphere");
        CHECK(s.size[0] == doctest::Approx(0.08));
        CHECK(s.pos[0] == doctest::Approx(0.01));
        CHECK(s.pos[2] == doctest::Approx(0.08));
      }
      if (s.name == "left_upper_arm") {
        // fromto 0 0 -0.02 -> 0 0 -0.17: radius 0.03, half-length 0.075, centred at z = -0.095.
        CHECK(s.type == "capsule");
        CHECK(s.size[1] == doctest::Approx(0.075));
        CHECK(s.pos[2] == doctest::Approx(-0.095));
      }
    }
    CHECK(head);
    // Rotations: unit quaternions, one per body and frame.
    REQUIRE(fig.rotations.size() == static_cast<size_t>(fig.frames) * fig.bodies.size() * 4);
    for (size_t i = 0; i < fig.rotations.size(); i += 4) {
      const float* q = &fig.rotations[i];
      CHECK(q[0] * q[0] + q[1] * q[1] + q[2] * q[2] + q[3] * q[3] == doctest::Approx(1.0).epsilon(1e-5));
    }
  }
  SUBCASE("a mesh robot: visual geoms win, collision geoms stand in for a body without any, mesh data round trip") {
    ScratchDir dir("geometry");
    const std::string xml = dir.file("mesh_robot.xml");
    std::ofstream(xml) << kMeshRobot;
    kin::MjcfLoadOptions quiet;
    quiet.print_warnings = false;
    const auto robot = kin::load_mjcf_character(xml, {}, {}, {}, quiet);
    StickFigure fig = sample_stick_figure(*robot, test::robot_motion(*robot, 4, 30.0), "target");
    REQUIRE(attach_robot_geometry(fig, *robot));
    const RobotGeometry& g = *fig.geometry;
    std::vector<std::string> names;
    for (const GeomShape& s : g.geoms) names.push_back(s.name);
    // base: its visual mesh only (not the collision box, not the invisible ghost); leg: the two
    // collision geoms (it has nothing else); never the world's floor.
    CHECK(names == std::vector<std::string>{"base_visual", "leg_capsule", "foot"});
    REQUIRE(g.meshes.size() == 1);
    CHECK(g.geoms[0].type == "mesh");
    CHECK(g.geoms[0].mesh == 0);
    CHECK(g.geoms[0].rgba[0] == doctest::Approx(0.9f));  // the material's colour (the geom keeps the default rgba)
    CHECK(g.geoms[1].rgba[2] == doctest::Approx(0.8f));  // its own rgba
    const MeshData& m = g.meshes[0];
    CHECK(m.num_vertices() == 8);
    CHECK(m.num_faces() == 12);  // the cube's hull: two triangles per side
    // MuJoCo recentres a mesh at its centroid and turns it to its inertia axes (any axes for a
    // cube): the corners stay 0.1 * sqrt(3) from the centre.
    for (int v = 0; v < 8; ++v) {
      const float* p = &m.vert[3 * v];
      CHECK(std::sqrt(p[0] * p[0] + p[1] * p[1] + p[2] * p[2]) == doctest::Approx(0.1 * std::sqrt(3.0)).epsilon(1e-4));
    }

    ViewerPage page;
    page.title = "mesh robot";
    page.figures.push_back(fig);
    CHECK_THROWS_WITH_AS(render_viewer_page(page), doctest::Contains("no three.js"), std::invalid_argument);
    page.three_js = "/* stand-in for three.js */ var THREE;";
    const std::string html = render_viewer_page(page);
    CHECK(html.find("stand-in for three.js") != std::string::npos);
    CHECK(html.find("{{MF_") == std::string::npos);
    const nlohmann::json j = page_data(html)["figures"][0];
    REQUIRE(j.contains("rot"));
    CHECK(j["rot"].size() == fig.rotations.size());
    const auto& jm = j["geometry"]["meshes"][0];
    CHECK(jm["nv"] == 8);
    CHECK(jm["nf"] == 12);
    CHECK(jm["index"] == 2);
    const std::vector<uint8_t> vb = unbase64(jm["vert"]), fb = unbase64(jm["face"]);
    REQUIRE(vb.size() == 8 * 3 * 2);
    REQUIRE(fb.size() == 12 * 3 * 2);
    double worst = 0;
    for (int i = 0; i < 24; ++i) {
      const double q = vb[2 * i] | (vb[2 * i + 1] << 8);
      const double v = jm["lo"][i % 3].get<double>() + jm["step"][i % 3].get<double>() * q;
      worst = std::max(worst, std::fabs(v - m.vert[i]));
    }
    CHECK(worst < 0.2 / 65535 + 1e-7);  // half a quantisation step of a 0.2 m box, plus float rounding
    for (int i = 0; i < 36; ++i) CHECK((fb[2 * i] | (fb[2 * i + 1] << 8)) == m.face[i]);
  }
  SUBCASE("a skeleton character keeps its sticks") {
    const kin::LoadedCharacter hl = kin::load_character_by_name("human");
    StickFigure fig = sample_stick_figure(*hl.character, test::human_walk(test::human(hl), 2.0), "source");
    CHECK_FALSE(attach_robot_geometry(fig, *hl.character));
    CHECK_FALSE(fig.geometry.has_value());
    ViewerPage page;
    page.figures.push_back(fig);
    const nlohmann::json j = page_data(render_viewer_page(page))["figures"][0];
    CHECK_FALSE(j.contains("rot"));
    CHECK_FALSE(j.contains("geometry"));
  }
}

TEST_CASE("viewer: vertex clustering keeps a mesh's shape within its triangle budget") {
  // A UV sphere of radius 0.2 with 64 x 32 quads (3,968 triangles).
  MeshData sphere;
  sphere.name = "sphere";
  const int nu = 64, nv = 32;
  const double pi = 3.14159265358979323846;
  for (int j = 0; j <= nv; ++j)
    for (int i = 0; i < nu; ++i) {
      const double th = pi * j / nv, ph = 2 * pi * i / nu;
      sphere.vert.insert(sphere.vert.end(), {static_cast<float>(0.2 * std::sin(th) * std::cos(ph)),
                                             static_cast<float>(0.2 * std::sin(th) * std::sin(ph)), static_cast<float>(0.2 * std::cos(th))});
    }
  for (int j = 0; j < nv; ++j)
    for (int i = 0; i < nu; ++i) {
      const int a = j * nu + i, b = j * nu + (i + 1) % nu, c = a + nu, d = b + nu;
      if (j > 0) sphere.face.insert(sphere.face.end(), {a, c, b});
      if (j < nv - 1) sphere.face.insert(sphere.face.end(), {b, c, d});
    }
  sphere.source_faces = sphere.num_faces();
  REQUIRE(sphere.num_faces() == 2 * nu * (nv - 1));
  CHECK(simplify_mesh(sphere, 100000).num_faces() == sphere.num_faces());  // within budget: unchanged
  for (int budget : {2000, 500, 100}) {
    const MeshData s = simplify_mesh(sphere, budget);
    CAPTURE(budget);
    CHECK(s.num_faces() <= budget);
    CHECK(s.num_faces() >= budget / 4);  // the grid is as fine as the budget allows, not much coarser
    for (int f : s.face) CHECK((f >= 0 && f < s.num_vertices()));
    // Every vertex stays near the sphere: a cluster's mean lies inside it by less than a cell.
    double worst = 0;
    for (int v = 0; v < s.num_vertices(); ++v) {
      const double r = std::sqrt(s.vert[3 * v] * s.vert[3 * v] + s.vert[3 * v + 1] * s.vert[3 * v + 1] + s.vert[3 * v + 2] * s.vert[3 * v + 2]);
      worst = std::max(worst, std::fabs(r - 0.2));
    }
    CHECK(worst < 0.2 * (budget >= 500 ? 0.08 : 0.25));
  }
}

TEST_CASE("viewer: three.js is read from MF_THREE_JS or Debian's path, with a message naming the package") {
  ScratchDir dir("three");
  const char* before = std::getenv("MF_THREE_JS");
  const std::string saved = before ? before : "";
  CHECK((before || three_js_path() == "/usr/share/javascript/three/three.min.js"));
  ::setenv("MF_THREE_JS", dir.file("missing.js").c_str(), 1);
  CHECK(three_js_path() == dir.file("missing.js"));
  CHECK_THROWS_WITH_AS(read_three_js(), doctest::Contains("missing.js (install the Debian package libjs-three"), std::runtime_error);
  std::ofstream(dir.file("other.js")) << "var notThree = 1;";
  ::setenv("MF_THREE_JS", dir.file("other.js").c_str(), 1);
  CHECK_THROWS_WITH_AS(read_three_js(), doctest::Contains("does not look like three.js"), std::runtime_error);
  std::ofstream(dir.file("closes.js")) << "THREE.REVISION; WebGLRenderer; '</script>'";
  ::setenv("MF_THREE_JS", dir.file("closes.js").c_str(), 1);
  CHECK_THROWS_WITH_AS(read_three_js(), doctest::Contains("cannot be inlined"), std::runtime_error);
  if (before) ::setenv("MF_THREE_JS", saved.c_str(), 1);
  else ::unsetenv("MF_THREE_JS");
}

TEST_CASE("viewer: body pose x geom offset puts every geom where MuJoCo has it") {
  // The page places a geom at (body position, body rotation) from the figure composed with the
  // geom's (pos, quat) in the body frame. Checked against MuJoCo's own world geoms through the
  // lowest point of each shape (mjcf_geom_lowest_z, exact for spheres, capsules, cylinders and
  // boxes), which depends on the geom's world position and rotation both.
  for (const char* name : {"small-humanoid", "quadruped-arm"}) {
    CAPTURE(name);
    const kin::LoadedCharacter lc = kin::load_character_by_name(name);
    const auto& mc = dynamic_cast<const kin::MjcfCharacter&>(*lc.character);
    const kin::Motion motion = test::robot_motion(mc, 5, 30.0);
    StickFigure fig = sample_stick_figure(mc, motion, "target");
    REQUIRE(attach_robot_geometry(fig, mc));
    kin::MjcfData data(mc.model());
    int checked = 0;
    double worst = 0;
    for (int f = 0; f < fig.frames; ++f) {
      mc.pose_to_qpos(motion.frames[f], data.qpos());
      kin::mjcf_kinematics(mc.model(), data);
      for (const GeomShape& s : fig.geometry->geoms) {
        const float* bp = fig.at(f, s.body);
        const float* bq = &fig.rotations[(static_cast<size_t>(f) * fig.bodies.size() + s.body) * 4];
        const Eigen::Quaterniond body_q(bq[0], bq[1], bq[2], bq[3]), geom_q(s.quat[0], s.quat[1], s.quat[2], s.quat[3]);
        const Eigen::Vector3d p = Eigen::Vector3d(bp[0], bp[1], bp[2]) + body_q * Eigen::Vector3d(s.pos[0], s.pos[1], s.pos[2]);
        const Eigen::Matrix3d r = (body_q * geom_q).toRotationMatrix();
        double low = 0;
        if (s.type == "sphere") {
          low = p.z() - s.size[0];
        } else if (s.type == "capsule") {
          low = p.z() - std::fabs(r(2, 2)) * s.size[1] - s.size[0];
        } else if (s.type == "cylinder") {
          // The lowest point of the rim: centre - |axis_z| h - r * sqrt(1 - axis_z^2).
          low = p.z() - std::fabs(r(2, 2)) * s.size[1] - s.size[0] * std::sqrt(std::max(0.0, 1 - r(2, 2) * r(2, 2)));
        } else if (s.type == "box") {
          low = p.z() - std::fabs(r(2, 0)) * s.size[0] - std::fabs(r(2, 1)) * s.size[1] - std::fabs(r(2, 2)) * s.size[2];
        } else {
          continue;
        }
        const double mj = kin::mjcf_geom_lowest_z(mc.model(), data, s.mujoco_geom);
        worst = std::max(worst, std::fabs(low - mj));
        ++checked;
      }
    }
    MESSAGE(std::string(name) << ": " << checked << " geom placements, worst lowest-point difference " << worst << " m");
    CHECK(checked >= 5 * 10);
    CHECK(worst < 1e-5);  // float body poses (about 1e-7 relative) on metre-sized robots
  }
}
