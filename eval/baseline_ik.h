// The IK retargeting baseline (MINK-style): the dataset builder's retargeter
// (kinematics/ik/ik.h, the same code `moreflow prepare` builds target datasets with) applied to
// a held-out source clip. Skeleton targets (half-human) get the builder's rotation copy.
#pragma once
#include <memory>

#include "kinematics/ik/ik.h"

namespace mf::eval {

class IkBaseline {
 public:
  IkBaseline(const kin::LoadedCharacter& source, const kin::LoadedCharacter& target);
  // The source clip on the target character, same frame count and fps.
  kin::Motion retarget(const kin::Motion& source_motion);

 private:
  kin::IkRetargeter ik_;
};

}  // namespace mf::eval
