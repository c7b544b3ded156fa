// Euler sampler of the discrete flow and guided posteriors (see sampler.h).
#include "flow/sampler.h"

#include <algorithm>
#include <cmath>
#include <numeric>
#include <stdexcept>
#include <string>

#include "core/kernels/guided_posterior.h"

namespace mf::flow {

namespace {
// Index of the category with cumulative probability above u (the last one on round-off).
int32_t draw_categorical(const float* p, int64_t V, double u) {
  double acc = 0;
  for (int64_t v = 0; v < V; ++v) {
    acc += p[v];
    if (u < acc) return static_cast<int32_t>(v);
  }
  for (int64_t v = V - 1; v >= 0; --v)
    if (p[v] > 0) return static_cast<int32_t>(v);
  return 0;
}
int32_t argmax_row(const float* p, int64_t V) {
  return static_cast<int32_t>(std::max_element(p, p + V) - p);  // first maximum
}
}  // namespace

IndexTensor euler_sample(const PosteriorFn& posterior, const IndexTensor& x0, int64_t out_offset, int64_t V,
                         const SamplerOptions& o, std::vector<double>* still_input, const IndexTensor* fixed) {
  if (o.steps < 1) throw std::invalid_argument("euler_sample: steps must be >= 1 (got " + std::to_string(o.steps) + ")");
  if (o.first_step < 0 || o.first_step >= o.steps)
    throw std::invalid_argument("euler_sample: first_step must be in [0, steps) (got " + std::to_string(o.first_step) +
                                " of " + std::to_string(o.steps) + ")");
  if (x0.ndim() != 2) throw std::invalid_argument("euler_sample: x0 must be [B, L] (got " + x0.shape().str() + ")");
  const int64_t B = x0.size(0), L = x0.size(1);
  IndexTensor x = x0.clone();
  std::vector<char> held(static_cast<size_t>(B * L), 0);  // fixed positions: never moved
  if (fixed) {
    if (fixed->shape() != x0.shape())
      throw std::invalid_argument("euler_sample: fixed is " + fixed->shape().str() + ", expected " + x0.shape().str());
    for (int64_t i = 0; i < B * L; ++i) {
      const int32_t v = fixed->data()[i];
      if (v < -1 || v >= V)
        throw std::invalid_argument("euler_sample: fixed token " + std::to_string(v) + " outside [-1, " +
                                    std::to_string(V) + ")");
      if (v >= 0) x.data()[i] = static_cast<int32_t>(out_offset + v), held[i] = 1;
    }
  }
  IndexTensor out = IndexTensor::zeros({B, L});
  Rng rng(o.seed, 77);
  auto is_output = [&](int32_t id) { return id >= out_offset && id < out_offset + V; };
  std::vector<int64_t> order(static_cast<size_t>(L));
  if (still_input) still_input->clear();
  const double h = 1.0 / o.steps;
  for (int s = o.first_step; s < o.steps; ++s) {
    const double q = s * h;
    const bool last = s + 1 == o.steps;
    Tensor p = posterior(x, q).contiguous();
    if (p.shape() != Shape{B, L, V})
      throw std::invalid_argument("euler_sample: the posterior is " + p.shape().str() + ", expected " +
                                  Shape{B, L, V}.str());
    const double lambda = last ? 1.0 : o.kappa.jump_probability(q, h);
    int32_t* xs = x.data();
    const float* pp = p.data();
    for (int64_t b = 0; b < B; ++b) {
      if (o.sample) {
        for (int64_t l = 0; l < L; ++l) {
          const int64_t i = b * L + l;
          const double u_jump = rng.uniform_double(), u_tok = rng.uniform_double();  // two draws always: fixed stream
          if (!held[i] && (last || (!is_output(xs[i]) && u_jump < lambda)))
            xs[i] = static_cast<int32_t>(out_offset + draw_categorical(pp + i * V, V, u_tok));
        }
      } else if (last) {
        for (int64_t l = 0; l < L; ++l)
          if (!held[b * L + l]) xs[b * L + l] = static_cast<int32_t>(out_offset + argmax_row(pp + (b * L + l) * V, V));
      } else {
        // the round(lambda m) most confident of the m positions still holding input tokens jump
        int64_t m = 0;
        for (int64_t l = 0; l < L; ++l)
          if (!is_output(xs[b * L + l])) order[m++] = l;
        const int64_t n = static_cast<int64_t>(std::llround(lambda * double(m)));
        auto conf = [&](int64_t l) { const float* r = pp + (b * L + l) * V; return *std::max_element(r, r + V); };
        std::stable_sort(order.begin(), order.begin() + m, [&](int64_t a, int64_t c) { return conf(a) > conf(c); });
        for (int64_t j = 0; j < n; ++j) {
          const int64_t i = b * L + order[j];
          xs[i] = static_cast<int32_t>(out_offset + argmax_row(pp + i * V, V));
        }
      }
    }
    if (still_input) {
      int64_t remaining = 0;
      for (int64_t i = 0; i < B * L; ++i) remaining += !is_output(xs[i]);
      still_input->push_back(double(remaining) / double(B * L));
    }
  }
  for (int64_t i = 0; i < B * L; ++i) out.data()[i] = static_cast<int32_t>(x.data()[i] - out_offset);
  return out;
}

int first_step_for_held(double share, const KappaScheduler& kappa, int steps) {
  const double q0 = share <= 0 ? 0.0 : std::pow(std::min(share, 1.0), 1.0 / kappa.exponent);
  return static_cast<int>(std::clamp<long long>(std::llround(q0 * steps), 0, std::max(0, steps - 1)));
}

Tensor guided_posterior(const Tensor& p_null_in, const Tensor& p_cond_in, double g) {
  Tensor pn = p_null_in.contiguous(), pc = p_cond_in.contiguous();
  if (pn.shape() != pc.shape()) throw_shape_error("guided_posterior", "p_null and p_cond differ", pn.shape(), pc.shape());
  const int64_t V = pn.size(-1), rows = pn.numel() / V;
  Tensor out = Tensor::empty(pn.shape());
  guided_posterior_rows(out.data(), pn.data(), pc.data(), rows, V, g);
  return out;
}

}  // namespace mf::flow
