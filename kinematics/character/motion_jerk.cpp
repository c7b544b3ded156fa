// Jerk of a motion (see motion_jerk.h).
#include "kinematics/character/motion_jerk.h"

#include <algorithm>
#include <cmath>
#include <limits>
#include <stdexcept>
#include <string>

namespace mf::kin {

std::vector<double> largest_body_jerk(const std::vector<Eigen::Vector3d>& x, int T, int B, double fps,
                                      const std::vector<uint8_t>& include) {
  if (x.size() != static_cast<size_t>(T) * B)
    throw std::invalid_argument("largest_body_jerk: " + std::to_string(x.size()) + " positions for " +
                                std::to_string(T) + " frames x " + std::to_string(B) + " bodies");
  if (!include.empty() && int(include.size()) != B)
    throw std::invalid_argument("largest_body_jerk: body mask of " + std::to_string(include.size()) + " for " +
                                std::to_string(B) + " bodies");
  std::vector<double> out(static_cast<size_t>(T), std::numeric_limits<double>::quiet_NaN());
  auto at = [&](int t, int b) -> const Eigen::Vector3d& { return x[size_t(t) * B + b]; };
  const double fps3 = fps * fps * fps;
  for (int t = 1; t + 2 < T; ++t) {
    double largest = 0;
    for (int b = 0; b < B; ++b) {
      if (!include.empty() && !include[b]) continue;
      const Eigen::Vector3d d3 = at(t + 2, b) - 3.0 * at(t + 1, b) + 3.0 * at(t, b) - at(t - 1, b);
      largest = std::max(largest, d3.norm() * fps3);
    }
    out[t] = largest;
  }
  return out;
}

std::vector<Eigen::Vector3d> body_positions(const Character& character, const Motion& motion) {
  const int T = static_cast<int>(motion.frames.size()), B = character.num_bodies();
  std::vector<Eigen::Vector3d> x(static_cast<size_t>(T) * B);
  BodyFrames bf;
  for (int t = 0; t < T; ++t) {
    character.forward_kinematics(motion.frames[t], bf);
    for (int b = 0; b < B; ++b) x[size_t(t) * B + b] = bf.position[b];
  }
  return x;
}

double percentile(std::vector<double> v, double q) {
  v.erase(std::remove_if(v.begin(), v.end(), [](double a) { return !std::isfinite(a); }), v.end());
  if (v.empty() || !(q > 0 && q <= 100)) return std::numeric_limits<double>::quiet_NaN();
  const size_t rank = static_cast<size_t>(std::ceil(q / 100.0 * double(v.size())));  // 1-based
  const size_t k = std::min(v.size(), std::max<size_t>(rank, 1)) - 1;
  std::nth_element(v.begin(), v.begin() + static_cast<std::ptrdiff_t>(k), v.end());
  return v[k];
}

}  // namespace mf::kin
