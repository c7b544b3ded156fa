// The IK baseline (see baseline_ik.h).
#include "eval/baseline_ik.h"

namespace mf::eval {

IkBaseline::IkBaseline(const kin::LoadedCharacter& source, const kin::LoadedCharacter& target) : ik_(source, target) {}

kin::Motion IkBaseline::retarget(const kin::Motion& source_motion) { return ik_.retarget(source_motion).motion; }

}  // namespace mf::eval
