// Jerk of a motion: the per-frame largest body jerk |x_{t+2} - 3 x_{t+1} + 3 x_t - x_{t-1}| fps^3
// over world body positions (forward kinematics), and percentiles of it. Shared by the dataset
// builder's report (`prepare`: the IK result's jerk) and eval's NAT jerk test and jerk columns.
// Real capture at 30 fps: median about 220, p99 about 2,000 m/s^3 (../shared/METRICS-NOTES.md);
// compute it at 30 fps (higher rates amplify noise by fps^3).
#pragma once
#include <cstdint>
#include <vector>

#include "kinematics/character/character.h"

namespace mf::kin {

// The largest body jerk of each frame over the bodies b with include[b] != 0 (all bodies when
// `include` is empty), from world positions `x` [T * B] (frame-major); [T], NaN at the frames
// lacking the stencil (the first, the last two). Callable on positions from anywhere (e.g.
// forward kinematics of a written file).
std::vector<double> largest_body_jerk(const std::vector<Eigen::Vector3d>& x, int frames, int bodies, double fps,
                                      const std::vector<uint8_t>& include = {});

// World body positions [T * B] of a motion by the character's forward kinematics.
std::vector<Eigen::Vector3d> body_positions(const Character& character, const Motion& motion);

// The q-th percentile (0 < q <= 100, nearest rank) of the finite values of v; NaN if none.
double percentile(std::vector<double> v, double q);

}  // namespace mf::kin
