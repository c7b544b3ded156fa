// Chained retargeting: a motion through several trained flows in turn (A -> B -> C), each hop
// a run and a direction. `moreflow retarget --via` and the Python module's Retargeter.retarget
// (via=...) chain this way. Not here: streaming chains (flow/retarget_stream.h per hop).
#pragma once
#include <string>
#include <vector>

#include "flow/retarget.h"

namespace mf::flow {

struct RetargetHop {
  FlowRun* run;
  bool reverse;  // target -> source
};

// The direction of `run` that takes `character` as input (false: forward, true: reverse); throws
// std::runtime_error "<what> (<run path>) maps X <-> Y, not <character>" when neither does.
bool hop_direction(const FlowRun& run, const std::string& character, const std::string& what);

// `input` through every hop in order, each with `o` and the hop's direction.
kin::Motion retarget_chain(const std::vector<RetargetHop>& hops, const kin::Motion& input, RetargetOptions o);

}  // namespace mf::flow
