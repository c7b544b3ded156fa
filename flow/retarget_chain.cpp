// Retargeting through a chain of flows (retarget_chain.h).
#include "flow/retarget_chain.h"

#include <stdexcept>

namespace mf::flow {

bool hop_direction(const FlowRun& run, const std::string& character, const std::string& what) {
  if (run.pair.source_lc.character->name() == character) return false;
  if (run.pair.target_lc.character->name() == character) return true;
  throw std::runtime_error(what + " (" + run.path + ") maps " + run.pair.source_lc.character->name() + " <-> " +
                           run.pair.target_lc.character->name() + ", not " + character);
}

kin::Motion retarget_chain(const std::vector<RetargetHop>& hops, const kin::Motion& input, RetargetOptions o) {
  kin::Motion m = input;
  for (const RetargetHop& h : hops) {
    o.reverse = h.reverse;
    m = retarget_motion(*h.run, m, o);
  }
  return m;
}

}  // namespace mf::flow
