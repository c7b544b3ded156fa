// DIV (see diversity.h).
#include "eval/diversity.h"

#include <limits>
#include <stdexcept>

#include "core/rng.h"

namespace mf::eval {

double diversity(const Eigen::MatrixXd& x, int pairs, uint64_t seed) {
  if (pairs < 1) throw std::invalid_argument("diversity: pairs must be >= 1");
  const uint64_t n = static_cast<uint64_t>(x.rows());
  if (n < 2) return std::numeric_limits<double>::quiet_NaN();
  Rng rng(seed, 0xD17);
  double sum = 0;
  for (int p = 0; p < pairs; ++p) {
    const uint64_t i = rng.below(n);
    uint64_t j = rng.below(n - 1);
    if (j >= i) ++j;  // uniform over j != i
    sum += (x.row(static_cast<Eigen::Index>(i)) - x.row(static_cast<Eigen::Index>(j))).norm();
  }
  return sum / pairs;
}

}  // namespace mf::eval
