// Two reference rows for `moreflow eval` that explain the others (docs/eval.md):
//   still      the target character standing in its rest posture (kinematics/ik/ik.h's
//              ik_reference_pose) for the whole clip, at the source's start position and heading:
//              what ALI and FID give a method that ignores the source entirely;
//   tokenizer  the IK result encoded and decoded by the target character's tokenizer, window by
//              window and stitched exactly as retarget_motion stitches a flow's decoded windows
//              (flow/retarget.h's windowed_motion): the ceiling a codebook flow can reach
//              through that decoder.
#pragma once
#include "kinematics/character/character.h"
#include "kinematics/character/motion_features.h"
#include "kinematics/character/spec.h"
#include "flow/retarget.h"

namespace mf::eval {

// T frames (T = the source clip's) of the target's rest pose at fps of the source clip.
kin::Motion still_motion(const kin::LoadedCharacter& target, const kin::Character& source,
                         const kin::Motion& source_motion);

// `ik_motion` (the IK baseline's output on run's target character) through run's target
// tokenizer and statistics, windows of the run's length every window / 2 frames.
kin::Motion tokenizer_roundtrip(const flow::FlowRun& run, const kin::Motion& ik_motion);

}  // namespace mf::eval
