#include <doctest/doctest.h>
#include <cmath>
#include <filesystem>
#include "kinematics/ik.h"
#include "kinematics/mjcf_character.h"
#include "kinematics/skeleton_character.h"
#include "kinematics/synth.h"
#include "kinematics/bvh.h"
using namespace mf::kin;
namespace fs = std::filesystem;
static fs::path characters_dir() { return fs::path(MF_SOURCE_DIR) / "assets" / "characters"; }

TEST_CASE("ik explore") {
  const LoadedCharacter human = load_character_by_name("human");
  const auto& hs = dynamic_cast<const SkeletonCharacter&>(*human.character);
  for (std::string tname : {"small-humanoid", "quadruped-arm", "quadruped-arm-front-feet", "half-human"}) {
    const LoadedCharacter tgt = load_character_by_name(tname);
    for (std::string kind : {"walk", "run", "wave-both", "clap", "jump"}) {
      SynthParams p = draw_synth_params(parse_synth_kind(kind), SynthWalking::Random, 7, 4.0, 30.0);
      Motion m = synthesize_motion(hs, p);
      IkRetargeter r(human, tgt);
      IkResult res = r.retarget(m);
      const IkReport& rp = res.report;
      MESSAGE(tname << " " << kind << ": frames " << rp.frames << " ee mean " << rp.ee_error_mean << " p95 " << rp.ee_error_p95
              << " max " << rp.ee_error_max << " hits " << rp.limit_hits << "/" << rp.joint_frames << " viol " << rp.limit_violations
              << " pen before " << rp.frames_with_penetration_before << " after " << rp.frames_with_penetration << " depth " << rp.max_penetration
              << " stance " << rp.stance_frames << " gap " << rp.max_stance_gap << " minz " << rp.min_lowest_z << " nonfinite " << rp.nonfinite_steps
              << " jitter " << rp.jitter_ratio << " fps " << rp.frames_per_second());
    }
  }
  {
    fs::path spec = characters_dir() / "t1.json";
    SpecSearchPaths roots; roots.roots.push_back(std::string(MF_SHARED_DATA_DIR) + "/models");
    const LoadedCharacter t1 = load_character(spec, roots);
    SpecSearchPaths r2; r2.roots.push_back(MF_SHARED_DATA_DIR);
    const LoadedCharacter bh = load_character(characters_dir() / "bandai-human.json", r2);
    const auto& bs = dynamic_cast<const SkeletonCharacter&>(*bh.character);
    for (std::string clip : {"locomotion/dataset-1_walk_normal_001", "actions/dataset-1_bow_active_001"}) {
      Motion m = bs.motion_from_bvh(read_bvh(std::string(MF_SHARED_DATA_DIR) + "/mocap/bandai_namco/" + clip + ".bvh"));
      for (int tg = 0; tg < 2; ++tg) {
      const LoadedCharacter small = load_character_by_name("small-humanoid");
      IkRetargeter r(bh, tg ? t1 : small);
      const IkReport rp = r.retarget(m).report;
      MESSAGE((tg ? "t1 " : "sh ") << clip << ": frames " << rp.frames << " ee mean " << rp.ee_error_mean << " p95 " << rp.ee_error_p95
              << " max " << rp.ee_error_max << " hits " << rp.limit_hits << "/" << rp.joint_frames << " viol " << rp.limit_violations
              << " pen before " << rp.frames_with_penetration_before << " after " << rp.frames_with_penetration << " depth " << rp.max_penetration
              << " stance " << rp.stance_frames << " gap " << rp.max_stance_gap << " minz " << rp.min_lowest_z << " nonfinite " << rp.nonfinite_steps
              << " jitter " << rp.jitter_ratio << " fps " << rp.frames_per_second());
      }
    }
  }
  const auto& cfg = make_ik_config(human, load_character_by_name("small-humanoid"));
  for (auto& t : cfg.points) MESSAGE(t.name << " frame " << (int)t.frame << " scale " << t.scale << " w " << t.position_weight << " prim " << t.primary << " feet " << t.source_feet.size() << " off " << t.rest_offset_xy.transpose() << " zt " << t.target_rest_z << " zs " << t.source_rest_z);
  MESSAGE("root scale " << cfg.root.scale << " H " << cfg.root.target_rest_height << " Hs " << cfg.root.source_rest_height);
}
