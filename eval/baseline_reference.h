// Two reference rows for `moreflow eval` that explain the others (docs/eval.md):
//   still      the target character standing in its rest posture (kinematics/ik.h's
//              ik_reference_pose) for the whole clip, at the source's start position and heading:
//              what ALI and FID give a method that ignores the source entirely;
//   tokenizer  the IK result encoded and decoded by the target character's tokenizer (the
//              tokens of the whole clip in one pass, vq/motion_io.h's reconstruct_motion): the
//              ceiling a codebook flow can reach through that decoder.
#pragma once
#include "kinematics/character.h"
#include "kinematics/motion_features.h"
#include "kinematics/spec.h"
#include "vq/trainer.h"

namespace mf::eval {

// T frames (T = the source clip's) of the target's rest pose at fps of the source clip.
kin::Motion still_motion(const kin::LoadedCharacter& target, const kin::Character& source,
                         const kin::Motion& source_motion);

// `ik_motion` (the IK baseline's output) through `tokenizer` (normalised with `stats`, e.g. a flow
// run's target statistics), frame count kept: the decoded clip
// covers T rounded down to the tokenizer's downsampling factor; the last decoded frame is held
// for the remaining frames.
kin::Motion tokenizer_roundtrip(const vq::LoadedTokenizer& tokenizer, const kin::FeatureStats& stats,
                                const kin::LoadedCharacter& target, const kin::Motion& ik_motion);

}  // namespace mf::eval
