// A robot motion as CSV: one row per frame, a `time` column (seconds) then the model's qpos in
// MuJoCo order, with a header naming every column:
//   time,root_x,root_y,root_z,root_qw,root_qx,root_qy,root_qz,waist_yaw,head_yaw,...
// Column names: the root free joint (the free joint of the first body below the world) ->
// root_x..root_qz; any other free joint -> <name>_x..<name>_qz; a ball joint -> <name>_qw..
// <name>_qz; a hinge or slide -> its name; an unnamed joint -> joint<id>[...].
// Numbers are written in the shortest form that reads back to the same double (std::to_chars),
// so write -> read is exact. Reading checks the header against the model (every qpos column
// once, in any order; `time` first) and reports bad rows with the file and line.
#pragma once
#include <iosfwd>
#include <string>
#include <vector>

#include "kinematics/character/character.h"
#include "kinematics/character/mjcf_model.h"

namespace mf::kin {

class MjcfCharacter;

// [nq] column names of a model's qpos (without `time`).
std::vector<std::string> qpos_column_names(const MjcfModel& model);

struct QposTrack {
  double fps = 30.0;
  int nq = 0;
  std::vector<double> qpos;  // [frames, nq] row-major, MuJoCo's qpos order
  int frames() const { return nq > 0 ? static_cast<int>(qpos.size() / nq) : 0; }
  const double* row(int frame) const { return qpos.data() + static_cast<size_t>(frame) * nq; }
};

// Writes `frames` rows of qpos [frames, nq] at `fps`. Throws MjcfError naming the file when it
// cannot be written or fps is not positive.
void write_qpos_csv(const std::string& path, const MjcfModel& model, const double* qpos, int frames, double fps);
void write_qpos_csv(std::ostream& out, const MjcfModel& model, const double* qpos, int frames, double fps);

// Reads a CSV written for `model`. fps comes from the time column (30 when there is one
// frame). Throws MjcfError("read_qpos_csv: <file> line N: ...") for a missing/duplicate/unknown
// column, a row with the wrong number of fields, a field that is not a number, or times that do
// not increase.
QposTrack read_qpos_csv(const std::string& path, const MjcfModel& model);
QposTrack read_qpos_csv(std::istream& in, const std::string& label, const MjcfModel& model);

// The same through an MJCF character's poses.
void write_motion_qpos_csv(const std::string& path, const MjcfCharacter& character, const Motion& motion);
Motion read_motion_qpos_csv(const std::string& path, const MjcfCharacter& character);

}  // namespace mf::kin
