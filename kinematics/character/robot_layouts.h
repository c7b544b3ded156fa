// Robot motions in the layouts other tools read. One motion of an MJCF character whose qpos is a
// free root then hinges and slides (as qpos_npz.h; anything else throws std::invalid_argument
// naming the model) goes out in one of three layouts; the file's extension picks the container.
// T frames, J joints (the MJCF's hinge/slide joints in its order), B bodies (body 0 the root):
//
// moreflow     .npz  the schema of qpos_npz.h ("moreflow.qpos.v1"; root_quat w x y z)
//              .csv  the qpos CSV of qpos_csv.h (header, time column, qpos with w x y z)
// gmr          .pkl  what GMR (github.com/YanjieZe/GMR, scripts/*_to_robot.py) pickles and its
//                    load_robot_motion reads: a dict
//                      fps            int (float when the rate is not a whole number)
//                      root_pos       float64 [T, 3]  world, Z up, metres
//                      root_rot       float64 [T, 4]  root orientation, component order x, y, z, w
//                      dof_pos        float64 [T, J]  joint angles (rad) / positions (m)
//                      local_body_pos float64 [T, B, 3] body positions in the root's frame,
//                                     R_root^T (p_body - p_root) (GMR's own scripts write None;
//                                     TWIST-style loaders read it)
//                      link_body_list list of B str: the body names
//                    written by kinematics/formats/pickle.h (protocol 3, NumPy's reconstruct path)
//              .npz  the same keys as arrays (fps 0-d, link_body_list '<U'), for loaders that take
//                    np.load; dict(np.load(f)) has GMR's keys
// beyondmimic  .csv  the input of BeyondMimic's scripts/csv_to_npz.py (whole_body_tracking, also
//                    the LAFAN1 retargeting data set's files): no header, one row per frame,
//                    x, y, z (m), qx, qy, qz, qw, then the J joints, comma-separated, shortest
//                    round-trip numbers; the script's joint_names list must name the same joints in
//                    this order (they are joint_names of the .npz). The rate is not in the file
//                    (csv_to_npz takes --input_fps).
//              .npz  the arrays BeyondMimic's MotionLoader reads (fps, joint_pos, joint_vel,
//                    body_pos_w, body_quat_w w x y z, body_lin_vel_w, body_ang_vel_w): the
//                    moreflow .npz, which holds them. Its joints and bodies are in the MJCF's order:
//                    right for MuJoCo-based trainers (mjlab); Isaac Lab orders an articulation's
//                    joints and bodies its own way, so there go through the .csv and csv_to_npz.
#pragma once
#include <string>

#include "kinematics/character/character.h"
#include "kinematics/character/mjcf_character.h"

namespace mf::kin {

enum class RobotLayout { Moreflow, Gmr, BeyondMimic };

// "moreflow", "gmr", "beyondmimic" (also "beyond-mimic"); throws std::invalid_argument listing them.
RobotLayout parse_robot_layout(const std::string& name);
const char* robot_layout_name(RobotLayout layout);
// The layout a path gets when none is named: .pkl -> gmr, anything else moreflow.
RobotLayout default_robot_layout(const std::string& path);

// Writes `motion` to `path` (atomically) in `layout`, the container by the extension (above).
// Throws std::invalid_argument naming the path for an extension the layout has no file for.
void write_robot_motion(const std::string& path, const MjcfCharacter& character, const Motion& motion, RobotLayout layout);

// The BeyondMimic CSV back as poses at `fps` (the file has no rate). Throws std::invalid_argument
// "<path> line N: ..." for a row with the wrong number of fields or a field that is not a number.
Motion read_beyondmimic_csv(const std::string& path, const MjcfCharacter& character, double fps);

}  // namespace mf::kin
