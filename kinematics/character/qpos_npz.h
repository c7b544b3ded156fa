// A robot motion as a NumPy .npz for motion-tracking trainers (BeyondMimic-style loaders read
// fps, joint_pos, joint_vel, body_pos_w, body_quat_w, body_lin_vel_w, body_ang_vel_w), with an
// explicit schema. Every array float64 unless stated; T frames, J actuated joints, B bodies:
//   schema          0-d string "moreflow.qpos.v1"
//   fps             [1]      frames per second
//   qpos            [T, nq]  MuJoCo's qpos, in the MJCF's order (qpos_names [nq], qpos_csv.h names)
//   root_pos        [T, 3]   root body position, world frame (Z up, metres) = qpos[:, 0:3]
//   root_quat       [T, 4]   root orientation, world frame, component order w, x, y, z (MuJoCo's)
//                            = qpos[:, 3:7]; root_quat_order: 0-d string "wxyz"
//   joint_names     [J]      strings: the hinge/slide joints in the MJCF's order (qpos_names[7:])
//   joint_pos       [T, J]   their angles (rad) / positions (m) = qpos[:, 7:]
//   joint_vel       [T, J]   d joint_pos / dt: central differences, one-sided at the two ends
//   body_names      [B]      strings: the character's bodies (body 0 the root)
//   body_pos_w      [T, B, 3] world positions by forward kinematics (MuJoCo)
//   body_quat_w     [T, B, 4] world orientations, w x y z
//   body_lin_vel_w  [T, B, 3] d body_pos_w / dt as joint_vel
//   body_ang_vel_w  [T, B, 3] world angular velocity: axis-angle of q[t+1] q[t-1]^-1 over 2 dt,
//                            the first and last frames repeating their neighbours'
// Only robots whose qpos is a free root then hinges and slides (ball joints have no single
// angle): anything else throws std::invalid_argument naming the model. Not here: reading it back
// (np.load does; the Python module's tests check the round trip).
#pragma once
#include <string>

#include "kinematics/character/character.h"
#include "kinematics/character/mjcf_character.h"

namespace mf::kin {

inline constexpr const char* kQposNpzSchema = "moreflow.qpos.v1";

// Writes `motion` (poses of `character`) to `path` (atomically; compressed members).
void write_qpos_npz(const std::string& path, const MjcfCharacter& character, const Motion& motion);

// Throws std::invalid_argument("<who>: <path>: <character>'s qpos is not a free root followed by
// hinge and slide joints") unless it is (the layouts of robot_layouts.h share the rule).
void require_free_root_and_hinges(const MjcfCharacter& character, const std::string& who, const std::string& path);

}  // namespace mf::kin
