// The procedural motion synthesiser (kinematics/synth/synth.h): planted feet do not slide, the clip
// moves at the requested speed, feet stay on or above the ground, motion is smooth, the same
// params give the same bits, and `moreflow synth`'s files (BVH + clips.csv) read back.
// Contact and sliding are measured here from world joint positions, independently of
// measure_motion_quality (which is checked against it).
#include <doctest/doctest.h>
#include <unistd.h>

#include <algorithm>
#include <cmath>
#include <filesystem>
#include <fstream>
#include <sstream>
#include <string>
#include <vector>

#include "kinematics/formats/bvh.h"
#include "tests/support/temp_dir.h"
#include "kinematics/character/skeleton_character.h"
#include "kinematics/character/spec.h"
#include "kinematics/dataset/splits.h"
#include "kinematics/synth/synth.h"

using namespace mf::kin;
namespace fs = std::filesystem;

namespace {

const SkeletonCharacter& human() {
  static const LoadedCharacter h = load_character_by_name("human");
  return dynamic_cast<const SkeletonCharacter&>(*h.character);
}

struct Sliding {
  int contact_frames = 0;     // frames where a toe joint is planted (z below 5 mm)
  double max_drift = 0;       // m: largest horizontal travel of a toe over one planted run
  double max_step_speed = 0;  // m/s: largest horizontal toe speed between two planted frames
};

// A toe joint (Toes_L / Toes_R) is planted at frame t when its height is below 5 mm (the
// synthesiser's ground is z = 0 at the toe of a flat planted foot). Over every run of planted
// frames, the toe's horizontal travel from the run's first frame.
Sliding measure_toe_sliding(const Motion& m) {
  const SkeletonCharacter& h = human();
  const int toes[2] = {h.body_index("Toes_L"), h.body_index("Toes_R")};
  std::vector<BodyFrames> fr(m.frames.size());
  for (size_t t = 0; t < m.frames.size(); ++t) h.forward_kinematics(m.frames[t], fr[t]);
  Sliding s;
  for (int toe : toes) {
    REQUIRE(toe >= 0);
    int run_start = -1;
    for (size_t t = 0; t < fr.size(); ++t) {
      const Eigen::Vector3d p = fr[t].position[toe];
      if (p.z() < 0.005) {
        ++s.contact_frames;
        if (run_start < 0) run_start = static_cast<int>(t);
        const Eigen::Vector3d p0 = fr[run_start].position[toe];
        s.max_drift = std::max(s.max_drift, std::hypot(p.x() - p0.x(), p.y() - p0.y()));
        if (t > 0 && static_cast<int>(t) > run_start) {
          const Eigen::Vector3d q = fr[t - 1].position[toe];
          s.max_step_speed = std::max(s.max_step_speed, std::hypot(p.x() - q.x(), p.y() - q.y()) * m.fps);
        }
      } else {
        run_start = -1;
      }
    }
  }
  return s;
}

}  // namespace

TEST_CASE("synth: planted feet do not slide while in contact") {
  // Every locomotion kind and two walking gestures, two seeds each: a toe on the ground stays
  // put (drift below 1 cm over a whole stance), the synthesiser's own measure agrees, and the
  // strict sliding rule of METRICS-NOTES flags fewer frames than real capture (4.5 %).
  const char* kinds[] = {"walk", "run", "turn", "side-step", "backward", "crouch-walk", "jump", "wave-left", "lift-box"};
  for (const char* kind : kinds) {
    for (uint64_t seed : {1u, 2u}) {
      const SynthWalking w = is_gesture(parse_synth_kind(kind)) ? SynthWalking::Walk : SynthWalking::Random;
      const SynthParams p = draw_synth_params(parse_synth_kind(kind), w, seed, 4.0, 30.0);
      const Motion m = synthesize_motion(human(), p);
      const Sliding s = measure_toe_sliding(m);
      const MotionQuality q = measure_motion_quality(human(), m);
      INFO(std::string(kind) << " seed " << seed << ": speed " << p.speed << ", planted frames " << s.contact_frames << ", drift "
                << s.max_drift << " m, step speed " << s.max_step_speed << " m/s, quality slide " << q.max_contact_slide
                << " m/s, strict " << q.slide_strict);
      CHECK(s.contact_frames > 10);
      CHECK(s.max_drift < 0.01);
      CHECK(s.max_step_speed < 0.1);
      CHECK(q.slide_strict < 0.045);
      CHECK(q.min_foot_height > -1e-3);  // never below the ground
    }
  }
}

TEST_CASE("synth: the requested speed is what the clip has") {
  // Mean horizontal root speed (forward differences) within 3 % of the request, across the
  // range of every steady locomotion kind and a walking gesture.
  struct Ask {
    const char* kind;
    double speed;
  };
  const Ask asks[] = {{"walk", 0.5},        {"walk", 1.3},        {"walk", 2.0},     {"run", 2.0},
                      {"run", 3.5},         {"side-step", 0.5},   {"backward", 0.8}, {"crouch-walk", 0.7},
                      {"turn", 1.2},        {"wave-both", 1.0}};
  for (const Ask& a : asks) {
    const SynthKind kind = parse_synth_kind(a.kind);
    SynthParams p = draw_synth_params(kind, SynthWalking::Walk, 9, 6.0, 30.0);
    p.speed = a.speed;
    validate_synth_params(p);
    const Motion m = synthesize_motion(human(), p);
    const MotionQuality q = measure_motion_quality(human(), m);
    // Independent measure: root path length over duration.
    double path = 0;
    for (size_t t = 1; t < m.frames.size(); ++t) {
      const Eigen::Vector3d d = m.frames[t].root_position - m.frames[t - 1].root_position;
      path += std::hypot(d.x(), d.y());
    }
    const double measured = path / m.duration();
    INFO(std::string(a.kind) << " at " << a.speed << " m/s: measured " << measured << ", quality " << q.mean_root_speed);
    CHECK(synth_planned_speed(p) == a.speed);
    CHECK(std::fabs(measured - a.speed) < 0.03 * a.speed);
    CHECK(std::fabs(q.mean_root_speed - measured) < 1e-6 * std::max(1.0, measured) + 1e-9);
  }
  // A standing gesture plans no travel and has (nearly) none.
  const SynthParams stand = draw_synth_params(SynthKind::Clap, SynthWalking::Stand, 3, 4.0, 30.0);
  CHECK(synth_planned_speed(stand) == 0);
  CHECK(measure_motion_quality(human(), synthesize_motion(human(), stand)).mean_root_speed < 0.1);
}

TEST_CASE("synth: joint jerk and per-frame rotation stay bounded") {
  // Regression bounds, not a claim of capture-like smoothness: measured at 30 fps (seed 5) the
  // largest joint jerk has p50 / p90 / p99 of 1300 / 2800 / 3600 m/s^3 on a walk and
  // 3300 / 5200 / 5700 on a run, against real capture's 220 / 900 / 2000 (METRICS-NOTES); the
  // jump's take-off turns a joint up to 55 degrees in one frame.
  for (const char* kind : {"walk", "run", "punch", "clap", "jump"}) {
    const Motion m = synthesize_motion(human(), draw_synth_params(parse_synth_kind(kind), SynthWalking::Random, 5, 4.0));
    const MotionQuality q = measure_motion_quality(human(), m);
    INFO(std::string(kind) << ": jerk p50 " << q.jerk_p50 << " p90 " << q.jerk_p90 << " p99 " << q.jerk_p99 << ", max step "
              << q.max_joint_step_deg << " deg");
    CHECK(q.jerk_p50 <= q.jerk_p90);
    CHECK(q.jerk_p90 <= q.jerk_p99);
    CHECK(q.jerk_p90 < 8000);
    CHECK(q.jerk_p99 < 9000);
    CHECK(q.max_joint_step_deg < 65);
  }
}

TEST_CASE("synth: the same params give the same bits, another seed another clip") {
  const SynthParams p = draw_synth_params(SynthKind::Walk, SynthWalking::Random, 21, 3.0);
  const Motion a = synthesize_motion(human(), p), b = synthesize_motion(human(), p);
  REQUIRE(a.frames.size() == b.frames.size());
  bool same = true;
  for (size_t t = 0; t < a.frames.size(); ++t)
    same = same && a.frames[t].joint_values == b.frames[t].joint_values &&
           a.frames[t].root_position == b.frames[t].root_position;
  CHECK(same);
  const SynthParams q = draw_synth_params(SynthKind::Walk, SynthWalking::Random, 22, 3.0);
  CHECK(q.speed != p.speed);
  const std::vector<SynthRequest> kinds = parse_synth_kinds("walk,wave-left+stand,jump");
  const auto c1 = synthesize_clips(human(), 6, 4, kinds, 2.0), c2 = synthesize_clips(human(), 6, 4, kinds, 2.0);
  REQUIRE(c1.size() == 6);
  for (size_t i = 0; i < c1.size(); ++i) {
    CHECK(c1[i].name == c2[i].name);
    CHECK(c1[i].motion.frames.back().root_position == c2[i].motion.frames.back().root_position);
  }
  CHECK(c1[0].params.kind == SynthKind::Walk);
  CHECK(c1[1].params.kind == SynthKind::WaveLeft);
  CHECK_FALSE(c1[1].params.walking);
  CHECK(c1[3].params.kind == SynthKind::Walk);  // cycles through the kinds
  CHECK(c1[1].category == SynthCategory::UpperBody);
  CHECK(c1[2].category == SynthCategory::Locomotion);
}

TEST_CASE("synth: written BVH files and clips.csv read back with their category tags") {
  mf::test::ScopedTempDir dir("mf_test_synth", "write");
  const auto clips = synthesize_clips(human(), 4, 8, parse_synth_kinds("run,reach+walk"), 2.0);
  write_synth_clips(human(), clips, dir.path);
  const CategoryTable tags = read_category_csv((dir.path / "clips.csv").string());
  REQUIRE(tags.size() == clips.size());
  for (const SynthClip& c : clips) {
    INFO(c.name);
    REQUIRE(tags.count(c.name) == 1);
    CHECK(tags.at(c.name) == synth_category_name(c.category));
    const Motion back = human().motion_from_bvh(read_bvh((dir.path / (c.name + ".bvh")).string()));
    REQUIRE(back.frames.size() == c.motion.frames.size());
    CHECK(back.fps == doctest::Approx(c.motion.fps).epsilon(1e-5));
    // World joint positions agree to the file's rounding (1e-5 cm / degrees).
    BodyFrames fa, fb;
    double worst = 0;
    for (size_t t = 0; t < back.frames.size(); ++t) {
      human().forward_kinematics(c.motion.frames[t], fa);
      human().forward_kinematics(back.frames[t], fb);
      for (size_t k = 0; k < fa.position.size(); ++k) worst = std::max(worst, (fa.position[k] - fb.position[k]).norm());
    }
    CHECK(worst < 1e-5);
  }
  std::ifstream in(dir.path / "clips.csv");
  std::string header;
  std::getline(in, header);
  CHECK(header == "name,category,kind,speed,duration,seed,frames,file");
}

TEST_CASE("synth: bad kinds and parameters are refused by name") {
  CHECK_THROWS_WITH_AS(parse_synth_kind("hop"), doctest::Contains("walk"), SynthError);
  CHECK_THROWS_AS(parse_synth_kinds("walk,,run"), SynthError);
  CHECK_THROWS_AS(parse_synth_kinds("walk+stand"), SynthError);  // +stand is for gestures
  SynthParams p = draw_synth_params(SynthKind::Run, SynthWalking::Random, 1);
  p.speed = 9;
  CHECK_THROWS_WITH_AS(validate_synth_params(p), doctest::Contains("speed"), SynthError);
  p = draw_synth_params(SynthKind::Walk, SynthWalking::Random, 1);
  p.seconds = 0.5;
  CHECK_THROWS_WITH_AS(validate_synth_params(p), doctest::Contains("seconds"), SynthError);
}
