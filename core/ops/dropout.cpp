// Inverted dropout with a counter-based mask (forward, backward, tape glue). The mask element i
// is rng.uniform_at(counter_base + i) >= p, so it needs no storage: backward draws it again.
#include <cmath>
#include <stdexcept>
#include <string>

#include "core/autograd.h"
#include "core/kernels/nn_kernels.h"
#include "core/ops/nn.h"

namespace mf {

// y = keep ? x / (1 - p) : 0;  backward dx += keep ? dy / (1 - p) : 0 (same mask).
template <class T>
BasicTensor<T> dropout(const BasicTensor<T>& x_in, double p, const Rng& rng, uint64_t counter_base, bool training) {
  if (!(p >= 0.0 && p <= 1.0))
    throw std::invalid_argument("dropout: p must be in [0, 1] (got " + std::to_string(p) + ")");
  if (!x_in.defined()) throw ShapeError("dropout: got an undefined tensor");
  if (!training || p == 0.0) return x_in;
  BasicTensor<T> x = x_in.contiguous();
  BasicTensor<T> y = BasicTensor<T>::empty(x.shape());
  const int64_t n = x.numel();
  dropout_forward(y.data(), x.data(), n, p, rng, counter_base);
  if (needs_grad(x)) {
    attach_grad_fn(y, "dropout", {x}, [x, p, rng, counter_base, n](const BasicTensor<T>& dy) {
      if (T* dx = grad_buffer(x)) dropout_backward(dx, dy.data(), n, p, rng, counter_base);
    });
  }
  return y;
}

template BasicTensor<float> dropout(const BasicTensor<float>&, double, const Rng&, uint64_t, bool);
template BasicTensor<double> dropout(const BasicTensor<double>&, double, const Rng&, uint64_t, bool);

}  // namespace mf
