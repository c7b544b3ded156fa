// Input lines of `moreflow retarget --stream` (cli/cmd_retarget.cpp): one frame per line, the
// numbers of one row of the input character's motion file (MotionRows::File). Skeleton inputs:
// one BVH MOTION row, space-separated, in the character's channel order; MJCF inputs: one qpos
// row, comma-separated, optionally preceded by a time column as in qpos CSV files. Lines that do
// not start with a number (headers, comments, blank lines) are not frames. A separate file so
// the fuzz target tests/fuzz/fuzz_stream_line.cpp runs exactly the CLI's parser.
#pragma once
#include <cstdint>
#include <string>

#include "kinematics/character/spec.h"

namespace mf::flow {

// True when the line's first non-blank character is a digit, '-' or '.'.
bool is_stream_frame_line(const std::string& line);

// One frame line -> a pose of `lc`'s character. Throws std::runtime_error("stdin line N: ...")
// for a wrong number of values (and whatever Character::motion_from_rows throws for the row,
// its source named "stdin line N").
kin::Pose parse_stream_frame_line(const kin::LoadedCharacter& lc, const std::string& line, int64_t lineno);

}  // namespace mf::flow
