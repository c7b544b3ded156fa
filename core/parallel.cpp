#include "core/parallel.h"

#include <omp.h>

#include <stdexcept>

namespace mf {
void set_num_threads(int n) {
  if (n < 1) throw std::invalid_argument("set_num_threads: need at least 1 thread");
  omp_set_num_threads(n);
}
int num_threads() { return omp_get_max_threads(); }
}  // namespace mf
