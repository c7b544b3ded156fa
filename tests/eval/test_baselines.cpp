// The nearest-neighbour retrieval baseline: on a pool that contains the source windows it
// returns them, and stitching them gives the source clip back. The IK baseline keeps the
// frame count and puts the clip on the target character.
#include <doctest/doctest.h>

#include <cmath>

#include "eval/alignment.h"
#include "eval/baseline_ik.h"
#include "eval/baseline_nn.h"
#include "kinematics/character/skeleton_character.h"
#include "kinematics/synth/synth.h"

using namespace mf;
using namespace mf::eval;

namespace {

std::vector<kin::SynthClip> synth(const kin::LoadedCharacter& human, int count, uint64_t seed, const char* kinds) {
  const auto* sk = dynamic_cast<const kin::SkeletonCharacter*>(human.character.get());
  REQUIRE(sk != nullptr);
  return kin::synthesize_clips(*sk, count, seed, kin::parse_synth_kinds(kinds), 3.0);
}

}  // namespace

TEST_CASE("nn baseline: a pool holding the source windows returns them") {
  const kin::LoadedCharacter human = kin::load_character_by_name("human");
  const kin::Character& ch = *human.character;
  const std::vector<kin::SynthClip> clips = synth(human, 3, 4, "walk,turn,wave-left+walk");
  kin::DatasetBuilder b(human);
  for (const auto& c : clips) b.add_clip(c.name, "locomotion", 30.0, kin::encode_motion(ch, c.motion, human.contact));
  const kin::Dataset ds = b.finish(kin::SplitPart::All);
  const kin::ConditionTerm term = kin::resolve_condition(human, "root-vel");
  const RetrievalPool pool = build_retrieval_pool(ds, ch, term, 32, 1);
  CHECK(pool.dim == 6);
  const int source_clip = 1;
  const kin::Motion source = dataset_clip_motion(ch, ds, source_clip);
  Eigen::MatrixXd all(pool.size(), pool.dim);
  for (int64_t m = 0; m < pool.size(); ++m)
    for (int j = 0; j < pool.dim; ++j) all(m, j) = pool.phi[m * pool.dim + j];
  const NnRetargetResult r = nn_retarget(ch, source, term, pool, ch, ds, alignment_scale(all), 16);
  REQUIRE(r.picks.size() == r.starts.size());
  REQUIRE(r.starts.size() >= 3);
  for (size_t n = 0; n < r.picks.size(); ++n) {
    CHECK(r.picks[n].clip == source_clip);
    CHECK(r.picks[n].start == r.starts[n]);
  }
  // the same windows cross-faded give the clip back
  REQUIRE(r.motion.frames.size() == source.frames.size());
  double worst = 0;
  for (size_t t = 0; t < source.frames.size(); ++t)
    worst = std::max(worst, (r.motion.frames[t].root_position - source.frames[t].root_position).norm());
  CHECK(worst < 1e-3);
  // the last window ends at the last frame
  CHECK(r.starts.back() + 32 == int(source.frames.size()));
}

TEST_CASE("nn baseline: the null condition and short pools are refused") {
  const kin::LoadedCharacter human = kin::load_character_by_name("human");
  kin::DatasetBuilder b(human);
  const std::vector<kin::SynthClip> clips = synth(human, 1, 2, "walk");
  kin::Motion shortm = clips[0].motion;
  shortm.frames.resize(20);
  b.add_clip("short", "locomotion", 30.0, kin::encode_motion(*human.character, shortm, human.contact));
  const kin::Dataset ds = b.finish(kin::SplitPart::All);
  CHECK_THROWS_AS(build_retrieval_pool(ds, *human.character, kin::ConditionTerm{}, 32, 4), std::invalid_argument);
  CHECK_THROWS_AS(build_retrieval_pool(ds, *human.character, kin::resolve_condition(human, "root-vel"), 32, 4),
                  std::invalid_argument);
  CHECK(stitch_starts(80, 32, 16) == std::vector<int>{0, 16, 32, 48});
  CHECK(stitch_starts(70, 32, 16) == std::vector<int>{0, 16, 32, 38});
}

TEST_CASE("ik baseline: the clip on the target character frame for frame") {
  const kin::LoadedCharacter human = kin::load_character_by_name("human");
  const kin::LoadedCharacter robot = kin::load_character_by_name("small-humanoid");
  const std::vector<kin::SynthClip> clips = synth(human, 1, 3, "walk");
  IkBaseline ik(human, robot);
  const kin::Motion out = ik.retarget(clips[0].motion);
  CHECK(out.frames.size() == clips[0].motion.frames.size());
  CHECK(out.frames[0].joint_values.size() == size_t(robot.character->num_joint_values()));
  // it walks forward as the source does (the root moves)
  CHECK((out.frames.back().root_position - out.frames.front().root_position).head<2>().norm() > 0.3);
}
