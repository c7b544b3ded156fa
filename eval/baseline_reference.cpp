// The still and tokenizer reference rows (see baseline_reference.h).
#include "eval/baseline_reference.h"

#include <stdexcept>

#include "kinematics/ik/ik.h"
#include "kinematics/character/motion_features.h"
#include "kinematics/character/rotation.h"
#include "core/autograd.h"

namespace mf::eval {

kin::Motion still_motion(const kin::LoadedCharacter& target, const kin::Character& source,
                         const kin::Motion& source_motion) {
  if (source_motion.frames.empty()) throw std::invalid_argument("still_motion: the source clip has no frames");
  const kin::TrajectoryStart start = kin::trajectory_start(source, source_motion);
  kin::Pose pose = kin::ik_reference_pose(target);
  // the rest pose's own heading replaced by the source's start heading, its xy by the source's
  pose.root_rotation = kin::yaw_rotation(start.yaw) * kin::remove_heading(pose.root_rotation);
  pose.root_position.x() = start.x, pose.root_position.y() = start.y;
  kin::Motion m;
  m.fps = source_motion.fps;
  m.frames.assign(source_motion.frames.size(), pose);
  return m;
}

kin::Motion tokenizer_roundtrip(const flow::FlowRun& run, const kin::Motion& ik_motion) {
  const vq::LoadedTokenizer& tok = run.pair.target_tok;
  return flow::windowed_motion(run.pair.target_lc, run.pair.target_stats, run.pair.target_lc, run.pair.target_stats,
                               ik_motion, run.pair.window, 0, [&](const Tensor& windows) {
                                 NoGradGuard ng;
                                 return tok.model->decode(tok.model->encode(windows));
                               });
}

}  // namespace mf::eval
